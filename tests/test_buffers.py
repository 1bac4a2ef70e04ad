"""The device replay buffer: layout, sampling, time-outs, n-step returns, memory optimization."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.buffers import NStepReplayBuffer, ReplayBuffer, sample_transitions
from sbx_fast.common.errors import SbxFastInputError

OBS = spaces.Box(-np.inf, np.inf, (2,), np.float32)
ACT = spaces.Box(-1, 1, (1,), np.float32)


def fill(buffer, steps, n_envs=1, done_every=None, timeout_at=()):
    for t in range(steps):
        obs = np.full((n_envs, 2), t, np.float32) + np.arange(n_envs)[:, None] * 1000
        done = np.array([done_every is not None and (t + 1) % done_every == 0] * n_envs)
        infos = [{"TimeLimit.truncated": t in timeout_at} for _ in range(n_envs)]
        buffer.add(
            obs,
            obs + 0.5,
            np.full((n_envs, 1), t / 100, np.float32),
            np.full(n_envs, float(t)),
            done | (t in timeout_at),
            infos,
        )


@pytest.mark.parametrize("chunk_size", [1, 3])
def test_rows_land_in_sb3_layout(chunk_size):
    buffer = ReplayBuffer(10, OBS, ACT, n_envs=2, chunk_size=chunk_size)
    assert buffer.buffer_size == 5
    fill(buffer, 7, n_envs=2)
    assert buffer.full and buffer.pos == 2 and buffer.size() == 5
    obs = buffer.observations
    # Ring: rows 0 and 1 were overwritten by steps 5 and 6.
    np.testing.assert_array_equal(obs[:, 0, 0], [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(obs[:, 1, 0], [1005, 1006, 1002, 1003, 1004])
    np.testing.assert_array_equal(buffer.next_observations[:, 0, 0], [5.5, 6.5, 2.5, 3.5, 4.5])
    np.testing.assert_array_equal(buffer.rewards[:, 0], [5, 6, 2, 3, 4])


def test_sample_only_valid_rows_and_timeouts_are_not_dones():
    buffer = ReplayBuffer(100, OBS, ACT)
    fill(buffer, 10, done_every=4, timeout_at=(6,))
    batch = buffer.sample(512, key=jax.random.PRNGKey(0))
    t = np.asarray(batch.observations[:, 0])
    assert set(t.astype(int)) <= set(range(10))
    np.testing.assert_allclose(batch.next_observations[:, 0], t + 0.5)
    np.testing.assert_allclose(batch.rewards, t)
    # done at t=3 and t=7 (terminations); t=6 is a time-out: bootstrapped, so done = 0.
    np.testing.assert_array_equal(np.asarray(batch.dones), np.isin(t, [3, 7]).astype(np.float32))
    np.testing.assert_allclose(batch.discounts, 0.99)


def test_optimize_memory_usage_reads_next_obs_from_the_following_row():
    with pytest.raises(SbxFastInputError, match="handle_timeout_termination"):
        ReplayBuffer(10, OBS, ACT, optimize_memory_usage=True)
    buffer = ReplayBuffer(6, OBS, ACT, optimize_memory_usage=True, handle_timeout_termination=False, chunk_size=2)
    assert buffer.data.next_observations is None
    for t in range(8):
        buffer.add(np.full((1, 2), t), np.full((1, 2), t + 1), np.zeros((1, 1)), np.array([t]), np.array([False]), [{}])
    batch = buffer.sample(256, key=jax.random.PRNGKey(1))
    np.testing.assert_allclose(batch.next_observations, batch.observations + 1)
    # The row being written next (pos) is never sampled: its successor is stale.
    assert 8 not in set(np.asarray(batch.observations[:, 0]).astype(int))


def np_nstep(rewards, dones, timeouts, i, n, gamma, newest):
    total, k = 0.0, 0
    for k in range(n):
        total += gamma**k * rewards[i + k]
        if dones[i + k] or timeouts[i + k] or i + k == newest:
            break
    return total, gamma ** (k + 1), i + k


def test_n_step_returns_match_a_direct_computation():
    gamma, n = 0.9, 3
    buffer = NStepReplayBuffer(100, OBS, ACT, n_steps=n, gamma=gamma)
    fill(buffer, 12, done_every=5, timeout_at=(7,))
    batch = buffer.sample(400, key=jax.random.PRNGKey(2))
    rewards = np.arange(12.0)
    dones = np.array([(t + 1) % 5 == 0 or t == 7 for t in range(12)])
    timeouts = np.array([t == 7 for t in range(12)])
    for obs, r, disc, nxt, d in zip(
        batch.observations[:, 0], batch.rewards, batch.discounts, batch.next_observations[:, 0], batch.dones, strict=True
    ):
        i = int(obs)
        expected_r, expected_disc, last = np_nstep(rewards, dones, timeouts, i, n, gamma, newest=11)
        assert r == pytest.approx(expected_r, rel=1e-5)
        assert disc == pytest.approx(expected_disc, rel=1e-5)
        assert nxt == pytest.approx(last + 0.5)
        assert d == float(dones[last] and not timeouts[last])


def test_vecnormalize_statistics_normalize_at_sampling():
    from sbx_fast.common.buffers import NormStats

    buffer = ReplayBuffer(100, OBS, ACT)
    fill(buffer, 5)
    stats = NormStats(
        obs_mean=np.array([2.0, 2.0], np.float32),
        obs_var=np.array([4.0, 4.0], np.float32),
        clip_obs=np.float32(10.0),
        reward_var=np.asarray(9.0, np.float32),
        clip_reward=np.float32(10.0),
        epsilon=np.float32(1e-8),
    )
    batch = sample_transitions(buffer.data, jax.random.PRNGKey(0), 64, jnp.int32(buffer.pos), jnp.bool_(False), 0.99, 1, stats)
    raw_t = np.asarray(batch.rewards) * 3.0  # rewards equal t before scaling
    np.testing.assert_allclose(batch.observations[:, 0], (raw_t - 2.0) / 2.0, rtol=1e-5, atol=1e-5)
    # Storage keeps the raw values.
    np.testing.assert_array_equal(buffer.observations[:5, 0, 0], np.arange(5))


def test_dict_observations_and_pickle_round_trip(tmp_path):
    import pickle

    space = spaces.Dict({"a": spaces.Box(-1, 1, (2,), np.float32), "b": spaces.Discrete(3)})
    buffer = ReplayBuffer(20, space, ACT)
    for t in range(4):
        obs = {"a": np.full((1, 2), t / 10, np.float32), "b": np.array([t % 3])}
        buffer.add(obs, obs, np.zeros((1, 1)), np.array([t]), np.array([False]), [{}])
    clone = pickle.loads(pickle.dumps(buffer))
    np.testing.assert_array_equal(clone.observations["b"][:4, 0], [0, 1, 2, 0])
    np.testing.assert_array_equal(clone.observations["a"], buffer.observations["a"])
    assert clone.pos == 4


def test_add_rejects_wrong_observation_shape():
    buffer = ReplayBuffer(10, OBS, ACT)
    with pytest.raises(SbxFastInputError, match="Unexpected observation shape"):
        buffer.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1)), np.zeros(1), np.zeros(1), [{}])
