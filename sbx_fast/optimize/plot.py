"""The optimization-history plot (thesis Fig. 6.11, 6.13): each trial's objective and the best so far."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

__all__ = ["plot_history", "best_so_far"]


def best_so_far(values: Any) -> np.ndarray:
    """The running maximum of the trials' values (non-finite values are skipped)."""
    values = np.asarray(values, dtype=np.float64)
    return np.fmax.accumulate(np.where(np.isfinite(values), values, np.nan))


def plot_history(
    values: Any,
    path: str | os.PathLike | None = None,
    ylabel: str = "objective",
    title: str = "Optimization history",
    reference: dict[str, float] | None = None,
) -> Any:
    """
    Plot each trial's value (dots) and the best value so far (line).

    :param values: the trials' objective values, in order (``OptimizationResult.values``)
    :param path: where to save the figure (PNG, PDF, ... by its suffix); None: only return it
    :param ylabel: the objective's name (``OptimizationResult.objective.name``)
    :param title: the figure's title
    :param reference: horizontal lines to draw, label -> value (e.g. ``{"hand-tuned": 0.24}``)
    :return: the matplotlib figure
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    values = np.asarray(values, dtype=np.float64)
    trials = np.arange(len(values))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.scatter(trials, values, s=10, alpha=0.6, label="trial")
    ax.plot(trials, best_so_far(values), color="C3", label="best so far")
    for i, (label, value) in enumerate((reference or {}).items()):
        ax.axhline(value, color=f"C{i + 4}", linestyle="--", label=label)
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
