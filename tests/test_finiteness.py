"""NaN and inf stop training with a message naming the quantity and the step (issue 25, item 3), ``VecCheckNan``."""

from __future__ import annotations

import warnings

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import PPO, SAC, CrossQ
from sbx_fast.common.errors import SbxFastNonFiniteError
from sbx_fast.common.finite import nonfinite_code
from sbx_fast.common.utils import set_nonfinite_policy
from sbx_fast.common.vec_env import DummyVecEnv, VecCheckNan
from sbx_fast.drivers.train_call import PARAMETER_CHECK_EVERY


class BadEnv(gym.Env):
    """Pendulum-shaped spaces; a NaN observation every ``nan_obs_every`` steps, or a constant reward."""

    def __init__(self, nan_obs_every: int = 0, reward: float = 0.0, nan_reward_at: int = 0) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.nan_obs_every, self.reward, self.nan_reward_at = nan_obs_every, reward, nan_reward_at
        self.t = 0
        self.actions: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {}

    def step(self, action):
        self.t += 1
        self.actions.append(np.asarray(action))
        obs = np.full(3, 0.1 * (self.t % 7), np.float32)
        if self.nan_obs_every and self.t % self.nan_obs_every == 0:
            obs[1] = np.nan
        reward = np.nan if self.nan_reward_at and self.t == self.nan_reward_at else self.reward
        return obs, reward, False, self.t % 20 == 0, {}


@pytest.fixture
def restore_policy():
    yield
    set_nonfinite_policy("raise")


def test_nan_observation_stops_training_with_step_and_env(tiny_kwargs):
    model = SAC("MlpPolicy", BadEnv(nan_obs_every=37), **tiny_kwargs)
    with pytest.raises(SbxFastNonFiniteError, match=r"observation.*NaN.*env 0.*num_timesteps=37"):
        model.learn(60)
    assert isinstance(SbxFastNonFiniteError("x"), ValueError)


def test_huge_rewards_stop_training_at_the_diverged_update(tiny_kwargs):
    model = SAC("MlpPolicy", BadEnv(reward=1e20), **tiny_kwargs)
    with pytest.raises(SbxFastNonFiniteError, match=r"train/critic_loss.*n_updates=\d+"):
        model.learn(40)


def test_nan_reward_on_policy():
    model = PPO("MlpPolicy", BadEnv(nan_reward_at=5), n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=dict(net_arch=[8]))
    with pytest.raises(SbxFastNonFiniteError, match=r"reward.*num_timesteps=5"):
        model.learn(16)


def test_nan_parameters_never_reach_env_step(tiny_kwargs):
    env = BadEnv()
    model = SAC("MlpPolicy", env, **{**tiny_kwargs, "learning_starts": 0})
    model.state = jax.tree_util.tree_map(
        lambda x: jnp.full_like(x, jnp.nan) if jnp.issubdtype(x.dtype, jnp.floating) else x, model.state
    )
    with pytest.raises(SbxFastNonFiniteError, match=r"action.*env.step"):
        model.learn(5)
    assert all(np.isfinite(a).all() for a in env.actions)


def test_nan_in_statistics_no_loss_reads_is_found_by_the_periodic_parameter_check(tiny_kwargs):
    """A NaN in CrossQ's critic running statistics: the critics train in training mode (on batch statistics during
    the renormalization warm-up) and only the actor's step reads the running ones (through the critics in evaluation
    mode); with no policy step in the test, no loss and no action reads them, and only the parameter check, every
    PARAMETER_CHECK_EVERY gradient steps, can see the NaN."""
    model = CrossQ("MlpPolicy", BadEnv(), seed=0, policy_delay=10_000, **tiny_kwargs)
    # one update per env step after learning_starts: the last call ran a parameter check, the next is the farthest
    model.learn(tiny_kwargs["learning_starts"] + PARAMETER_CHECK_EVERY)
    n_before = int(model.state.n_updates)
    assert n_before == PARAMETER_CHECK_EVERY

    def poison(stats):
        first = next(x for x in jax.tree_util.tree_leaves(stats) if jnp.issubdtype(x.dtype, jnp.floating))
        one_nan = lambda x: x.ravel().at[0].set(jnp.nan).reshape(x.shape)  # noqa: E731
        return jax.tree_util.tree_map(lambda x: one_nan(x) if x is first else x, stats)

    model.state = model.state.replace(critic_batch_stats=poison(model.state.critic_batch_stats))
    with pytest.raises(SbxFastNonFiniteError, match=r"Non-finite values in the parameters after the update") as caught:
        model.learn(2 * PARAMETER_CHECK_EVERY, reset_num_timesteps=False)
    n_found = int(str(caught.value).split("n_updates=")[1].split(" ")[0])
    assert n_before < n_found <= n_before + PARAMETER_CHECK_EVERY, (n_before, n_found)


def test_warn_policy_warns_once_and_goes_on(tiny_kwargs, restore_policy):
    assert set_nonfinite_policy("warn") == "raise"
    model = SAC("MlpPolicy", BadEnv(nan_obs_every=13), **tiny_kwargs)
    with pytest.warns(UserWarning, match="observation") as record:
        model.learn(30)
    assert sum("Non-finite observation" in str(w.message) for w in record) == 1
    assert model.num_timesteps == 30


def test_model_attribute_overrides_the_global_policy(tiny_kwargs):
    model = SAC("MlpPolicy", BadEnv(nan_obs_every=13), **tiny_kwargs)
    model.nonfinite_policy = "off"
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model.learn(15)
    model.nonfinite_policy = "bogus"
    with pytest.raises(ValueError, match="nonfinite_policy"):
        model.learn(5)


def test_nonfinite_code_of_losses_and_parameters():
    state = {"w": jnp.ones(3), "n": jnp.int32(2)}
    assert int(nonfinite_code({"loss": jnp.float32(1.0)}, state)) == 0
    assert int(nonfinite_code({"loss": jnp.float32(jnp.inf)}, state)) == 1
    assert int(nonfinite_code({"loss": jnp.float32(1.0)}, {"w": jnp.array([1.0, jnp.nan])})) == 2
    assert int(jax.jit(nonfinite_code)({"loss": jnp.float32(jnp.nan)}, {"w": jnp.array([jnp.nan])})) == 3


class NanAndInfEnv(gym.Env):
    """Returns the action as observation and reward: NaN and inf go straight through."""

    def __init__(self) -> None:
        self.action_space = spaces.Box(-np.inf, np.inf, (1,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float64)

    def reset(self, *, seed=None, options=None):
        return np.zeros(1), {}

    def step(self, action):
        value = float(np.asarray(action).ravel()[0])
        return np.array([value]), value, False, False, {}


def test_vec_check_nan_raises_with_origin():
    env = VecCheckNan(DummyVecEnv([NanAndInfEnv]), raise_exception=True)
    env.reset()
    env.step(np.array([[0.0]]))
    with pytest.raises(ValueError, match=r"(?s)found nan in actions.*RL model"):
        env.step(np.array([[np.nan]]))
    with pytest.raises(ValueError, match=r"found inf in actions"):
        env.step(np.array([[np.inf]]))
    venv = DummyVecEnv([NanAndInfEnv])
    venv.reset()
    venv.step_async(np.array([[np.nan]]))
    wrapped = VecCheckNan(venv, raise_exception=True)
    with pytest.raises(ValueError, match=r"(?s)found nan in observations, found nan in rewards.*environment"):
        wrapped.step_wait()


def test_vec_check_nan_warns_once_and_check_inf():
    env = VecCheckNan(DummyVecEnv([NanAndInfEnv]))
    env.reset()
    with pytest.warns(UserWarning, match="found nan in actions"):
        env.step(np.array([[np.nan]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        env.step(np.array([[np.nan]]))  # warn_once
        VecCheckNan(DummyVecEnv([NanAndInfEnv]), raise_exception=True, check_inf=False).step(np.array([[np.inf]]))


def test_vec_check_nan_at_sb3_paths():
    from sbx_fast.common.vec_env import vec_check_nan

    assert vec_check_nan.VecCheckNan is VecCheckNan
    with pytest.raises(NotImplementedError):
        VecCheckNan(DummyVecEnv([lambda: _DictActionEnv()]))


class _DictActionEnv(NanAndInfEnv):
    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Dict({"a": spaces.Box(-1, 1, (1,))})


def test_explained_variance_is_a_diagnostic_not_a_loss():
    """NaN explained variance (constant returns, as SB3 logs it) is not divergence; a NaN loss beside it still is."""
    state = {"w": jnp.ones(3)}
    assert int(nonfinite_code({"explained_variance": jnp.float32(jnp.nan), "loss": jnp.float32(1.0)}, state)) == 0
    assert int(nonfinite_code({"explained_variance": jnp.float32(jnp.nan), "loss": jnp.float32(jnp.nan)}, state)) == 1
