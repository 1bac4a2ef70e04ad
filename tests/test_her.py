"""HerReplayBuffer (SB3's contract) and BitFlippingEnv.

The buffer tests store hand-made episodes whose achieved goal names the episode and the step ([episode id, step]),
so every drawn goal says where it came from: the strategy's distribution, the relabelled fraction, the rewards,
the episode boundaries (terminations, time-outs, episodes still running) are checked from the minibatches
themselves. ``-m bench``: the same draws as SB3's HerReplayBuffer (same seed, same episodes) and the same env as
SB3's BitFlippingEnv. The learning test is SB3's: DQN + HER solves BitFlippingEnv(n_bits=10) in 1,500 steps.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import DDPG, DQN, SAC, TD3, TQC, CrossQ, DroQ, HerReplayBuffer
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env import DummyVecEnv
from sbx_fast.envs import BitFlippingEnv
from sbx_fast.her import GoalSelectionStrategy
from sbx_fast.her.goal_sampling import goal_rows, n_relabelled

MISSING = -1.0  # the stored desired goal: never achieved, so a goal that differs from it was relabelled


class GoalRecordEnv(gym.Env):
    """A goal env for filling buffers by hand; ``compute_reward`` is vectorized and records the batch sizes."""

    def __init__(self) -> None:
        box = spaces.Box(-1000.0, 1000.0, (2,), np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.calls: list[int] = []

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, infos: list) -> np.ndarray:
        assert achieved_goal.shape == desired_goal.shape and achieved_goal.ndim == 2 and len(infos) == len(achieved_goal)
        self.calls.append(len(achieved_goal))
        return -np.any(achieved_goal != desired_goal, axis=-1).astype(np.float32)


# Per env column: the episodes' (length, how it ends); "run" is still running when sampled.
EPISODES = [
    [(5, "terminated"), (7, "timeout"), (4, "run")],
    [(3, "terminated"), (6, "timeout"), (2, "terminated"), (5, "run")],
]


def _columns() -> list[list[tuple[int, int, int, str]]]:
    """Per column, one (episode id, step, length, end) per stored transition."""
    out = []
    for column, episodes in enumerate(EPISODES):
        steps = []
        for k, (length, end) in enumerate(episodes):
            steps += [(100 * column + k, i, length, end if i == length - 1 else "") for i in range(length)]
        out.append(steps)
    assert len({len(c) for c in out}) == 1
    return out


def fill(buffer: HerReplayBuffer) -> None:
    """Store EPISODES (both env columns at once): obs achieved [id, i], next achieved [id, i + 1]."""

    def obs(per_env: tuple, shift: int) -> dict[str, np.ndarray]:
        achieved = np.array([[e, i + shift] for e, i, _, _ in per_env], np.float32)
        return {"observation": achieved, "achieved_goal": achieved, "desired_goal": np.full_like(achieved, MISSING)}

    for per_env in zip(*_columns(), strict=True):
        dones = np.array([end in ("terminated", "timeout") for *_, end in per_env])
        infos = [{"TimeLimit.truncated": end == "timeout", "step": int(i)} for _, i, _, end in per_env]
        buffer.add(obs(per_env, 0), obs(per_env, 1), np.zeros((2, 1), np.float32), -np.ones(2, np.float32), dones, infos)


def make_buffer(strategy: str = "future", n_sampled_goal: int = 4, buffer_size: int = 64, **kwargs) -> HerReplayBuffer:
    venv = DummyVecEnv([GoalRecordEnv, GoalRecordEnv])
    buffer = HerReplayBuffer(
        buffer_size,
        venv.observation_space,
        venv.action_space,
        env=venv,
        n_envs=2,
        n_sampled_goal=n_sampled_goal,
        goal_selection_strategy=strategy,
        **kwargs,
    )
    fill(buffer)
    return buffer


def lengths() -> dict[int, tuple[int, str]]:
    return {100 * c + k: (length, end) for c, eps in enumerate(EPISODES) for k, (length, end) in enumerate(eps)}


def ks_uniform(u: np.ndarray) -> float:
    """Kolmogorov-Smirnov distance of the sample ``u`` from Uniform(0, 1)."""
    u = np.sort(u)
    n = len(u)
    return float(max(np.max(np.arange(1, n + 1) / n - u), np.max(u - np.arange(n) / n)))


@pytest.mark.parametrize("strategy", ["future", "final", "episode"])
def test_sampled_goals_follow_the_strategy(strategy):
    buffer = make_buffer(strategy)
    np.random.seed(0)
    batch = 512
    obs, next_obs, rewards = [], [], []
    for _ in range(8):
        t = buffer.sample(batch)
        obs.append(np.asarray(t.observations["achieved_goal"]))
        next_obs.append(np.asarray(t.next_observations["desired_goal"]))
        goal = np.asarray(t.observations["desired_goal"])
        np.testing.assert_array_equal(goal, next_obs[-1])  # the goal of s and of s' is the same
        rewards.append((goal, np.asarray(t.next_observations["achieved_goal"]), np.asarray(t.rewards)))
    n_virtual = n_relabelled(4, batch)
    assert n_virtual == int(0.8 * batch)
    info = lengths()
    offsets = []
    for achieved, (goal, next_achieved, reward) in zip(obs, rewards, strict=True):
        relabelled = np.any(goal != MISSING, axis=1)
        np.testing.assert_array_equal(relabelled, np.arange(batch) >= batch - n_virtual)  # real first, then virtual
        episode, step = achieved[:, 0].astype(int), achieved[:, 1].astype(int)
        assert all(info[e][1] != "run" for e in episode)  # never a transition of a running episode
        goal_episode, goal_step = goal[relabelled, 0].astype(int), goal[relabelled, 1].astype(int) - 1
        np.testing.assert_array_equal(goal_episode, episode[relabelled])  # never across an episode's end
        length = np.array([info[e][0] for e in episode[relabelled]])
        assert np.all((goal_step >= 0) & (goal_step < length))
        expected = -np.any(next_achieved[relabelled] != goal[relabelled], axis=1).astype(np.float32)
        np.testing.assert_array_equal(reward[relabelled], expected)  # compute_reward's, for the new goal
        np.testing.assert_array_equal(reward[~relabelled], -1.0)  # the stored reward
        here = step[relabelled]
        if strategy == "final":
            np.testing.assert_array_equal(goal_step, length - 1)
        elif strategy == "future":
            assert np.all(goal_step >= here)  # inclusive: the transition's own next goal can be drawn
            offsets.append((goal_step - here + np.random.rand(len(here))) / (length - here))
        else:
            offsets.append((goal_step + np.random.rand(len(here))) / length)
    if offsets:
        u = np.concatenate(offsets)  # uniform on [0, 1) when the offset is uniform on its range
        assert ks_uniform(u) < 1.63 / np.sqrt(len(u))  # KS at 1%


def test_goal_rows_pure():
    np.random.seed(1)
    size, start, length = 10, np.full(20000, 8), np.full(20000, 5)  # an episode wrapping the ring: rows 8, 9, 0, 1, 2
    rows = np.full(20000, 9)  # its second transition
    future = goal_rows(GoalSelectionStrategy.FUTURE, rows, start, length, size)
    counts = np.bincount(future, minlength=size)
    assert set(np.flatnonzero(counts)) == {9, 0, 1, 2}
    np.testing.assert_allclose(counts[[9, 0, 1, 2]] / 20000, 0.25, atol=0.02)
    episode = goal_rows(GoalSelectionStrategy.EPISODE, rows, start, length, size)
    assert set(np.unique(episode)) == {8, 9, 0, 1, 2}
    np.testing.assert_array_equal(goal_rows(GoalSelectionStrategy.FINAL, rows, start, length, size), 2)


@pytest.mark.parametrize("n_sampled_goal", [0, 1, 4])
def test_relabelled_fraction_and_dones(n_sampled_goal):
    buffer = make_buffer(n_sampled_goal=n_sampled_goal)
    t = buffer.sample(100)
    relabelled = np.any(np.asarray(t.observations["desired_goal"]) != MISSING, axis=1)
    assert relabelled.sum() == int((1 - 1 / (n_sampled_goal + 1)) * 100)
    achieved = np.asarray(t.observations["achieved_goal"]).astype(int)
    info = lengths()
    for (e, i), done in zip(achieved, np.asarray(t.dones), strict=True):
        length, end = info[e]
        assert done == float(i == length - 1 and end == "terminated")  # time-outs bootstrap


def test_compute_reward_is_called_once_per_training_call():
    buffer = make_buffer()
    recorder = buffer.env.envs[0].unwrapped
    recorder.calls.clear()
    drawn = buffer.draw_batches(3, 32)
    assert recorder.calls == [3 * n_relabelled(4, 32)]  # one vectorized call for the three minibatches
    assert drawn.indices.shape == (4, 32) and drawn.goals.shape == (4, n_relabelled(4, 32), 2)  # padded to 4
    assert not buffer.env.envs[1].unwrapped.calls  # the first env's method, as in SB3


def test_copy_info_dict_reaches_compute_reward():
    seen = []

    class InfoEnv(GoalRecordEnv):
        def compute_reward(self, achieved_goal, desired_goal, infos):
            seen.extend(infos)
            return super().compute_reward(achieved_goal, desired_goal, infos)

    venv = DummyVecEnv([InfoEnv, InfoEnv])
    buffer = HerReplayBuffer(64, venv.observation_space, venv.action_space, env=venv, n_envs=2, copy_info_dict=True)
    fill(buffer)
    t = buffer.sample(10)
    steps = np.asarray(t.observations["achieved_goal"])[-len(seen) :, 1].astype(int)
    assert [info["step"] for info in seen] == list(steps)


def test_unfinished_and_overwritten_episodes_are_never_drawn():
    venv = DummyVecEnv([GoalRecordEnv, GoalRecordEnv])
    buffer = HerReplayBuffer(8, venv.observation_space, venv.action_space, env=venv, n_envs=2)
    one = {key: np.zeros((2, 2), np.float32) for key in ("observation", "achieved_goal", "desired_goal")}
    buffer.add(one, one, np.zeros((2, 1)), np.zeros(2), np.array([False, False]), [{}, {}])
    with pytest.raises(RuntimeError, match="Unable to sample before the end of the first episode"):
        buffer.sample(4)
    ring = make_buffer(buffer_size=2 * 12)  # 12 rows per env: the 16 steps wrap the ring
    assert ring.full and ring.pos == 4
    # Column 0: episode 0 (rows 0-4) was overwritten from its start: gone whole; column 1: episode 100 (rows 0-2) too.
    achieved = np.concatenate([np.asarray(ring.sample(256).observations["achieved_goal"]) for _ in range(4)])
    # Column 1: episode 101 (rows 3-8) lost its first row to the last step: gone whole; 103 is still running.
    assert set(np.unique(achieved[:, 0]).astype(int)) == {1, 102}


def test_errors():
    venv = DummyVecEnv([GoalRecordEnv])
    with pytest.raises(SbxFastInputError, match="goal env"):
        HerReplayBuffer(10, spaces.Box(-1, 1, (2,)), venv.action_space, env=venv)
    with pytest.raises(SbxFastInputError, match="Invalid goal selection strategy 'later'"):
        HerReplayBuffer(10, venv.observation_space, venv.action_space, env=venv, goal_selection_strategy="later")
    with pytest.raises(SbxFastInputError, match="optimize_memory_usage"):
        HerReplayBuffer(10, venv.observation_space, venv.action_space, env=venv, optimize_memory_usage=True)
    with pytest.raises(SbxFastInputError, match="n_sampled_goal"):
        HerReplayBuffer(10, venv.observation_space, venv.action_space, env=venv, n_sampled_goal=-1)
    buffer = make_buffer()
    buffer.env = None
    with pytest.raises(SbxFastInputError, match="set_env"):
        buffer.sample(4)

    class Scalar(GoalRecordEnv):
        def compute_reward(self, achieved_goal, desired_goal, infos):
            return -1.0

    buffer.set_env(DummyVecEnv([Scalar, Scalar]))
    with pytest.raises(SbxFastInputError, match="compute_reward must be vectorized"):
        buffer.sample(4)
    with pytest.raises(ValueError, match="already initialized"):
        buffer.set_env(venv)


@pytest.mark.parametrize("truncate", [True, False])
def test_replay_buffer_file_round_trip(tmp_path, truncate):
    from sbx_fast.common.buffer_file import load_buffer, save_buffer

    buffer = make_buffer(copy_info_dict=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # everything is stored as data (the env is left out, as in SB3)
        save_buffer(buffer, tmp_path / "her")
    loaded = load_buffer(tmp_path / "her.pkl")
    assert type(loaded) is HerReplayBuffer and loaded.env is None
    assert loaded.goal_selection_strategy == GoalSelectionStrategy.FUTURE and loaded.infos[3] == buffer.infos[3]
    for name in ("ep_start", "ep_length", "_current_ep_start", "actions", "dones", "timeouts"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(buffer, name))
    np.testing.assert_array_equal(loaded.observations["achieved_goal"], buffer.observations["achieved_goal"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded.on_load(buffer.env, truncate_last_traj=truncate)
    assert [str(w.message).startswith("The last trajectory") for w in caught] == ([True] if truncate else [])
    last = loaded.pos - 1
    if truncate:  # both columns' running episodes end at the last row: done, a time-out (bootstraps), drawable
        assert (loaded._current_ep_start == loaded.pos).all() and (loaded.ep_length[last] > 0).all()
        np.testing.assert_array_equal(loaded.dones[last], 1.0)
        np.testing.assert_array_equal(loaded.timeouts[last], 1.0)
    else:
        np.testing.assert_array_equal(loaded.ep_length, buffer.ep_length)
    np.random.seed(3)
    a = buffer.sample(64)
    np.random.seed(3)
    b = loaded.sample(64)
    if not truncate:  # the same draws from the same episodes
        np.testing.assert_array_equal(np.asarray(a.observations["desired_goal"]), np.asarray(b.observations["desired_goal"]))
        np.testing.assert_array_equal(np.asarray(a.rewards), np.asarray(b.rewards))


def test_model_save_load_and_replay_buffer(tmp_path):
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=4), 2)
    kwargs = dict(n_sampled_goal=2, goal_selection_strategy=GoalSelectionStrategy.FINAL)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=kwargs,
        learning_starts=20,
        train_freq=4,
        gradient_steps=2,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16]),
        buffer_size=1000,
        seed=0,
    )
    model.learn(60)
    obs = env.reset()
    actions = model.predict(obs, deterministic=True)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model.save(tmp_path / "model.zip")
        model.save_replay_buffer(tmp_path / "buffer")
    loaded = DQN.load(tmp_path / "model.zip", env=env)
    assert type(loaded.replay_buffer) is HerReplayBuffer and loaded.replay_buffer.env is loaded.env
    assert loaded.replay_buffer.goal_selection_strategy == GoalSelectionStrategy.FINAL
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    loaded.load_replay_buffer(tmp_path / "buffer.pkl", truncate_last_traj=False)
    buffer = loaded.replay_buffer
    assert buffer.env is loaded.env and buffer.pos == model.replay_buffer.pos
    np.testing.assert_array_equal(buffer.ep_length, model.replay_buffer.ep_length)
    loaded.learn(40, reset_num_timesteps=False)
    assert buffer.pos == (model.replay_buffer.pos + 20) % buffer.buffer_size


def _learn_bit_flipping(n_sampled_goal: int) -> float:
    """SB3's test_performance_her (tests/test_her.py): DQN + HER, BitFlippingEnv(n_bits=10), 2 envs, 1,500 steps."""
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=10, continuous=False), 2)
    model = DQN(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=n_sampled_goal, goal_selection_strategy="future"),
        learning_rate=2e-3,
        train_freq=1,
        gradient_steps=2,
        learning_starts=20,
        exploration_final_eps=0.02,
        target_update_interval=100,
        seed=0,
        batch_size=32,
        buffer_size=int(1e5),
        stats_window_size=50,
    )
    model.learn(total_timesteps=1500, log_interval=50)
    return float(np.mean(model.ep_success_buffer))


def test_dqn_her_solves_bit_flipping():
    assert _learn_bit_flipping(n_sampled_goal=5) > 0.90


@pytest.mark.expensive
def test_dqn_without_relabelling_fails_bit_flipping():
    assert _learn_bit_flipping(n_sampled_goal=0) < 0.2


@pytest.mark.parametrize(
    "algo",
    [pytest.param(a, marks=pytest.mark.expensive) for a in (SAC, TQC, DroQ, CrossQ, TD3, DDPG)],
    ids=lambda a: a.__name__,
)
def test_every_off_policy_algorithm_trains_with_her(algo):
    """The continuous ones (DQN: the tests above; each is a few seconds of compiling: -m expensive)."""
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=4, continuous=True), 2)
    model = algo(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=2),
        learning_starts=20,
        train_freq=4,
        gradient_steps=2,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16]),
        buffer_size=1000,
        seed=1,
    )
    model.learn(60)
    assert model._n_updates > 0 and model.replay_buffer.ep_length.any()


def test_bit_flipping_env():
    from sbx_fast.common.env_checker import check_env

    for kwargs in (dict(), dict(continuous=True), dict(discrete_obs_space=True), dict(image_obs_space=True)):
        env = BitFlippingEnv(n_bits=5, **kwargs)
        check_env(env, warn=False)
        obs, _ = env.reset(seed=0)
        bits = env.state.copy()
        if kwargs.get("continuous"):
            action = np.where(bits == 0, 1.0, -1.0).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
        else:
            for i in np.flatnonzero(bits == 0):
                obs, reward, terminated, truncated, info = env.step(int(i))
        assert reward == 0.0 and terminated and info["is_success"]
        batch = np.stack([obs["achieved_goal"]] * 3)
        other = np.stack([obs["desired_goal"], env.convert_if_needed(np.zeros(5, np.int8)), obs["desired_goal"]])
        np.testing.assert_array_equal(env.compute_reward(batch, other, None), [0.0, -1.0, 0.0])
    env = BitFlippingEnv(n_bits=3, max_steps=2)
    env.reset(seed=1)
    env.state[:] = 0
    assert env.step(0)[3] is False and env.step(0)[3] is True  # truncated after max_steps


# -------------------------------------------------------------------------------------------- against SB3


@pytest.mark.bench
@pytest.mark.parametrize("strategy", ["future", "final", "episode"])
def test_same_draws_as_sb3(strategy):
    pytest.importorskip("torch")
    sb3_her = pytest.importorskip("stable_baselines3.her.her_replay_buffer")
    ours = make_buffer(strategy, buffer_size=2 * 12)  # a wrapped ring, an overwritten episode per column
    theirs = sb3_her.HerReplayBuffer(
        2 * 12, ours.observation_space, ours.action_space, env=ours.env, n_envs=2, goal_selection_strategy=strategy
    )
    fill(theirs)
    np.testing.assert_array_equal(ours.ep_length, theirs.ep_length)
    for seed in range(3):
        np.random.seed(seed)
        a = ours.sample(200)
        np.random.seed(seed)
        b = theirs.sample(200)
        for key in ("observation", "achieved_goal", "desired_goal"):
            np.testing.assert_array_equal(np.asarray(a.observations[key]), b.observations[key].numpy())
            np.testing.assert_array_equal(np.asarray(a.next_observations[key]), b.next_observations[key].numpy())
        np.testing.assert_array_equal(np.asarray(a.rewards), b.rewards.numpy().reshape(-1))
        np.testing.assert_array_equal(np.asarray(a.dones), b.dones.numpy().reshape(-1))


@pytest.mark.bench
@pytest.mark.parametrize("kwargs", [dict(), dict(continuous=True), dict(image_obs_space=True), dict(max_steps=4)])
def test_bit_flipping_env_as_sb3s(kwargs):
    pytest.importorskip("torch")
    sb3_envs = pytest.importorskip("stable_baselines3.common.envs")
    ours, theirs = BitFlippingEnv(n_bits=6, **kwargs), sb3_envs.BitFlippingEnv(n_bits=6, **kwargs)
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space
    rng = np.random.default_rng(0)
    for episode in range(5):
        a, _ = ours.reset(seed=episode)
        b, _ = theirs.reset(seed=episode)
        for _ in range(8):
            for key in a:
                np.testing.assert_array_equal(a[key], b[key])
            action = ours.action_space.sample() if kwargs.get("continuous") else int(rng.integers(6))
            a, ra, ta, tra, ia = ours.step(action)
            b, rb, tb, trb, ib = theirs.step(action)
            assert (ra, ta, tra, ia) == (rb, tb, trb, ib)
            if ta or tra:
                break
