"""The continuity cost of a sequence of actions, the proxy for motor wear that gSDE is meant to lower.

C = 100 * mean over consecutive steps within episodes of ((a_{t+1} - a_t) / (high - low))^2, averaged over the
action dimensions too (Raffin et al. 2021, "Smooth Exploration for Robotic Reinforcement Learning", Table 4.1 of
the thesis the elastic robots come from).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def continuity_cost(
    actions: np.ndarray,
    low: np.ndarray | float = -1.0,
    high: np.ndarray | float = 1.0,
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


class ContinuityTracker:
    """The running sum of ``continuity_cost``'s terms over the actions sent to a vec env, step by step.

    Each ``add`` costs a few numpy operations on the host actions (no device call): the pair (t - 1, t) of env
    ``i`` counts unless ``dones[i]`` of step t - 1 ended its episode. ``mean()`` equals ``continuity_cost`` of
    the whole recorded sequence with those episode starts.

    :param low: lower bounds of the Box action space.
    :param high: upper bounds.
    """

    def __init__(self, low: np.ndarray | float, high: np.ndarray | float) -> None:
        self.inv_scale = 1.0 / (np.asarray(high, np.float64) - np.asarray(low, np.float64)).reshape(-1)
        self.total = 0.0
        self.count = 0
        self._previous: np.ndarray | None = None  # the last actions, divided by (high - low)
        self._previous_keep: np.ndarray | None = None  # not done at the last step

    def reset(self, keep_last: bool = False) -> None:
        """Clear the sums (``keep_last``: the next action still pairs with the last one recorded)."""
        self.total, self.count = 0.0, 0
        if not keep_last:
            self._previous = self._previous_keep = None

    def add(self, actions: np.ndarray, dones: np.ndarray, active: np.ndarray | None = None) -> None:
        """Record one vec-env step.

        :param actions: the actions sent to the envs, shape (n_envs, *action_shape).
        :param dones: the step's dones, shape (n_envs,): True ends the episode after this action.
        :param active: envs whose pair (previous action, this action) counts (None: all).
        """
        current = np.asarray(actions, np.float64).reshape(len(dones), -1) * self.inv_scale  # a new array
        previous = self._previous
        if previous is not None and previous.shape == current.shape:
            keep = self._previous_keep if active is None else self._previous_keep & np.asarray(active, bool)
            diff = (current - previous).ravel() if keep.all() else (current - previous)[keep].ravel()
            self.total += float(np.dot(diff, diff)) / current.shape[1]
            self.count += len(diff) // current.shape[1]
        self._previous, self._previous_keep = current, ~np.asarray(dones, bool)

    def mean(self) -> float:
        """C over the pairs recorded so far (nan when there is none)."""
        return 100.0 * self.total / self.count if self.count else float("nan")


def make_tracker(action_space: Any) -> ContinuityTracker | None:
    """A tracker for a Box action space with finite bounds; None otherwise (C is not defined)."""
    from gymnasium import spaces

    if not isinstance(action_space, spaces.Box):
        return None
    low, high = np.asarray(action_space.low, np.float64), np.asarray(action_space.high, np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        return None
    return ContinuityTracker(low, high)
