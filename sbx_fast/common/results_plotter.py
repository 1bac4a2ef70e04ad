"""SB3's ``common.results_plotter``: learning curves from the files of ``Monitor``.

``ts2xy`` and the window helpers need only numpy (they read the pandas DataFrame ``load_results`` returns, or its
dict of arrays where pandas is not installed); ``plot_curves`` and ``plot_results`` need matplotlib, imported when
called (sbx_fast keeps pandas and matplotlib optional: ``pip install matplotlib pandas``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sbx_fast.common.monitor import load_results

__all__ = [
    "EPISODES_WINDOW",
    "POSSIBLE_X_AXES",
    "X_EPISODES",
    "X_TIMESTEPS",
    "X_WALLTIME",
    "plot_curves",
    "plot_results",
    "rolling_window",
    "ts2xy",
    "window_func",
]

X_TIMESTEPS = "timesteps"
X_EPISODES = "episodes"
X_WALLTIME = "walltime_hrs"
POSSIBLE_X_AXES = [X_TIMESTEPS, X_EPISODES, X_WALLTIME]
EPISODES_WINDOW = 100


def rolling_window(array: np.ndarray, window: int) -> np.ndarray:
    """The windows of ``window`` consecutive values along the last axis (a strided view, no copy).

    :param array: the input array.
    :param window: length of each window.
    :return: shape (..., n - window + 1, window).
    """
    return np.lib.stride_tricks.sliding_window_view(array, window, axis=-1)


def window_func(var_1: np.ndarray, var_2: np.ndarray, window: int, func: Callable) -> tuple[np.ndarray, np.ndarray]:
    """``func`` over the rolling windows of ``var_2``, with the ``var_1`` value at the end of each window.

    :param var_1: the x values.
    :param var_2: the y values.
    :param window: length of the rolling window.
    :param func: reduction applied with ``axis=-1`` (such as np.mean).
    :return: (x values from index window - 1 on, the reduced windows).
    """
    return var_1[window - 1 :], func(rolling_window(var_2, window), axis=-1)


def _column(data: Any, name: str) -> np.ndarray:
    return np.asarray(data[name])


def ts2xy(data_frame: Any, x_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """The episodes' returns against timesteps, episodes or wall-clock hours.

    :param data_frame: what :func:`sbx_fast.common.monitor.load_results` returns (a DataFrame, or a dict of arrays).
    :param x_axis: X_TIMESTEPS ("timesteps": the cumulated episode lengths), X_EPISODES ("episodes") or
        X_WALLTIME ("walltime_hrs").
    :return: (x, y) with y the episode returns.
    """
    returns = _column(data_frame, "r")
    if x_axis == X_TIMESTEPS:
        return np.cumsum(_column(data_frame, "l")), returns
    if x_axis == X_EPISODES:
        return np.arange(len(returns)), returns
    if x_axis == X_WALLTIME:
        return _column(data_frame, "t") / 3600.0, returns
    raise NotImplementedError(f"Unsupported {x_axis=}, please use one of {POSSIBLE_X_AXES}")


def _pyplot() -> Any:
    try:
        from matplotlib import pyplot as plt
    except ImportError as e:
        raise ImportError("matplotlib is required for plotting: pip install matplotlib") from e
    return plt


def plot_curves(
    xy_list: list[tuple[np.ndarray, np.ndarray]], x_axis: str, title: str, figsize: tuple[int, int] = (8, 2)
) -> None:
    """Scatter each curve's points, with their rolling mean over EPISODES_WINDOW episodes where there are enough.

    :param xy_list: the (x, y) of each curve.
    :param x_axis: the x axis' label (X_TIMESTEPS, X_EPISODES or X_WALLTIME).
    :param title: the figure's title (and name).
    :param figsize: size of the figure (width, height) in inches.
    """
    plt = _pyplot()
    plt.figure(title, figsize=figsize)
    max_x = max(xy[0][-1] for xy in xy_list)
    for x, y in xy_list:
        plt.scatter(x, y, s=2)
        if x.shape[0] >= EPISODES_WINDOW:
            plt.plot(*window_func(x, y, EPISODES_WINDOW, np.mean))
    plt.xlim(0, max_x)
    plt.title(title)
    plt.xlabel(x_axis)
    plt.ylabel("Episode Rewards")
    plt.tight_layout()


def _first_episodes(data: Any, num_timesteps: int) -> Any:
    keep = np.cumsum(_column(data, "l")) <= num_timesteps
    if isinstance(data, dict):
        return {key: np.asarray(value)[keep] for key, value in data.items()}
    return data[keep]


def plot_results(
    dirs: list[str], num_timesteps: int | None, x_axis: str, task_name: str, figsize: tuple[int, int] = (8, 2)
) -> None:
    """Plot the Monitor files of each folder (one curve per folder).

    :param dirs: the folders holding ``*monitor.csv`` files.
    :param num_timesteps: only the episodes within this many timesteps (None: all).
    :param x_axis: X_TIMESTEPS, X_EPISODES or X_WALLTIME.
    :param task_name: the figure's title.
    :param figsize: size of the figure (width, height) in inches.
    """
    frames = [load_results(folder) for folder in dirs]
    if num_timesteps is not None:
        frames = [_first_episodes(frame, num_timesteps) for frame in frames]
    plot_curves([ts2xy(frame, x_axis) for frame in frames], x_axis, task_name, figsize)
