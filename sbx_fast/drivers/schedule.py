"""One learning-rate path for every driver: SB3's schedule of the remaining progress, read on the host."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["current_learning_rate", "learning_rates_after", "progress_remaining"]


def progress_remaining(num_timesteps: int, total_timesteps: int) -> float:
    """SB3's ``progress_remaining``: 1 at the start of ``learn()``, 0 at its end.

    :param num_timesteps: env steps done.
    :param total_timesteps: env steps of the run (at least 1 is assumed).
    :return: 1 - num_timesteps / total_timesteps.
    """
    return 1.0 - float(num_timesteps) / float(max(total_timesteps, 1))


def current_learning_rate(model: Any) -> float:
    """The rate of a training phase that starts now (the host drivers).

    :param model: the model (its ``lr_schedule`` and ``_current_progress_remaining``).
    :return: the learning rate.
    """
    return float(model.lr_schedule(model._current_progress_remaining))


def learning_rates_after(model: Any, start: int, n_envs: int, count: int) -> np.ndarray:
    """The rates the host driver would use after each of ``count`` vec-env steps from ``start`` (the device drivers
    evaluate the schedule ahead for a whole chunk, so any Python schedule works and a changing rate never recompiles).

    :param model: the model.
    :param start: env steps done before the chunk.
    :param n_envs: env steps per vec-env step.
    :param count: vec-env steps in the chunk.
    :return: float32 rates, shape (count,).
    """
    total = model._total_timesteps
    return np.array([model.lr_schedule(progress_remaining(start + (i + 1) * n_envs, total)) for i in range(count)], np.float32)
