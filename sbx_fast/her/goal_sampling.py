"""Hindsight Experience Replay's draws on the host, as SB3's HerReplayBuffer makes them (pure NumPy functions).

The episode index is SB3's: for each stored row (per env column), ``ep_start`` is the ring row where its episode
started and ``ep_length`` the episode's length, 0 while the episode is still running or once the ring has begun to
overwrite it. Only rows with ``ep_length > 0`` are drawn. The draws use NumPy's global generator in SB3's order
(``np.random.choice`` for the rows, then ``np.random.randint`` for the goals), so that for the same seed and the
same stored episodes they are SB3's draws.
"""

from __future__ import annotations

import numpy as np

from sbx_fast.her.goal_selection_strategy import GoalSelectionStrategy

__all__ = ["draw_rows", "goal_rows", "n_relabelled"]

NO_EPISODE_MESSAGE = (
    "Unable to sample before the end of the first episode. We recommend choosing a value "
    "for learning_starts that is greater than the maximum number of timesteps in the environment."
)


def n_relabelled(n_sampled_goal: int, batch_size: int) -> int:
    """How many rows of a minibatch get a new goal: ``int(her_ratio * batch_size)`` with SB3's
    ``her_ratio = 1 - 1 / (n_sampled_goal + 1)``.

    :param n_sampled_goal: virtual transitions per real one.
    :param batch_size: minibatch size.
    :return: the count.
    """
    her_ratio = 1 - (1.0 / (n_sampled_goal + 1))
    return int(her_ratio * batch_size)


def draw_rows(valid_flat: np.ndarray, shape: tuple[int, int], batch_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``batch_size`` stored transitions uniformly among the valid ones, with replacement.

    :param valid_flat: flat indices (row * n_envs + env) of the rows whose episode is complete and intact
        (``np.flatnonzero(ep_length > 0)``); must not be empty.
    :param shape: (buffer rows, n_envs).
    :param batch_size: number of draws.
    :return: (rows, env columns), each of shape (batch_size,).
    """
    sampled = np.random.choice(valid_flat, size=batch_size, replace=True)
    rows, envs = np.unravel_index(sampled, shape)
    return rows, envs


def goal_rows(
    strategy: GoalSelectionStrategy, rows: np.ndarray, ep_start: np.ndarray, ep_length: np.ndarray, buffer_size: int
) -> np.ndarray:
    """The ring rows whose achieved goal (of the next observation) becomes each transition's new goal.

    - ``final``: the episode's last transition;
    - ``future``: a transition drawn uniformly from this one to the episode's end (inclusive: the transition itself
      can be drawn, as in SB3);
    - ``episode``: a transition drawn uniformly from the whole episode.

    :param strategy: the goal selection strategy.
    :param rows: the transitions' ring rows.
    :param ep_start: their episodes' first rows.
    :param ep_length: their episodes' lengths (all > 0).
    :param buffer_size: ring rows (positions wrap modulo this).
    :return: ring rows of the goals, same shape as ``rows``.
    """
    if strategy == GoalSelectionStrategy.FINAL:
        offsets = ep_length - 1
    elif strategy == GoalSelectionStrategy.FUTURE:
        current = (rows - ep_start) % buffer_size
        offsets = np.random.randint(current, ep_length)
    elif strategy == GoalSelectionStrategy.EPISODE:
        offsets = np.random.randint(0, ep_length)
    else:
        raise ValueError(f"Strategy {strategy} for sampling goals not supported!")
    return (offsets + ep_start) % buffer_size
