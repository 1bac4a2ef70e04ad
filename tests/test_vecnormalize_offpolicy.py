"""VecNormalize with an off-policy algorithm, as SB3 does it: the replay buffer keeps the raw observations
and rewards, and every minibatch is normalized when sampled, with the statistics current at that time."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import numpy as np

from sbx_fast import SAC
from sbx_fast.common.monitor import Monitor
from sbx_fast.common.vec_env import DummyVecEnv, VecNormalize

EP_LENGTH = 7  # CounterEnv's default: obs [t, 2 t, 3 t] + 100, reward t + 10, truncated at t = 7


def raw_obs(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, np.float32)
    return np.stack([t, 2 * t, 3 * t], axis=-1) + np.float32(100.0)


class RecordObs(gym.Wrapper):
    """Keeps every observation and reward the env produced (before any VecEnv wrapper saw them)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observations: list[Any] = []
        self.rewards: list[float] = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.observations.append(obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.observations.append(obs)
        self.rewards.append(reward)
        return obs, reward, terminated, truncated, info


def normalized_counter_env(make_env, **kwargs) -> VecNormalize:
    return VecNormalize(DummyVecEnv([lambda: Monitor(make_env("counter"))]), **kwargs)


def test_buffer_stores_raw_observations_and_rewards(make_env, tiny_kwargs):
    tiny_kwargs["learning_starts"] = 0
    env = normalized_counter_env(make_env, norm_obs=True, norm_reward=True)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=21)
    buffer = model.replay_buffer
    t = np.arange(21) % EP_LENGTH
    np.testing.assert_array_equal(buffer.observations[:21, 0], raw_obs(t))
    np.testing.assert_array_equal(buffer.rewards[:21, 0], t + 11.0)
    # Next observations are raw too; at an episode's end it is the terminal observation (t = 7), not the
    # reset one, un-normalized again (hence the tolerance).
    np.testing.assert_allclose(buffer.next_observations[:21, 0], raw_obs(t + 1), rtol=1e-5)
    # The statistics did move (so raw and normalized values really differ).
    assert np.all(np.abs(env.obs_rms.mean - raw_obs(3)) < 3)


def test_terminal_observation_stored_raw_even_when_clipped(make_env, tiny_kwargs):
    """With a small clip_obs the normalized terminal observation is clipped; the stored next observation must
    still be the env's raw terminal observation, not the un-normalized clipped value."""
    tiny_kwargs["learning_starts"] = 1000
    env = normalized_counter_env(make_env, norm_obs=True, norm_reward=False, clip_obs=0.5)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=14)
    buffer = model.replay_buffer
    for end in (EP_LENGTH - 1, 2 * EP_LENGTH - 1):
        np.testing.assert_allclose(buffer.next_observations[end, 0], raw_obs(EP_LENGTH), rtol=1e-5)


def test_sampling_normalizes_with_current_statistics(make_env, tiny_kwargs):
    tiny_kwargs["learning_starts"] = 1000
    env = normalized_counter_env(make_env, norm_obs=True, norm_reward=True, clip_obs=1000.0, clip_reward=1000.0)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=21)
    buffer = model.replay_buffer

    # Statistics chosen so that normalized values are exact: obs -> (obs - 100) / 2, reward -> reward / 4.
    env.obs_rms.mean = np.full(3, 100.0)
    env.obs_rms.var = np.full(3, 4.0)
    env.ret_rms.var = np.array(16.0)
    batch = buffer.sample(64, env=env, key=jax.random.PRNGKey(0))
    obs, next_obs, rewards = np.asarray(batch.observations), np.asarray(batch.next_observations), np.asarray(batch.rewards)
    t = obs[:, 0] * 2  # recovers the step index of each sampled row
    np.testing.assert_allclose(t, np.round(t), atol=1e-5)
    assert set(np.round(t).astype(int)) <= set(range(EP_LENGTH))
    np.testing.assert_allclose(obs, (raw_obs(t) - 100.0) / 2.0, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(next_obs, (raw_obs(t + 1) - 100.0) / 2.0, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(rewards, (t + 11.0) / 4.0, rtol=1e-5)

    # New statistics, the same stored data: the next sample follows them.
    env.obs_rms.mean = np.zeros(3)
    env.obs_rms.var = np.ones(3)
    env.ret_rms.var = np.array(1.0)
    batch = buffer.sample(64, env=env, key=jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(batch.observations), raw_obs(t), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(batch.rewards), t + 11.0, rtol=1e-5)

    # Without an env, samples are raw.
    batch = buffer.sample(64, key=jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(batch.observations), raw_obs(t), rtol=1e-6)


def test_training_sees_normalized_batches(make_env, tiny_kwargs):
    """Black box: SAC on VecNormalize with frozen statistics trains exactly like SAC on an env that
    normalizes its own observations and rewards the same way."""
    tiny_kwargs["learning_starts"] = 5

    normalized = VecNormalize(
        DummyVecEnv([lambda: Monitor(make_env("counter"))]), training=False, norm_obs=True, norm_reward=True, clip_obs=1000.0
    )
    normalized.obs_rms.mean = np.full(3, 100.0)
    normalized.obs_rms.var = np.full(3, 4.0)
    normalized.ret_rms.var = np.array(16.0)

    def self_normalizing_env() -> gym.Env:
        env = make_env("counter")
        env = gym.wrappers.TransformObservation(env, lambda o: ((o - 100.0) / 2.0).astype(np.float32), env.observation_space)
        env = gym.wrappers.TransformReward(env, lambda r: r / 4.0)
        return Monitor(env)

    model_a = SAC("MlpPolicy", normalized, seed=0, **tiny_kwargs).learn(total_timesteps=30)
    model_b = SAC("MlpPolicy", DummyVecEnv([self_normalizing_env]), seed=0, **tiny_kwargs).learn(total_timesteps=30)
    # The buffers differ (raw against pre-normalized) ...
    assert model_a.replay_buffer.observations[0, 0, 0] == 100.0
    assert model_b.replay_buffer.observations[0, 0, 0] == 0.0
    # ... the training does not.
    for a, b in zip(
        jax.tree_util.tree_leaves(model_a.get_parameters()["critic"]["params"]),
        jax.tree_util.tree_leaves(model_b.get_parameters()["critic"]["params"]),
        strict=True,
    ):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_dict_observations_stored_raw(make_env, tiny_kwargs):
    tiny_kwargs["learning_starts"] = 1000
    recorder = RecordObs(make_env("dict"))
    env = VecNormalize(DummyVecEnv([lambda: Monitor(recorder)]), norm_obs_keys=["vec", "mat"])
    model = SAC("MultiInputPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=15)
    stored = model.replay_buffer.observations
    # No episode ended within 15 steps (ep_length 20): row i is the i-th observation the env produced.
    for key in ("vec", "mat", "discrete"):
        expected = np.stack([np.asarray(obs[key]) for obs in recorder.observations[:15]])
        np.testing.assert_allclose(stored[key][:15, 0], expected, rtol=1e-6)
    np.testing.assert_allclose(model.replay_buffer.rewards[:15, 0], recorder.rewards[:15], rtol=1e-6)
    assert not np.allclose(env.obs_rms["vec"].mean, 0.0)
