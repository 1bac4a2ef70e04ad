"""Bad input gets an error that says what was wrong, of a type SB3 users already catch.

SB3 signals most mistakes with ``assert`` (AssertionError) and some with ValueError; sbx_fast's
errors are both, so each check below asserts both, and a piece of the message.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sbx_fast import SAC
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.errors import SbxFastInputError, UnsupportedSpaceError


def raises_user_error(match: str):
    """Both SB3-compatible error types, with the message matched."""

    class _Both:
        def __enter__(self):
            self._ctx = pytest.raises((AssertionError, ValueError), match=match)
            self._info = self._ctx.__enter__()
            return self._info

        def __exit__(self, *exc):
            suppressed = self._ctx.__exit__(*exc)
            error = self._info.value
            assert isinstance(error, AssertionError) and isinstance(error, ValueError), (
                f"{type(error).__name__} is not both an AssertionError and a ValueError: {error}"
            )
            return suppressed

    return _Both()


def test_error_classes_are_sb3_compatible():
    for cls in (SbxFastInputError, UnsupportedSpaceError):
        assert issubclass(cls, AssertionError) and issubclass(cls, ValueError)


# -- spaces ---------------------------------------------------------------------------------------


def test_discrete_action_space(make_env):
    with raises_user_error(r"Box.*Discrete\(3\)"):
        SAC("MlpPolicy", make_env("discrete_action"))


def test_unbounded_action_space(make_env):
    with raises_user_error("finite|bound"):
        SAC("MlpPolicy", make_env("unbounded_action"))


def test_dict_obs_with_mlp_policy(make_env):
    with raises_user_error("MultiInputPolicy"):
        SAC("MlpPolicy", make_env("dict"))


def test_tuple_obs_space(make_env):
    space = gym.spaces.Tuple((gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(2)))
    with raises_user_error("Tuple"):
        SAC("MlpPolicy", make_env("box").__class__(observation_space=space))


def test_unknown_policy_name(make_env):
    with raises_user_error("CnnPolicy"):
        SAC("CnnPolicy", make_env("box"))
    with raises_user_error("MlpPolicy"):
        SAC("MyPolicy", make_env("box"))


@pytest.mark.parametrize("obs_shape", [(4,), (1,), ()])
def test_env_with_wrong_observations(make_env, tiny_kwargs, obs_shape):
    """An env whose observations do not fit its (3,) observation space: a clear error, neither a numpy broadcast
    error nor (for (1,) and ()) observations silently broadcast to (3,)."""
    with raises_user_error(r"[Oo]bservation.*shape|shape.*[Oo]bservation"):
        SAC("MlpPolicy", make_env("wrong_obs", obs_shape=obs_shape), **tiny_kwargs).learn(20)


def test_unknown_env_id():
    with raises_user_error("NotAnEnv-v0"):
        SAC("MlpPolicy", "NotAnEnv-v0")


def test_not_an_env():
    with raises_user_error("gymnasium.Env"):
        SAC("MlpPolicy", object())


# -- hyperparameters ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(learning_rate=-1e-3), "learning_rate"),
        (dict(learning_rate=lambda progress: -progress), "learning_rate"),
        (dict(learning_rate="fast"), "learning_rate"),
        (dict(batch_size=0), "batch_size"),
        (dict(buffer_size=0), "buffer_size"),
        (dict(gamma=1.5), "gamma"),
        (dict(gamma=-0.1), "gamma"),
        (dict(tau=1.5), "tau"),
        (dict(tau=-0.1), "tau"),
        (dict(learning_starts=-1), "learning_starts"),
        (dict(gradient_steps=-2), "gradient_steps"),
        (dict(n_steps=0), "n_steps"),
        (dict(train_freq=(1, "minute")), "step.*episode"),
        (dict(train_freq=0), "train_freq"),
        (dict(ent_coef="sometimes"), "ent_coef"),
        (dict(ent_coef=-0.1), "ent_coef"),
        (dict(ent_coef="auto_x"), "ent_coef"),
        (dict(target_update_interval=0), "target_update_interval"),
        (dict(action_noise=0.1), "action_noise"),
    ],
)
def test_bad_hyperparameters(make_env, kwargs, match):
    with raises_user_error(match):
        SAC("MlpPolicy", make_env("box"), **kwargs)


@pytest.mark.parametrize(
    "policy_kwargs, match",
    [
        (dict(not_an_option=1), "not_an_option"),
        (dict(net_arch=[32], ortho_init=True), "ortho_init"),
        (dict(net_arch=dict(pi=[32], vf=[32])), "vf"),
        (dict(net_arch="big"), "net_arch"),
        (dict(net_arch=[32, -1]), "net_arch"),
        (dict(activation_fn="not_an_activation"), "activation_fn"),
        (dict(n_critics=0), "n_critics"),
        (dict(dtype="float16"), "dtype"),
    ],
)
def test_bad_policy_kwargs(make_env, policy_kwargs, match):
    with raises_user_error(match):
        SAC("MlpPolicy", make_env("box"), policy_kwargs=policy_kwargs)


def test_episodic_train_freq_with_several_envs(make_env):
    env = make_vec_env(lambda: make_env("box"), n_envs=2)
    with raises_user_error("one env"):
        SAC("MlpPolicy", env, train_freq=(1, "episode"))
    # Also when the env arrives later.
    model = SAC("MlpPolicy", make_env("box"), train_freq=(1, "episode"), learning_starts=1000, batch_size=32, buffer_size=100)
    with raises_user_error("one env"):
        model.set_env(env)


def test_optimize_memory_usage_with_timeout_handling(make_env):
    with raises_user_error("handle_timeout_termination"):
        SAC("MlpPolicy", make_env("box"), optimize_memory_usage=True)


def test_gsde_bad_options(make_env):
    with raises_user_error("sde_sample_freq"):
        SAC("MlpPolicy", make_env("box"), use_sde=True, sde_sample_freq=2.5)
    with raises_user_error("sde_net_arch"):
        SAC("MlpPolicy", make_env("box"), use_sde=True, policy_kwargs=dict(sde_net_arch=[8]))


# -- predict / learn ------------------------------------------------------------------------------


def test_predict_wrong_observation_shape(make_env, tiny_kwargs):
    model = SAC("MlpPolicy", make_env("box"), **tiny_kwargs)
    for bad in (np.zeros(4), np.zeros((2, 4)), np.zeros((2, 3, 1))):
        with raises_user_error(r"[Uu]nexpected observation shape"):
            model.predict(bad)
    dict_model = SAC("MultiInputPolicy", make_env("dict"), **tiny_kwargs)
    with raises_user_error("dict"):
        dict_model.predict(np.zeros(3))
    obs = make_env("dict").observation_space.sample()
    obs.pop("vec")
    with raises_user_error("vec"):
        dict_model.predict(obs)


def test_bad_total_timesteps(make_env, tiny_kwargs):
    model = SAC("MlpPolicy", make_env("box"), **tiny_kwargs)
    with raises_user_error("total_timesteps"):
        model.learn(total_timesteps=-5)


def test_bad_callback(make_env, tiny_kwargs):
    model = SAC("MlpPolicy", make_env("box"), **tiny_kwargs)
    with raises_user_error("callback"):
        model.learn(10, callback=42)


def test_errors_are_not_jax_traces(make_env):
    """The user-facing messages never come from inside a JAX trace."""
    with pytest.raises(SbxFastInputError) as info:
        SAC("MlpPolicy", make_env("box"), batch_size=0)
    assert "Traced" not in str(info.value) and "jax" not in str(info.value).lower()
