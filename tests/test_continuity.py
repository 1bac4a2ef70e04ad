"""rollout/continuity_cost: the running tracker, the value every host driver logs, and evaluate_policy's extra."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import PPO, SAC
from sbx_fast.common.callbacks import BaseCallback
from sbx_fast.common.continuity import ContinuityTracker, continuity_cost, make_tracker
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.logger import KVWriter, Logger
from sbx_fast.envs import metrics


class _Capture(KVWriter):
    def __init__(self) -> None:
        self.rows: list[dict] = []

    def write(self, key_values, key_excluded, step=0) -> None:
        self.rows.append(dict(key_values))

    def close(self) -> None:
        pass


class _Record(BaseCallback):
    """Records the actions sent to the env and the dones at every step (the local name differs per driver)."""

    def __init__(self, name: str) -> None:
        super().__init__()
        self.name, self.actions, self.dones = name, [], []

    def _on_step(self) -> bool:
        self.actions.append(np.array(self.locals[self.name], np.float64))
        self.dones.append(np.array(self.locals["dones"], bool))
        return True


def _direct(actions: list[np.ndarray], dones: list[np.ndarray], low, high) -> float:
    acts, done = np.stack(actions), np.stack(dones)  # (T, n_envs, ...)
    starts = np.concatenate([np.ones_like(done[:1]), done[:-1]])  # a done at t makes t + 1 an episode start
    return continuity_cost(acts.reshape(len(acts), acts.shape[1], -1), low, high, starts)


def test_tracker_equals_the_direct_formula():
    rng = np.random.default_rng(0)
    low, high = np.array([-2.0, 0.0]), np.array([2.0, 1.0])
    actions = rng.uniform(low, high, (50, 3, 2))
    dones = rng.random((50, 3)) < 0.1
    tracker = ContinuityTracker(low, high)
    for a, d in zip(actions, dones, strict=True):
        tracker.add(a, d)
    assert tracker.mean() == pytest.approx(_direct(list(actions), list(dones), low, high), rel=1e-12)
    tracker.reset(keep_last=True)
    tracker.add(actions[0], dones[0])
    expected_pairs = int((~dones[-1]).sum())
    assert tracker.count == expected_pairs
    assert make_tracker(spaces.Discrete(3)) is None
    assert make_tracker(spaces.Box(-np.inf, np.inf, (2,))) is None


def test_envs_metrics_uses_the_same_function():
    assert metrics.continuity_cost is continuity_cost


def _learn_and_capture(model, name: str, steps: int):
    capture = _Capture()
    model.set_logger(Logger(None, [capture]))
    record = _Record(name)
    model.learn(total_timesteps=steps, callback=record, log_interval=1)
    logged = [row["rollout/continuity_cost"] for row in capture.rows if "rollout/continuity_cost" in row]
    return record, logged


def test_off_policy_logs_the_training_actions_cost(make_env, tiny_kwargs):
    env = make_vec_env(lambda: make_env("box", ep_length=7), n_envs=1, seed=0)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs)
    record, logged = _learn_and_capture(model, "actions", 42)  # 6 episodes: the last dump is at the end
    space = model.action_space
    assert logged and logged[-1] == pytest.approx(_direct(record.actions, record.dones, space.low, space.high), rel=1e-9)
    assert model._continuity.mean() == pytest.approx(logged[-1])


def test_on_policy_logs_the_training_actions_cost(make_env):
    env = make_vec_env(lambda: make_env("box", ep_length=7), n_envs=2, seed=0)
    model = PPO("MlpPolicy", env, seed=0, n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=dict(net_arch=[16]))
    record, logged = _learn_and_capture(model, "clipped_actions", 64)
    space = model.action_space
    assert len(logged) == 2  # one dump per rollout; the last covers all 4 rollouts' actions
    assert logged[-1] == pytest.approx(_direct(record.actions, record.dones, space.low, space.high), rel=1e-9)


def test_evaluate_policy_returns_the_continuity_cost(make_env):
    env = make_vec_env(lambda: make_env("box", ep_length=5), n_envs=2, seed=0)
    model = PPO("MlpPolicy", env, seed=0, n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=dict(net_arch=[16]))

    class Policy:  # a constant action per sub-env and step index: the cost is known in closed form
        t = 0

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            Policy.t += 1
            return np.full((len(obs), 1), 1.0 if Policy.t % 2 else -1.0, np.float32), state

    mean, std, cost = evaluate_policy(Policy(), env, n_eval_episodes=4, warn=False, return_continuity_cost=True)
    assert cost == pytest.approx(100 * (2 / 4) ** 2)  # every pair jumps by 2 over a range of 4
    assert len(evaluate_policy(model, env, n_eval_episodes=2, warn=False)) == 2  # SB3's signature unchanged
    rewards, lengths, cost = evaluate_policy(
        model, env, n_eval_episodes=2, warn=False, return_episode_rewards=True, return_continuity_cost=True
    )
    assert len(rewards) == len(lengths) == 2 and cost >= 0
