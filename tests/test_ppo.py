"""PPO end to end: every action space with one and two envs, Dict observations, SB3's logger keys,
time-out bookkeeping, target_kl, compile-once, predict, save/load, argument errors, and learning CartPole."""

from __future__ import annotations

import warnings

import jax
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import PPO
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.logger import configure

# Tiny networks and rollouts: each run is a fraction of a second plus one compilation.
TINY = dict(n_steps=16, batch_size=16, n_epochs=2, policy_kwargs=dict(net_arch=[16]))

ACTION_SPACES = {
    "box": spaces.Box(-2.0, 2.0, (2,), np.float32),
    "discrete": spaces.Discrete(3),
    "multidiscrete": spaces.MultiDiscrete([2, 3]),
    "multibinary": spaces.MultiBinary(3),
}


def _vec_env(make_env, n_envs: int, name: str = "box", **kwargs):
    return make_vec_env(lambda: make_env(name, **kwargs), n_envs=n_envs, seed=0)


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("space_name", list(ACTION_SPACES))
def test_action_spaces(make_env, space_name, n_envs):
    space = ACTION_SPACES[space_name]
    env = _vec_env(make_env, n_envs, action_space=space)
    model = PPO("MlpPolicy", env, seed=0, **TINY)
    model.learn(total_timesteps=2 * 16 * n_envs)
    assert model.num_timesteps == 2 * 16 * n_envs
    assert model._n_updates == 2 * TINY["n_epochs"]
    obs = env.reset()
    for deterministic in (True, False):
        actions, _ = model.predict(obs, deterministic=deterministic)
        assert actions.shape == (n_envs, *space.shape)
        assert all(space.contains(a) for a in actions)
        single, _ = model.predict(obs[0], deterministic=deterministic)
        assert single.shape == space.shape
    keys = model.logger.name_to_value
    for key in ("approx_kl", "clip_fraction", "entropy_loss", "policy_gradient_loss", "value_loss", "explained_variance",
                "loss", "clip_range", "n_updates", "learning_rate"):  # fmt: skip
        assert f"train/{key}" in keys, key
    assert ("train/std" in keys) == (space_name == "box")
    assert np.isfinite(float(keys["train/loss"]))


def test_dict_observations(make_env):
    model = PPO("MultiInputPolicy", make_env("dict"), seed=0, **TINY)
    model.learn(total_timesteps=32)
    obs, _ = make_env("dict").reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,)


def test_deterministic_predict_is_mean_or_argmax(make_env):
    model = PPO("MlpPolicy", _vec_env(make_env, 1), seed=0, **TINY)
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 3)).astype(np.float32)
    out, _ = model._fns.network.apply(model.state.policy.params, obs, method=type(model._fns.network).policy)
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, np.clip(np.asarray(out), -2, 2), rtol=1e-6)

    model = PPO("MlpPolicy", _vec_env(make_env, 1, action_space=spaces.Discrete(3)), seed=0, **TINY)
    out, _ = model._fns.network.apply(model.state.policy.params, obs, method=type(model._fns.network).policy)
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, np.argmax(np.asarray(out), axis=-1))


def test_rollout_stores_unclipped_actions_and_timeouts(make_env):
    # CounterEnv truncates every 7 steps; a huge log_std makes most Gaussian samples leave [-1, 1].
    env = _vec_env(make_env, 2, "counter")
    model = PPO("MlpPolicy", env, seed=0, **dict(TINY, policy_kwargs=dict(net_arch=[16], log_std_init=2.0)))
    model.learn(total_timesteps=32)
    buffer = model.rollout_buffer
    assert np.abs(buffer.actions).max() > 1.0, "the buffer keeps the unclipped Gaussian actions"
    expected = np.zeros((16, 2), np.float32)
    expected[6::7] = 1.0  # steps 7 and 14 of each env (0-based 6 and 13) end by truncation
    np.testing.assert_array_equal(buffer.timeouts, expected)
    # the terminal observation is [7, 14, 21] + 100, not the reset one
    np.testing.assert_allclose(buffer.timeout_observations[6, 0], np.array([7, 14, 21]) + 100.0)
    np.testing.assert_array_equal(buffer.episode_starts[7], [1.0, 1.0])


def test_target_kl_stops_epochs_early(make_env):
    env = _vec_env(make_env, 1)
    kwargs = dict(TINY, n_epochs=10, batch_size=4, learning_rate=0.05)
    model = PPO("MlpPolicy", env, seed=0, target_kl=1e-6, **kwargs)
    model.learn(total_timesteps=32)
    assert 2 <= model._n_updates < 2 * 10
    assert model.logger.name_to_value["train/n_updates"] == model._n_updates


def test_target_kl_set_or_cleared_after_construction_is_obeyed(make_env):
    """target_kl None compiles no early stop; setting it later rebuilds the update with one (and clearing it
    rebuilds it without), as SB3 reads self.target_kl at every update."""
    kwargs = dict(TINY, n_epochs=10, batch_size=4, learning_rate=0.05)
    model = PPO("MlpPolicy", _vec_env(make_env, 1), seed=0, **kwargs)
    model.learn(total_timesteps=16)
    assert model._n_updates == 10
    model.target_kl = 1e-6
    model.learn(total_timesteps=16, reset_num_timesteps=False)
    assert model._fns.config.early_stop
    assert 10 < model._n_updates < 20, "the limit set after construction did not stop the epochs"
    model.target_kl = None
    before = model._n_updates
    model.learn(total_timesteps=16, reset_num_timesteps=False)
    assert not model._fns.config.early_stop and model._n_updates == before + 10


def test_compiles_once(make_env):
    model = PPO(
        "MlpPolicy",
        _vec_env(make_env, 2),
        seed=0,
        learning_rate=lambda p: 1e-3 * p,
        clip_range=lambda p: 0.1 + 0.1 * p,
        **TINY,
    )
    model.learn(total_timesteps=64)
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model._driver.jit_train._cache_size() == 1
    assert model._driver.jit_collect._cache_size() == 1


def test_save_load_round_trip(make_env, tmp_path):
    env = _vec_env(make_env, 1, action_space=spaces.Discrete(3))
    model = PPO("MlpPolicy", env, seed=0, **TINY)
    model.learn(total_timesteps=32)
    obs = env.reset()
    expected, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "ppo")
    loaded = PPO.load(tmp_path / "ppo", env=env)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    assert loaded.n_steps == 16 and loaded.batch_size == 16 and loaded.clip_range(1.0) == pytest.approx(0.2)
    loaded.learn(total_timesteps=16)  # trains on after loading

    params = model.get_parameters()
    fresh = PPO("MlpPolicy", env, seed=1, **TINY)
    fresh.set_parameters(params)
    np.testing.assert_array_equal(fresh.predict(obs, deterministic=True)[0], expected)


def test_argument_errors(make_env):
    env = _vec_env(make_env, 1)
    with pytest.raises((AssertionError, ValueError), match="batch_size"):
        PPO("MlpPolicy", env, batch_size=1)
    with pytest.raises((AssertionError, ValueError), match="n_steps \\* n_envs"):
        PPO("MlpPolicy", env, n_steps=1, batch_size=2)
    with pytest.raises((AssertionError, ValueError), match="clip_range_vf"):
        PPO("MlpPolicy", env, clip_range_vf=-0.1, **TINY)
    with pytest.raises((AssertionError, ValueError), match="Unsupported policy_kwargs"):
        PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs=dict(qf_arch=[3]))
    with pytest.raises((AssertionError, ValueError), match="net_arch dict keys"):
        PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs=dict(net_arch=dict(qf=[3])))
    with pytest.raises((AssertionError, ValueError), match="action spaces"):
        PPO("MlpPolicy", make_env("box", action_space=spaces.Tuple([spaces.Discrete(2)])))
    with pytest.warns(UserWarning, match="truncated mini-batch of size 6"):
        PPO("MlpPolicy", env, n_steps=16, batch_size=10, _init_setup_model=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        PPO("MlpPolicy", env, n_steps=16, batch_size=8, _init_setup_model=False)


def test_logger_keys_written(make_env, tmp_path):
    model = PPO("MlpPolicy", _vec_env(make_env, 1), seed=0, **TINY)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(total_timesteps=48)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("train/approx_kl", "train/std", "time/iterations", "time/fps", "rollout/ep_rew_mean"):
        assert key in header, key


def _cartpole_model(seed: int) -> PPO:
    # RL Zoo's CartPole-v1 hyperparameters (constant learning rate), smaller networks.
    env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    return PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=256,
        gae_lambda=0.8,
        gamma=0.98,
        n_epochs=20,
        learning_rate=1e-3,
        seed=seed,
        policy_kwargs=dict(net_arch=[32, 32]),
    )


def test_learns_cartpole():
    # 30k steps: at 20k the return still swings with the seed and the machine's float rounding (seeds 0-3 gave
    # 112-472 on a 2-core AMD EPYC without AVX-512, seed 0 just under 150, which had passed on CI before); at 30k
    # the same seeds gave 418-500 there.
    model = _cartpole_model(seed=0).learn(total_timesteps=30_000)
    mean_return, _ = evaluate_policy(model, make_vec_env("CartPole-v1", n_envs=1, seed=100), n_eval_episodes=10)
    assert mean_return > 150, mean_return


@pytest.mark.expensive
def test_solves_cartpole():
    model = _cartpole_model(seed=0).learn(total_timesteps=60_000)
    mean_return, _ = evaluate_policy(model, make_vec_env("CartPole-v1", n_envs=1, seed=100), n_eval_episodes=10)
    assert mean_return >= 475, mean_return


def test_jax_key_advances_between_predicts(make_env):
    model = PPO("MlpPolicy", _vec_env(make_env, 1), seed=0, **TINY)
    key = np.asarray(jax.random.key_data(model.state.key)) if hasattr(jax.random, "key_data") else None
    obs = np.zeros((1, 3), np.float32)
    a1, _ = model.predict(obs)
    a2, _ = model.predict(obs)
    assert not np.allclose(a1, a2)
    if key is not None:
        assert not np.array_equal(np.asarray(jax.random.key_data(model.state.key)), key)


# -- gSDE ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sde_sample_freq", [-1, 4])
def test_gsde_resamples_at_rollout_start_and_every_n_steps(make_env, sde_sample_freq):
    model = PPO(
        "MlpPolicy",
        _vec_env(make_env, 2, action_space=ACTION_SPACES["box"]),
        use_sde=True,
        sde_sample_freq=sde_sample_freq,
        seed=0,
        **TINY,
    )
    calls: list[tuple[int, int]] = []
    collect = model._driver.jit_collect

    def recording(params, obs, rollout_key, step, noise_index):
        calls.append((int(step), int(noise_index), tuple(np.asarray(jax.random.key_data(rollout_key)).ravel())))
        return collect(params, obs, rollout_key, step, noise_index)

    model._driver.jit_collect = recording
    model.learn(total_timesteps=64)  # two rollouts of 16 steps
    steps = np.arange(16)
    expected = steps // 4 if sde_sample_freq == 4 else np.zeros(16, int)
    assert [c[1] for c in calls] == list(expected) * 2
    assert calls[0][2] != calls[16][2], "each rollout draws new matrices"
    assert model.state.policy.params["params"]["log_std"].shape == (16, 2)  # (latent_dim, action_dim): full_std

    # Between resample points the matrices are the same: the noise is the same function of the features.
    params, key = model.state.policy.params, model._rollout_key
    obs = np.random.default_rng(0).uniform(-1, 1, (2, 3)).astype(np.float32)
    a0 = np.asarray(collect(params, obs, key, np.int32(0), np.int32(0)))
    a1 = np.asarray(collect(params, obs, key, np.int32(3), np.int32(0)))
    a2 = np.asarray(collect(params, obs, key, np.int32(4), np.int32(1)))
    np.testing.assert_array_equal(a0, a1)
    assert not np.allclose(a0, a2)


def test_gsde_log_prob_is_gaussian_with_sigma_hat(make_env):
    model = PPO("MlpPolicy", _vec_env(make_env, 1, action_space=ACTION_SPACES["box"]), use_sde=True, seed=0, **TINY)
    fns, params = model._fns, model.state.policy.params
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (6, 3)).astype(np.float32)
    actions = rng.normal(size=(6, 2)).astype(np.float32)
    _, log_prob, entropy = fns.evaluate_actions(params, obs, actions)
    mean, latent = (np.asarray(x) for x in fns.network.apply(params, obs, method=type(fns.network).policy))
    std = np.exp(np.asarray(params["params"]["log_std"]))
    sigma_hat = np.sqrt((latent**2) @ (std**2) + 1e-6)
    ref = np.sum(-0.5 * ((actions - mean) / sigma_hat) ** 2 - np.log(sigma_hat) - 0.5 * np.log(2 * np.pi), axis=-1)
    np.testing.assert_allclose(np.asarray(log_prob), ref, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(entropy), np.sum(0.5 + 0.5 * np.log(2 * np.pi) + np.log(sigma_hat), -1), rtol=1e-5)


def test_gsde_save_load_and_errors(make_env, tmp_path):
    env = _vec_env(make_env, 1, action_space=ACTION_SPACES["box"])
    model = PPO("MlpPolicy", env, use_sde=True, seed=0, **dict(TINY, policy_kwargs=dict(net_arch=[16], full_std=False)))
    model.learn(total_timesteps=32)
    assert model.state.policy.params["params"]["log_std"].shape == (16, 1)
    obs = env.reset()
    model.save(tmp_path / "ppo_sde")
    loaded = PPO.load(tmp_path / "ppo_sde")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    with pytest.raises((AssertionError, ValueError), match="Box action space"):
        PPO("MlpPolicy", _vec_env(make_env, 1, action_space=spaces.Discrete(3)), use_sde=True, **TINY)
    with pytest.raises((AssertionError, ValueError), match="squash_output"):
        PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs=dict(squash_output=True))


@pytest.mark.expensive
def test_gsde_learns_pendulum():
    # RL Zoo's gSDE hyperparameters for Pendulum-v1.
    env = make_vec_env("Pendulum-v1", n_envs=4, seed=0)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=1024,
        gamma=0.9,
        n_epochs=10,
        learning_rate=1e-3,
        use_sde=True,
        sde_sample_freq=4,
        seed=0,
    ).learn(total_timesteps=100_000)
    mean_return, _ = evaluate_policy(model, make_vec_env("Pendulum-v1", n_envs=1, seed=100), n_eval_episodes=10)
    assert mean_return > -400, mean_return
