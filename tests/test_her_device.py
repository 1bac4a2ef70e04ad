"""Hindsight Experience Replay on the device driver (sbx_fast.her.device): the episode index and the relabelled
draws inside the compiled loop, for JAX goal envs.

The index is checked step by step against the host HerReplayBuffer's (SB3's bookkeeping) on random episode
ends, ring wrap-around included; the draws on a stored ring whose achieved goals name (episode, step), so that
every relabelled goal says where it came from (same episode, the strategy's window, the relabelled fraction,
compute_reward's reward); learn() runs SAC + HER on a tiny JAX goal env, continues, saves and reloads its buffer;
``-m expensive``: the MJX neck.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import SAC, HerReplayBuffer
from sbx_fast.common.buffers import ReplayData
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.envs.batched import batch_jax_env
from sbx_fast.envs.jax_env import JaxEnv, State
from sbx_fast.her import GoalSelectionStrategy
from sbx_fast.her.device import (
    DeviceHerSpec,
    draw_relabelled,
    drawable,
    empty_index,
    index_from_buffer,
    index_to_buffer,
    record_step,
    spec_for,
)
from sbx_fast.her.goal_sampling import n_relabelled


class PointGoal(JaxEnv):
    """A point in the plane moved by its actions toward a goal; sparse reward -1 until within ``tolerance``."""

    def __init__(self, horizon: int = 10, tolerance: float = 0.15) -> None:
        self.horizon, self.tolerance = horizon, tolerance

    def reset(self, rng: jax.Array) -> State:
        rng, k_pos, k_goal = jax.random.split(rng, 3)
        pos = jax.random.uniform(k_pos, (2,), jnp.float32, -1.0, 1.0)
        goal = jax.random.uniform(k_goal, (2,), jnp.float32, -1.0, 1.0)
        info = {"rng": rng, "steps": jnp.int32(0), "goal": goal, "truncation": jnp.float32(0.0)}
        zero = jnp.float32(0.0)
        return State(None, self._obs(pos, goal), zero, zero, {"distance": jnp.linalg.norm(pos - goal)}, info)

    def step(self, state: State, action: jax.Array) -> State:
        pos = jnp.clip(state.obs["achieved_goal"] + 0.25 * jnp.clip(action, -1.0, 1.0), -1.0, 1.0)
        goal = state.info["goal"]
        reward = self.compute_reward(pos, goal, {})
        steps = state.info["steps"] + 1
        success = reward == 0.0
        truncated = (steps >= self.horizon) & ~success
        info = {**state.info, "steps": steps, "truncation": truncated.astype(jnp.float32)}
        metrics = {"distance": jnp.linalg.norm(pos - goal)}
        done = (success | truncated).astype(jnp.float32)
        return state.replace(obs=self._obs(pos, goal), reward=reward, done=done, metrics=metrics, info=info)

    def compute_reward(self, achieved_goal: jax.Array, desired_goal: jax.Array, info: dict) -> jax.Array:
        """-1 where the goal is missed, 0 where reached (batched over leading axes)."""
        return -(jnp.linalg.norm(achieved_goal - desired_goal, axis=-1) > self.tolerance).astype(jnp.float32)

    def _obs(self, pos: jax.Array, goal: jax.Array) -> dict:
        return {"observation": pos, "achieved_goal": pos, "desired_goal": goal}

    @property
    def observation_size(self) -> int:
        return 6

    @property
    def action_size(self) -> int:
        return 2

    @property
    def observation_space(self) -> spaces.Dict:
        box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        return spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})


def _host_buffer(size: int, n_envs: int) -> HerReplayBuffer:
    box = spaces.Box(-1000.0, 1000.0, (2,), np.float32)
    space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
    return HerReplayBuffer(size * n_envs, space, spaces.Box(-1.0, 1.0, (1,), np.float32), env=None, n_envs=n_envs)


def test_the_index_is_sb3s_step_by_step_through_ring_wraps():
    size, n_envs = 13, 3
    rng = np.random.default_rng(0)
    host = _host_buffer(size, n_envs)
    index = empty_index(size, n_envs)
    step = jax.jit(record_step)
    zeros = np.zeros((n_envs, 2), np.float32)
    obs = {"observation": zeros, "achieved_goal": zeros, "desired_goal": zeros}
    for t in range(4 * size):
        dones = rng.random(n_envs) < 0.3
        pos = host.pos
        host.add(obs, obs, np.zeros((n_envs, 1), np.float32), np.zeros(n_envs), dones, [{}] * n_envs)
        index = step(index, jnp.int32(pos), jnp.asarray(dones), jnp.bool_(True))
        if t == 20:  # an inactive step (the chunk's padding) changes nothing
            assert jax.tree_util.tree_all(
                jax.tree.map(np.array_equal, index, step(index, jnp.int32(pos), jnp.ones(n_envs, bool), jnp.bool_(False)))
            )
        lengths, _ = drawable(index)
        np.testing.assert_array_equal(np.asarray(lengths), host.ep_length, err_msg=f"step {t}")
        np.testing.assert_array_equal(np.asarray(index.current_start), host._current_ep_start)
    # The host buffer's index, moved to the device and back, is the same index.
    moved = index_from_buffer(host)
    np.testing.assert_array_equal(np.asarray(drawable(moved)[0]), host.ep_length)
    ep_length = host.ep_length.copy()
    host.data = host.data  # index_to_buffer reads the storage's achieved goals
    index_to_buffer(host, moved)
    np.testing.assert_array_equal(host.ep_length, ep_length)


def _labelled_ring(size: int, n_envs: int, seed: int) -> tuple[ReplayData, object, np.ndarray]:
    """A full ring written by random episodes; each row's achieved goal is (episode id, step in episode)."""
    rng = np.random.default_rng(seed)
    index = empty_index(size, n_envs)
    achieved = np.zeros((size, n_envs, 2), np.float32)
    episode, step_in = np.arange(n_envs) * 1000, np.zeros(n_envs, np.int64)
    for t in range(size + size // 2):
        pos = t % size
        achieved[pos, :, 0], achieved[pos, :, 1] = episode, step_in
        dones = rng.random(n_envs) < 0.15
        index = record_step(index, jnp.int32(pos), jnp.asarray(dones), jnp.bool_(True))
        step_in = np.where(dones, 0, step_in + 1)
        episode = np.where(dones, episode + 1, episode)
    goal = jnp.asarray(achieved)
    obs = {"observation": goal, "achieved_goal": goal, "desired_goal": jnp.full_like(goal, -1.0)}
    zeros = jnp.zeros((size, n_envs), jnp.float32)
    data = ReplayData(obs, obs, jnp.zeros((size, n_envs, 1)), zeros, zeros, zeros)
    return data, index, achieved


def _reward(achieved: jax.Array, desired: jax.Array, info: dict) -> jax.Array:
    return -jnp.any(achieved != desired, axis=-1).astype(jnp.float32)


@pytest.mark.parametrize("strategy", list(GoalSelectionStrategy))
def test_relabelled_goals_come_from_the_same_episode_within_the_strategys_window(strategy):
    size, n_envs, batch, n_batches, n_goal = 200, 3, 64, 40, 4
    data, index, achieved = _labelled_ring(size, n_envs, seed=1)
    spec = DeviceHerSpec(n_goal, strategy, _reward)
    draw = jax.jit(draw_relabelled, static_argnums=(0, 4, 5))
    drawn, count = draw(spec, index, data, jax.random.PRNGKey(3), n_batches, batch)
    assert int(draw(spec, empty_index(size, n_envs), data, jax.random.PRNGKey(3), n_batches, batch)[1]) == 0  # no episode
    lengths = np.asarray(drawable(index)[0])
    assert int(count) == int((lengths > 0).sum()) > 0
    rows, envs = np.asarray(drawn.indices), np.asarray(drawn.envs)
    assert (lengths[rows, envs] > 0).all()  # only finished, intact episodes
    n_virtual = n_relabelled(n_goal, batch)
    assert drawn.goals.shape == (n_batches, n_virtual, 2)
    v_rows, v_envs = rows[:, batch - n_virtual :], envs[:, batch - n_virtual :]
    mine, goals = achieved[v_rows, v_envs], np.asarray(drawn.goals)
    assert (goals[..., 0] == mine[..., 0]).all()  # the same episode
    offset, length = goals[..., 1] - mine[..., 1], lengths[v_rows, v_envs]
    step_in_episode = mine[..., 1]
    if strategy == GoalSelectionStrategy.FINAL:
        assert (goals[..., 1] == length - 1).all()
    elif strategy == GoalSelectionStrategy.FUTURE:
        assert (offset >= 0).all() and (goals[..., 1] <= length - 1).all()
        assert (offset == 0).any() and (offset > 0).any()  # inclusive of the transition itself, as SB3
        # Uniform over [t, T - 1]: the mean position in the window is one half.
        window = np.maximum(length - 1 - step_in_episode, 1)
        frac = offset[length - 1 - step_in_episode > 0] / window[length - 1 - step_in_episode > 0]
        assert abs(frac.mean() - 0.5) < 0.05
    else:
        assert (goals[..., 1] >= 0).all() and (goals[..., 1] <= length - 1).all()
        assert abs((goals[..., 1] / np.maximum(length - 1, 1)).mean() - 0.5) < 0.05
    expected = -np.any(mine != goals, axis=-1).astype(np.float32)
    np.testing.assert_array_equal(np.asarray(drawn.rewards), expected)  # compute_reward's
    # Rows are uniform over the drawable ones: each env column's share matches its share of drawable rows.
    share = np.bincount(envs.reshape(-1), minlength=n_envs) / envs.size
    np.testing.assert_allclose(share, (lengths > 0).sum(0) / (lengths > 0).sum(), atol=0.03)


def _sac(env: JaxEnv, n_envs: int = 4, model_kwargs: dict | None = None, **her_kwargs) -> SAC:
    kwargs = {"n_sampled_goal": 4, "goal_selection_strategy": "future", **her_kwargs}
    model = SAC(
        "MultiInputPolicy",
        env,
        n_envs=n_envs,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=kwargs,
        **{
            "learning_starts": 200,
            "batch_size": 64,
            "buffer_size": 4000,
            "policy_kwargs": {"net_arch": [32, 32]},
            "seed": 0,
            **(model_kwargs or {}),
        },
    )
    model.device_chunk_steps = 25  # one compiled chunk for every learn() call below
    return model


@pytest.mark.expensive  # ~35 s; HER's learning on the host driver runs by default (tests/test_her.py)
def test_sac_her_learns_on_the_device_driver_and_the_buffer_follows(tmp_path):
    model = _sac(PointGoal(), copy_info_dict=True)
    assert model._driver.on_device
    model.learn(1200)
    buffer = model.replay_buffer
    assert buffer.ep_length.max() > 0 and (buffer.ep_length <= 10).all()  # the device index, written back
    # The host copy draws from it (a manual train() on the host path works too).
    assert model.replay_buffer.sample(16) is not None
    model.learn(400, reset_num_timesteps=False)
    assert model.num_timesteps == 1600
    path = tmp_path / "buffer"
    model.save_replay_buffer(path)
    before = buffer.ep_length.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the running episodes are truncated
        model.load_replay_buffer(path)
    assert ((model.replay_buffer.ep_length > 0) >= (before > 0)).all()
    model.learn(200, reset_num_timesteps=False)


def test_a_jax_env_without_a_pure_vectorized_compute_reward_is_refused():
    class NoReward(PointGoal):
        compute_reward = None

    with pytest.raises(SbxFastInputError, match="compute_reward"):
        _sac(NoReward()).learn(10)

    class NumpyReward(PointGoal):
        def compute_reward(self, achieved_goal, desired_goal, info):
            return np.asarray(achieved_goal).sum(-1)  # not traceable

    buffer = _host_buffer(8, 1)
    with pytest.raises(SbxFastInputError, match="pure JAX function"):
        spec_for(buffer, batch_jax_env(NumpyReward()))

    class OneReward(PointGoal):
        def compute_reward(self, achieved_goal, desired_goal, info):
            return jnp.sum(achieved_goal)  # not vectorized

    with pytest.raises(SbxFastInputError, match="vectorized"):
        spec_for(buffer, batch_jax_env(OneReward()))
    assert spec_for(buffer, batch_jax_env(PointGoal())).n_sampled_goal == 4


@pytest.mark.expensive
def test_her_learns_a_sparse_goal_faster_than_without():
    """Sparse-reward point reaching: with relabelling the success rate after the same budget is far higher."""
    rates = {}
    for n_goal in (4, 0):
        fast = {"gradient_steps": -1, "learning_rate": 1e-3, "policy_kwargs": {"net_arch": [64, 64]}}
        model = _sac(PointGoal(tolerance=0.1), model_kwargs=fast, n_sampled_goal=n_goal)
        model.learn(2000)
        rates[n_goal] = float(np.mean([ep["r"] > -10 for ep in list(model.ep_info_buffer)[-40:]]))
    assert rates[4] > 0.6 and rates[4] > rates[0] + 0.3, rates


@pytest.mark.expensive
def test_learning_before_an_episode_ends_is_sb3s_error():
    model = _sac(PointGoal(horizon=50, tolerance=0.0), n_envs=1, model_kwargs={"learning_starts": 5})  # never a success
    with pytest.raises(RuntimeError, match="Unable to sample before the end of the first episode"):
        model.learn(40)


@pytest.mark.expensive
def test_sac_her_on_the_mjx_neck():
    """SAC + HER learns on the MJX neck on the device; the run's own draws relabel with goals achieved later in
    the same episode, rewarded by the neck's compute_reward with each transition's stored continuity cost."""
    from sbx_fast.envs.neck.mjx_env import TendonNeckMJX

    env = TendonNeckMJX(goal_conditioned=True, episode_seconds=1.0)
    model = _sac(env, n_envs=4, model_kwargs={"learning_starts": 400}, copy_info_dict=True)
    model.learn(800)
    run = model._jit_device
    index, data = run.carry.episodes, run.carry.data
    drawn, count = draw_relabelled(run.spec.her, index, data, jax.random.PRNGKey(0), 4, 64)
    lengths, offsets = (np.asarray(x) for x in drawable(index))
    assert int(count) == int((lengths > 0).sum()) > 0
    achieved = np.asarray(data.next_observations["achieved_goal"])
    stored_cost = np.asarray(index.infos["continuity_cost"])
    size, n_virtual = lengths.shape[0], drawn.goals.shape[1]
    rows, envs = np.asarray(drawn.indices)[:, -n_virtual:], np.asarray(drawn.envs)[:, -n_virtual:]
    starts = np.asarray(index.ep_start)
    for row, column, goal in zip(rows.ravel(), envs.ravel(), np.asarray(drawn.goals).reshape(-1, 7), strict=True):
        window = (starts[row, column] + np.arange(offsets[row, column], lengths[row, column])) % size
        assert np.any(np.all(achieved[window, column] == goal, axis=-1))  # a later goal of the same episode
    expected = env.compute_reward(achieved[rows, envs], np.asarray(drawn.goals), stored_cost[rows, envs])
    np.testing.assert_allclose(np.asarray(drawn.rewards), np.asarray(expected), rtol=1e-5, atol=1e-6)
    # The stored cost is the step's: the stored reward is compute_reward's for the stored goal.
    desired = np.asarray(data.observations["desired_goal"])
    stored = env.compute_reward(achieved, desired, {"continuity_cost": stored_cost})
    np.testing.assert_allclose(np.asarray(stored)[lengths > 0], np.asarray(data.rewards)[lengths > 0], atol=1e-5)
