"""Evaluation metrics of the elastic robots' tasks, measured by running a policy on the gymnasium env.

A policy here is any callable from an observation to an action (``lambda obs: model.predict(obs,
deterministic=True)[0]``, or a random one). Each function runs whole episodes, seeded ``seed, seed + 1,
...``, so that two policies are compared on the same starts and targets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.common.continuity import continuity_cost

__all__ = ["QuadrupedEvaluation", "NeckEvaluation", "evaluate_quadruped", "evaluate_neck", "continuity_cost"]

Policy = Callable[[Any], np.ndarray]


@dataclass(frozen=True)
class QuadrupedEvaluation:
    """
    :param mean_speed: mean over episodes of the trunk's forward displacement divided by the episode's
        duration (m/s); an episode that ends in a fall counts with its duration up to the fall
    :param fall_fraction: fraction of episodes that ended in a fall (terminated, not truncated)
    :param mean_return: mean undiscounted return
    :param mean_seconds: mean episode duration (s)
    :param n_episodes: episodes run
    """

    mean_speed: float
    fall_fraction: float
    mean_return: float
    mean_seconds: float
    n_episodes: int

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class NeckEvaluation:
    """
    :param success_rate: fraction of episodes that reached the target (10 mm and 5 degrees by default)
    :param mean_time_to_target: mean seconds to the target over the successful episodes (nan if none)
    :param continuity_cost: mean over episodes of ``continuity_cost`` of the episode's actions
    :param mean_return: mean undiscounted return
    :param n_episodes: episodes run
    """

    success_rate: float
    mean_time_to_target: float
    continuity_cost: float
    mean_return: float
    n_episodes: int

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _control_frequency(env: gym.Env) -> float:
    return float(env.unwrapped.task.config.control_frequency)


def evaluate_quadruped(env: gym.Env, policy: Policy, n_episodes: int = 5, seed: int = 100) -> QuadrupedEvaluation:
    """
    Run ``n_episodes`` of the quadruped (5 s each unless it falls) and measure its forward speed and falls.

    :param env: an ``ElasticQuadrupedEnv``, possibly wrapped (its ``info["x_position"]`` is read)
    :param policy: observation -> action
    :param n_episodes: number of episodes
    :param seed: seed of the first episode's reset
    """
    speeds, returns, seconds, falls = [], [], [], 0
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        x0, steps, total, done = float(env.unwrapped.data.qpos[0]), 0, 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            steps, total, done = steps + 1, total + float(reward), terminated or truncated
        falls += int(terminated)
        duration = steps / _control_frequency(env)
        speeds.append((info["x_position"] - x0) / duration)
        returns.append(total)
        seconds.append(duration)
    return QuadrupedEvaluation(
        mean_speed=float(np.mean(speeds)),
        fall_fraction=falls / n_episodes,
        mean_return=float(np.mean(returns)),
        mean_seconds=float(np.mean(seconds)),
        n_episodes=n_episodes,
    )


def evaluate_neck(env: gym.Env, policy: Policy, n_episodes: int = 50, seed: int = 100) -> NeckEvaluation:
    """
    Run ``n_episodes`` of the neck's reaching task and measure how often and how fast it reaches the target.

    :param env: a ``TendonNeckEnv`` (or its goal-conditioned form), possibly wrapped
    :param policy: observation -> action
    :param n_episodes: number of episodes
    :param seed: seed of the first episode's reset
    """
    space = env.action_space
    low, high = float(np.min(space.low)), float(np.max(space.high))
    successes, times, costs, returns = 0, [], [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, steps, total, actions = False, 0, 0.0, []
        while not done:
            action = np.asarray(policy(obs))
            actions.append(action)
            obs, reward, terminated, truncated, info = env.step(action)
            steps, total, done = steps + 1, total + float(reward), terminated or truncated
        if info["is_success"]:
            successes += 1
            times.append(steps / _control_frequency(env))
        cost = continuity_cost(np.array(actions), low, high)
        costs.append(0.0 if np.isnan(cost) else cost)  # a one-step episode has no pair: no wear
        returns.append(total)
    return NeckEvaluation(
        success_rate=successes / n_episodes,
        mean_time_to_target=float(np.mean(times)) if times else float("nan"),
        continuity_cost=float(np.mean(costs)),
        mean_return=float(np.mean(returns)),
        n_episodes=n_episodes,
    )
