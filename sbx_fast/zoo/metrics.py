"""The aggregate metrics of Agarwal et al. (2021), "Deep RL at the edge of the statistical precipice", as the
``rliable`` package defines them (rliable itself does not import with pandas 3 and arch 7, so they are here, in
numpy): IQM, median, mean and optimality gap of normalized scores with stratified bootstrap confidence
intervals, performance profiles (run-score distributions) and the probability of improvement.

A score matrix is ``(runs, tasks)``: one normalized score per run (seed) and task (env).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = [
    "aggregate_iqm",
    "aggregate_mean",
    "aggregate_median",
    "aggregate_optimality_gap",
    "interval_estimates",
    "performance_profile",
    "probability_of_improvement",
    "stratified_bootstrap_indices",
]


def aggregate_iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all scores (scipy's ``trim_mean(x, 0.25)``, as rliable).

    :param scores: ``(runs, tasks)``.
    """
    flat = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    cut = int(0.25 * flat.size)
    return float(np.mean(flat[cut : flat.size - cut]))


def aggregate_median(scores: np.ndarray) -> float:
    """The median over tasks of the mean over runs.

    :param scores: ``(runs, tasks)``.
    """
    return float(np.median(np.mean(scores, axis=0)))


def aggregate_mean(scores: np.ndarray) -> float:
    """The mean over tasks of the mean over runs.

    :param scores: ``(runs, tasks)``.
    """
    return float(np.mean(np.mean(scores, axis=0)))


def aggregate_optimality_gap(scores: np.ndarray, gamma: float = 1.0) -> float:
    """How far below ``gamma`` the scores fall on average (scores above gamma count as gamma).

    :param scores: ``(runs, tasks)``.
    :param gamma: the target normalized score.
    """
    return float(gamma - np.mean(np.minimum(scores, gamma)))


def stratified_bootstrap_indices(n_runs: int, n_tasks: int, reps: int, rng: np.random.Generator) -> np.ndarray:
    """Run indices resampled with replacement within each task (strata: the tasks).

    :param n_runs: runs per task.
    :param n_tasks: tasks.
    :param reps: bootstrap resamples.
    :param rng: the random generator.
    :return: ``(reps, n_runs, n_tasks)`` indices into the runs.
    """
    return rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))


def _resample(scores: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """``(reps, runs, tasks)``: the scores of each resample."""
    return np.take_along_axis(scores[None], indices, axis=1)


def interval_estimates(scores: np.ndarray, metric: Callable[[np.ndarray], float], reps: int = 2000,
                       confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:  # fmt: skip
    """A metric and its stratified bootstrap percentile confidence interval (rliable's ``get_interval_estimates``).

    :param scores: ``(runs, tasks)``.
    :param metric: a function of a score matrix.
    :param reps: bootstrap resamples.
    :param confidence: the interval's level.
    :param seed: the bootstrap's seed.
    :return: (point estimate, lower, upper).
    """
    scores = np.asarray(scores, dtype=np.float64)
    rng = np.random.default_rng(seed)
    indices = stratified_bootstrap_indices(scores.shape[0], scores.shape[1], reps, rng)
    values = np.array([metric(sample) for sample in _resample(scores, indices)])
    alpha = (1 - confidence) / 2
    low, high = np.percentile(values, [100 * alpha, 100 * (1 - alpha)])
    return metric(scores), float(low), float(high)


def performance_profile(scores: np.ndarray, taus: np.ndarray, reps: int = 2000, confidence: float = 0.95,
                        seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The run-score distribution: the fraction of runs (over all tasks) whose score exceeds each tau, with
    stratified bootstrap percentile bands.

    :param scores: ``(runs, tasks)``.
    :param taus: thresholds.
    :param reps: bootstrap resamples.
    :param confidence: the band's level.
    :param seed: the bootstrap's seed.
    :return: (fraction, lower, upper), each of ``taus``' shape.
    """
    scores = np.asarray(scores, dtype=np.float64)
    taus = np.asarray(taus, dtype=np.float64)
    profile = np.mean(scores[..., None] > taus, axis=(0, 1))
    rng = np.random.default_rng(seed)
    samples = _resample(scores, stratified_bootstrap_indices(scores.shape[0], scores.shape[1], reps, rng))
    boot = np.mean(samples[..., None] > taus, axis=(1, 2))
    alpha = (1 - confidence) / 2
    low, high = np.percentile(boot, [100 * alpha, 100 * (1 - alpha)], axis=0)
    return profile, low, high


def _improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks: the Mann-Whitney U statistic of each task over m * n (ties count 1/2)."""
    greater = x[:, None, :] > y[None, :, :]
    ties = x[:, None, :] == y[None, :, :]
    return float(np.mean(np.mean(greater + 0.5 * ties, axis=(0, 1))))


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = 2000, confidence: float = 0.95,
                               seed: int = 0) -> tuple[float, float, float]:  # fmt: skip
    """The probability that algorithm X beats algorithm Y on a random task, with a stratified bootstrap interval
    (each algorithm's runs resampled within each task).

    :param x: X's ``(runs_x, tasks)`` scores.
    :param y: Y's ``(runs_y, tasks)`` scores, on the same tasks.
    :param reps: bootstrap resamples.
    :param confidence: the interval's level.
    :param seed: the bootstrap's seed.
    :return: (P(X > Y), lower, upper).
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must score the same tasks, got {x.shape[1]} and {y.shape[1]}")
    rng = np.random.default_rng(seed)
    ix = stratified_bootstrap_indices(x.shape[0], x.shape[1], reps, rng)
    iy = stratified_bootstrap_indices(y.shape[0], y.shape[1], reps, rng)
    values = np.array([_improvement(a, b) for a, b in zip(_resample(x, ix), _resample(y, iy), strict=True)])
    alpha = (1 - confidence) / 2
    low, high = np.percentile(values, [100 * alpha, 100 * (1 - alpha)])
    return _improvement(x, y), float(low), float(high)
