"""The continuity cost of a sequence of actions, the proxy for motor wear that gSDE is meant to lower.

C = 100 * mean over consecutive steps within episodes of ((a_{t+1} - a_t) / (high - low))^2, averaged over the
action dimensions too (Raffin et al. 2021, "Smooth Exploration for Robotic Reinforcement Learning", Table 4.1 of
the thesis the elastic robots come from).
"""

from __future__ import annotations

import numpy as np


def continuity_cost(
    actions: np.ndarray,
    low: np.ndarray | float,
    high: np.ndarray | float,
    episode_starts: np.ndarray | None = None,
) -> float:
    """C = 100 * mean(((a_{t+1} - a_t) / (high - low))^2) over the pairs of consecutive actions of one episode.

    :param actions: actions sent to the env, shape (T, action_dim) for one env or (T, n_envs, action_dim).
    :param low: lower bounds of the action space (broadcast to the action dimensions).
    :param high: upper bounds of the action space.
    :param episode_starts: True where ``actions[t]`` is the first action of an episode, shape (T,) or (T, n_envs);
        the pair (t - 1, t) across that boundary is left out. None: one episode.
    :return: the cost (nan when there is no pair).
    """
    actions = np.asarray(actions, np.float64)
    if actions.ndim == 2:
        actions = actions[:, None, :]
        if episode_starts is not None:
            episode_starts = np.asarray(episode_starts)[:, None]
    if actions.ndim != 3:
        raise ValueError(f"actions must have shape (T, action_dim) or (T, n_envs, action_dim), got {actions.shape}")
    scale = np.asarray(high, np.float64) - np.asarray(low, np.float64)
    diffs = np.square(np.diff(actions, axis=0) / scale).mean(axis=-1)  # (T - 1, n_envs)
    keep = np.ones_like(diffs, dtype=bool)
    if episode_starts is not None:
        keep = ~np.asarray(episode_starts, bool)[1:]
    if not keep.any():
        return float("nan")
    return float(100.0 * diffs[keep].mean())
