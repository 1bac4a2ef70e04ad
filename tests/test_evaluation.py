"""evaluate_policy: SB3's episode counting, Monitor handling and per-env episode targets."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.monitor import Monitor
from sbx_fast.common.vec_env import DummyVecEnv, VecMonitor


class FixedLengthEnv(gym.Env):
    """Episodes of ``ep_length`` steps; the reward of a step is the action's first entry."""

    def __init__(self, ep_length: int = 3):
        self.ep_length = ep_length
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Box(-10.0, 10.0, (1,), np.float32)
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.full(2, self.t, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        done = self.t >= self.ep_length
        info = {"is_success": self.ep_length % 2 == 0} if done else {}
        return self._obs(), float(np.asarray(action).reshape(-1)[0]), done, False, info


class ConstantPolicy:
    """Anything with SB3's ``predict``: always plays ``value``; remembers what it was asked."""

    def __init__(self, value: float = 1.0):
        self.value = value
        self.calls: list[dict] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.calls.append({"n": len(obs), "episode_start": np.copy(episode_start), "deterministic": deterministic})
        return np.full((len(obs), 1), self.value, dtype=np.float32), state


class ScaleReward(gym.RewardWrapper):
    def reward(self, reward):
        return 10.0 * reward


def test_plain_env_is_wrapped_and_counted(recwarn):
    model = ConstantPolicy(value=2.0)
    rewards, lengths = evaluate_policy(model, FixedLengthEnv(ep_length=4), n_eval_episodes=3, return_episode_rewards=True)
    assert rewards == [8.0, 8.0, 8.0]
    assert lengths == [4, 4, 4]
    assert any("Monitor" in str(w.message) for w in recwarn.list)
    assert all(call["deterministic"] for call in model.calls)
    # episode_start is True on the first step and right after each episode end
    starts = [bool(call["episode_start"][0]) for call in model.calls]
    assert starts[:6] == [True, False, False, False, True, False]

    mean, std = evaluate_policy(model, FixedLengthEnv(ep_length=4), n_eval_episodes=2, deterministic=False, warn=False)
    assert (mean, std) == (8.0, 0.0)
    assert not model.calls[-1]["deterministic"]


def test_episode_targets_per_env_are_unbiased():
    # env 0 ends every 2 steps, env 1 every 5; 5 episodes split as 2 + 3, not "the first 5 to end"
    env = DummyVecEnv([lambda: Monitor(FixedLengthEnv(2)), lambda: Monitor(FixedLengthEnv(5))])
    rewards, lengths = evaluate_policy(ConstantPolicy(1.0), env, n_eval_episodes=5, return_episode_rewards=True)
    assert sorted(lengths) == [2, 2, 5, 5, 5]
    assert sorted(rewards) == [2.0, 2.0, 5.0, 5.0, 5.0]

    env = DummyVecEnv([lambda: Monitor(FixedLengthEnv(1)) for _ in range(3)])
    _, lengths = evaluate_policy(ConstantPolicy(1.0), env, n_eval_episodes=7, return_episode_rewards=True)
    assert len(lengths) == 7  # targets 2, 2, 3


def test_monitor_returns_are_used_not_the_wrapped_rewards():
    model = ConstantPolicy(1.0)
    # Monitor inside a reward-scaling wrapper: the true returns (3), not the scaled ones (30)
    env = ScaleReward(Monitor(FixedLengthEnv(3)))
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        rewards, lengths = evaluate_policy(model, env, n_eval_episodes=2, return_episode_rewards=True)
    assert not any("Monitor" in str(w.message) for w in record)
    assert rewards == [3.0, 3.0] and lengths == [3, 3]
    # without Monitor, what env.step returns is summed
    rewards, _ = evaluate_policy(
        model, ScaleReward(FixedLengthEnv(3)), n_eval_episodes=2, return_episode_rewards=True, warn=False
    )
    assert rewards == [30.0, 30.0]


def test_vec_monitor_counts_as_monitor(recwarn):
    env = VecMonitor(DummyVecEnv([lambda: FixedLengthEnv(3), lambda: FixedLengthEnv(3)]))
    rewards, lengths = evaluate_policy(ConstantPolicy(0.5), env, n_eval_episodes=4, return_episode_rewards=True)
    assert not any("Monitor" in str(w.message) for w in recwarn.list)
    assert rewards == pytest.approx([1.5] * 4) and lengths == [3] * 4


def test_callback_sees_step_locals_and_threshold():
    seen = []

    def callback(locals_, globals_):
        seen.append((locals_["i"], bool(locals_["done"]), dict(locals_["info"])))

    env = DummyVecEnv([lambda: Monitor(FixedLengthEnv(2)), lambda: Monitor(FixedLengthEnv(2))])
    evaluate_policy(ConstantPolicy(1.0), env, n_eval_episodes=2, callback=callback)
    # one call per sub-env per step, until each sub-env has its one episode
    assert [(i, done) for i, done, _ in seen] == [(0, False), (1, False), (0, True), (1, True)]
    assert seen[-1][2]["is_success"] is True

    with pytest.raises(AssertionError, match="Mean reward below threshold"):
        evaluate_policy(ConstantPolicy(1.0), Monitor(FixedLengthEnv(2)), n_eval_episodes=1, reward_threshold=5.0)
    evaluate_policy(ConstantPolicy(1.0), Monitor(FixedLengthEnv(2)), n_eval_episodes=1, reward_threshold=1.0)
