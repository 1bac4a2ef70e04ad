"""The neck's data-driven, fault-tolerant pose estimator (thesis 5.1): tendon lengths -> 6-D platform pose.

Regression (eq. 5.1): least squares of the pose on polynomial features of the 8 sensor readings, linear
(degree 1) or second order (degree 2: 1 + 8 + 36 = 45 features, 270 weights). Inputs are standardized and
outputs centred on the fitting data. With 20 poses and 45 features the system is underdetermined: plain
least squares (``ridge=0``) takes the minimum-norm solution, as ``numpy.linalg.lstsq`` and scikit-learn do;
the default adds a small Tikhonov term (``ridge=1e-2`` on the standardized features), which on the
simulated neck (20 fitting poses, 180 test poses, 10 seeds) lowers the polynomial's mean error from 1.3 mm
/ 4.7 degrees (worst seed 10 degrees) to 0.9 mm / 2.2 degrees (worst 3 degrees).

Fault tolerance (eq. 5.2 and the three steps of 5.1.2): one model per mask of m = 2..5 masked sensors
(28 + 56 + 70 + 56 = 210 models, and the 8 that mask one sensor, to estimate after one failure; masking a
sensor is dropping every feature that reads it, which is what filling it with 0 does to a minimum-norm
fit). A model that does not read a failed sensor is unaffected by
it, so the spread of the models' predictions tells a failure, and which sensors failed:

- nominal: the variance (eq. 5.2) of the 28 models with m = 2 stays below its threshold in every pose
  dimension: no failure, and the all-sensor model gives the pose;
- h failures (h = 1..4): the sub-ensemble E_S of a set S of h sensors holds the models with m = h + 1 whose
  masks contain S (none of them reads S, each leaves out one more sensor). If the sensors in S are the
  failed ones, E_S agrees (low variance); every other sub-ensemble holds models reading a failed sensor.
  Masking grows step by step: the first h with a sub-ensemble below its threshold wins (the lowest
  variance relative to its threshold if several pass); the pose comes from the model that reads every
  other sensor (``pose_from="model"``) or, as in the thesis, from the sub-ensemble's mean.

The thresholds are set from the data, not by hand: ``threshold_factor`` times the largest variance seen at
the fitting poses in leave-one-out fits (each pose predicted by models fitted without it), per
sub-ensemble and pose dimension. Everything is numpy, vectorized over a batch of readings (all 210 predictions are one
matrix product); ``predict`` also runs under ``jax.numpy`` (``xp=jnp``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

__all__ = [
    "PoseRegressor",
    "FaultTolerantEstimator",
    "Stage",
    "Estimate",
    "polynomial_features",
    "fit_regressors",
    "fit_fault_tolerant",
    "estimate",
    "FaultTracker",
]

N_SENSORS = 8
POSE_SIZE = 6
DEFAULT_RIDGE = 1e-2


def _feature_sensors(n_inputs: int, degree: int) -> list[tuple[int, ...]]:
    """The sensors each polynomial feature reads: () for the constant, (i,) linear, (i, j) i <= j products."""
    if degree not in (1, 2):
        raise ValueError(f"degree must be 1 (linear) or 2 (second-order polynomial), got {degree}")
    features: list[tuple[int, ...]] = [(), *((i,) for i in range(n_inputs))]
    if degree == 2:
        features += [(i, j) for i in range(n_inputs) for j in range(i, n_inputs)]
    return features


@functools.lru_cache(maxsize=16)
def _pairs(d: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(d)


def polynomial_features(x: Any, degree: int, xp: Any = np) -> Any:
    """
    ``[1, x_i, x_i x_j (i <= j)]`` of inputs ``x`` (..., d): ``1 + d`` features for degree 1, ``1 + d + d (d +
    1) / 2`` for degree 2.

    :param x: (..., d) inputs
    :param degree: 1 or 2
    :param xp: ``numpy`` or ``jax.numpy``
    """
    d = x.shape[-1]
    _feature_sensors(d, degree)  # checks the degree
    parts = [xp.ones(x.shape[:-1] + (1,), dtype=x.dtype), x]
    if degree == 2:
        i, j = _pairs(d)
        parts.append(x[..., i] * x[..., j])
    return xp.concatenate(parts, axis=-1)


@dataclass(frozen=True)
class PoseRegressor:
    """
    Several least-squares models of the pose, each reading a subset of the sensors, as one weight matrix.

    :param degree: 1 (linear) or 2 (second-order polynomial)
    :param in_mean: (8,) mean of the fitting readings (m)
    :param in_scale: (8,) their standard deviation (m)
    :param out_mean: (6,) mean of the fitting poses
    :param weights: (n_features, n_models * 6) the models' weights (0 for features a model does not read)
    :param used: (n_models, 8) which sensors each model reads
    """

    degree: int
    in_mean: np.ndarray
    in_scale: np.ndarray
    out_mean: np.ndarray
    weights: np.ndarray
    used: np.ndarray

    @property
    def n_models(self) -> int:
        return len(self.used)

    def predict(self, lengths: Any, xp: Any = np) -> Any:
        """
        Every model's pose prediction.

        :param lengths: (..., 8) sensor readings (m)
        :param xp: ``numpy`` or ``jax.numpy``
        :return: (..., n_models, 6) poses (x, y, z in m; theta_x, theta_y, theta_z in rad)
        """
        x = (lengths - xp.asarray(self.in_mean)) / xp.asarray(self.in_scale)
        out = polynomial_features(x, self.degree, xp) @ xp.asarray(self.weights)
        return out.reshape(out.shape[:-1] + (self.n_models, POSE_SIZE)) + xp.asarray(self.out_mean)


def _check_data(lengths: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lengths, poses = np.asarray(lengths, dtype=np.float64), np.asarray(poses, dtype=np.float64)
    if lengths.ndim != 2 or lengths.shape[1] != N_SENSORS or poses.shape != (len(lengths), POSE_SIZE):
        raise ValueError(
            f"the estimator fits (n, {N_SENSORS}) readings to (n, {POSE_SIZE}) poses, got {lengths.shape} and {poses.shape}"
        )
    if len(lengths) < 2 or not (np.all(np.isfinite(lengths)) and np.all(np.isfinite(poses))):
        raise ValueError(f"the estimator needs at least 2 finite records, got {len(lengths)}")
    return lengths, poses


def fit_regressors(
    lengths: np.ndarray, poses: np.ndarray, used: np.ndarray | None = None, degree: int = 2, ridge: float = DEFAULT_RIDGE
) -> PoseRegressor:
    """
    Least squares of ``poses`` on polynomial features of ``lengths``, one model per row of ``used``.

    :param lengths: (n, 8) sensor readings (m)
    :param poses: (n, 6) true poses
    :param used: (n_models, 8) booleans, the sensors each model reads; default one model reading all 8
    :param degree: 1 (linear) or 2 (second-order polynomial)
    :param ridge: Tikhonov weight on the standardized features; 0 is plain (minimum-norm) least squares
    """
    lengths, poses = _check_data(lengths, poses)
    used = np.ones((1, N_SENSORS), bool) if used is None else np.asarray(used, bool).reshape(-1, N_SENSORS)
    if ridge < 0:
        raise ValueError(f"ridge must be >= 0, got {ridge}")
    in_mean, in_scale = lengths.mean(0), lengths.std(0)
    in_scale = np.where(in_scale > 1e-12, in_scale, 1.0)
    out_mean = poses.mean(0)
    a = polynomial_features((lengths - in_mean) / in_scale, degree)
    reads = _feature_sensors(N_SENSORS, degree)
    feature_used = np.array([[all(u[s] for s in sensors) for sensors in reads] for u in used])  # (M, F)
    a_models = a[None] * feature_used[:, None, :]  # (M, n, F): an unread feature is a zero column
    y = poses - out_mean
    if ridge == 0:
        w = np.linalg.pinv(a_models, rcond=1e-12) @ y  # minimum norm: unread features get weight 0
    else:
        gram = np.swapaxes(a_models, 1, 2) @ a_models + ridge * np.eye(a.shape[1])
        w = np.linalg.solve(gram, np.swapaxes(a_models, 1, 2) @ y)
    weights = np.transpose(w, (1, 0, 2)).reshape(a.shape[1], len(used) * POSE_SIZE)
    return PoseRegressor(degree, in_mean, in_scale, out_mean, weights, used)


@dataclass(frozen=True)
class Stage:
    """
    The sub-ensembles that test one number of failures.

    :param n_failures: the failures this stage handles (its models mask ``n_failures + 1`` sensors)
    :param groups: (n_groups, group_size) indices of each sub-ensemble's models in the ensemble
    :param failed: (n_groups, 8) the sensors each sub-ensemble leaves out (the failures it explains)
    :param threshold: (n_groups, 6) the variance threshold of each sub-ensemble and pose dimension (each
        sub-ensemble's own: three sensors say less about the pose than five, and some triples less than others)
    :param exact: (n_groups,) index of the model that reads every sensor but the group's ``failed`` ones
    """

    n_failures: int
    groups: np.ndarray
    failed: np.ndarray
    threshold: np.ndarray
    exact: np.ndarray


@dataclass(frozen=True)
class FaultTolerantEstimator:
    """
    The all-sensor model, the ensemble over sensor masks and the detection stages (``fit_fault_tolerant``).

    :param nominal: the model reading all 8 sensors (used when no failure is detected)
    :param ensemble: one model per mask of m = 1 .. max_failures + 1 masked sensors (those of m >= 2 detect,
        those of m <= max_failures estimate the pose once failures are found)
    :param nominal_models: indices of the m = 2 models, whose variance detects a first failure
    :param nominal_threshold: (6,) their variance threshold
    :param stages: one ``Stage`` per number of failures, 1 .. max_failures
    """

    nominal: PoseRegressor
    ensemble: PoseRegressor
    nominal_models: np.ndarray
    nominal_threshold: np.ndarray
    stages: tuple[Stage, ...]

    @property
    def max_failures(self) -> int:
        return len(self.stages)


@dataclass(frozen=True)
class Estimate:
    """
    What ``estimate`` returns for a batch of readings.

    :param pose: (n, 6) the estimated poses
    :param failed: (n, 8) the sensors found faulty
    :param reliable: (n,) False where even the largest masking left no sub-ensemble below its threshold
    """

    pose: np.ndarray
    failed: np.ndarray
    reliable: np.ndarray


def _masks(n_masked: int) -> list[tuple[int, ...]]:
    return list(combinations(range(N_SENSORS), n_masked))


def _variance_ratio(predictions: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """max over pose dimensions of variance (eq. 5.2, over the models' axis -2) / threshold."""
    return np.max(np.var(predictions, axis=-2) / threshold, axis=-1)


def fit_fault_tolerant(
    lengths: np.ndarray,
    poses: np.ndarray,
    degree: int = 2,
    ridge: float = DEFAULT_RIDGE,
    max_failures: int = 4,
    threshold_factor: float = 3.0,
) -> FaultTolerantEstimator:
    """
    Fit the all-sensor model and the mask ensemble, and set the thresholds by leave-one-out.

    :param lengths: (n, 8) sensor readings at the fitting poses (m)
    :param poses: (n, 6) true poses
    :param degree: 1 (linear) or 2 (second-order polynomial), for every model
    :param ridge: Tikhonov weight (0: minimum-norm least squares)
    :param max_failures: failures handled, 0..5 (models mask up to ``max_failures + 1`` of the 8 sensors;
        the thesis handles 4, leaving 3 sensors)
    :param threshold_factor: each threshold is this factor times the largest leave-one-out variance of its
        sub-ensemble at the fitting poses
    """
    lengths, poses = _check_data(lengths, poses)
    if int(max_failures) != max_failures or not 0 <= max_failures <= N_SENSORS - 3:
        raise ValueError(f"max_failures must be an integer in 0..{N_SENSORS - 3}, got {max_failures}")
    if threshold_factor <= 0:
        raise ValueError(f"threshold_factor must be positive, got {threshold_factor}")
    # masks of 2.. max_failures + 1 sensors detect; masks of 1.. max_failures sensors estimate after a detection
    masks = [mask for m in range(1, max_failures + 2) for mask in _masks(m)]
    used = np.ones((len(masks), N_SENSORS), bool)
    for row, mask in zip(used, masks, strict=True):
        row[list(mask)] = False
    index = {mask: i for i, mask in enumerate(masks)}
    nominal_models = np.array([index[mask] for mask in _masks(2)])
    layout = []
    for h in range(1, max_failures + 1):
        groups, failed, exact = [], [], []
        for subset in _masks(h):
            exact.append(index[subset])
            groups.append([index[tuple(sorted((*subset, extra)))] for extra in range(N_SENSORS) if extra not in subset])
            failed.append(np.isin(np.arange(N_SENSORS), subset))
        layout.append((h, np.array(groups), np.array(failed), np.array(exact)))

    # leave-one-out: the spread of the ensemble at a pose it was not fitted on, per stage
    nominal_var, stage_var = [], [[] for _ in layout]
    for i in range(len(lengths)):
        keep = np.arange(len(lengths)) != i
        loo = fit_regressors(lengths[keep], poses[keep], used, degree, ridge).predict(lengths[i])
        nominal_var.append(np.var(loo[nominal_models], axis=0))
        for k, (_, groups, _, _) in enumerate(layout):
            stage_var[k].append(np.var(loo[groups], axis=1))  # (groups, 6)
    floor = 1e-18  # exact data (variance 0) still needs a positive threshold
    stages = tuple(
        Stage(h, groups, failed, threshold_factor * np.maximum(np.max(stage_var[k], axis=0), floor), exact)
        for k, (h, groups, failed, exact) in enumerate(layout)
    )
    return FaultTolerantEstimator(
        nominal=fit_regressors(lengths, poses, None, degree, ridge),
        ensemble=fit_regressors(lengths, poses, used, degree, ridge),
        nominal_models=nominal_models,
        nominal_threshold=threshold_factor * np.maximum(np.max(nominal_var, axis=0), floor),
        stages=stages,
    )


def estimate(
    est: FaultTolerantEstimator, lengths: np.ndarray, known_failed: np.ndarray | None = None, pose_from: str = "model"
) -> Estimate:
    """
    Detect failed sensors and estimate the pose without them (the three steps, masking step by step).

    :param est: the fitted estimator
    :param lengths: (n, 8) or (8,) sensor readings (m), possibly faulty
    :param known_failed: (n, 8) or (8,) sensors already known to have failed (``FaultTracker`` keeps them
        over a trajectory): only sub-ensembles leaving them out are considered; default none
    :param pose_from: after a detection, ``"model"`` takes the pose from the model reading every sensor not
        found faulty (the most information left), ``"ensemble"`` from the mean of the sub-ensemble that
        passed (the thesis' choice; each of its models leaves out one more sensor)
    :return: the poses, the sensors found faulty and whether a sub-ensemble passed its threshold
    """
    if pose_from not in ("model", "ensemble"):
        raise ValueError(f"pose_from must be 'model' or 'ensemble', got {pose_from!r}")
    lengths = np.asarray(lengths, dtype=np.float64)
    single = lengths.ndim == 1
    lengths = np.atleast_2d(lengths)
    n = len(lengths)
    known = np.zeros((n, N_SENSORS), bool) if known_failed is None else np.broadcast_to(known_failed, (n, N_SENSORS))
    known = np.asarray(known, bool)
    n_known = known.sum(1)
    if np.any(n_known > est.max_failures):
        raise ValueError(f"known_failed names more sensors than the estimator handles ({est.max_failures})")
    predictions = est.ensemble.predict(lengths)  # (n, models, 6)
    pose = est.nominal.predict(lengths)[:, 0].copy()
    failed = np.zeros((n, N_SENSORS), bool)
    decided = (n_known == 0) & (_variance_ratio(predictions[:, est.nominal_models], est.nominal_threshold) < 1.0)
    fallback_pose, fallback_failed = pose.copy(), failed.copy()
    for stage in est.stages:
        if decided.all():  # the nominal case stops here: no sub-ensemble needs to be looked at
            break
        ratio = _variance_ratio(predictions[:, stage.groups], stage.threshold)  # (n, groups)
        eligible = ~np.any(known[:, None, :] & ~stage.failed[None], axis=-1) & (stage.n_failures >= n_known[:, None])
        ratio = np.where(eligible, ratio, np.inf)
        best = np.argmin(ratio, axis=1)
        best_ratio = ratio[np.arange(n), best]
        if pose_from == "model":
            best_pose = predictions[np.arange(n), stage.exact[best]]
        else:
            best_pose = predictions[np.arange(n)[:, None], stage.groups[best]].mean(axis=1)
        take = ~decided & (best_ratio < 1.0)
        pose[take], failed[take] = best_pose[take], stage.failed[best[take]]
        decided |= take
        # if no stage passes, the largest masking's best sub-ensemble is the least bad guess
        last = np.isfinite(best_ratio)
        fallback_pose[last], fallback_failed[last] = best_pose[last], stage.failed[best[last]]
    if est.stages:
        pose[~decided], failed[~decided] = fallback_pose[~decided], fallback_failed[~decided]
    out = Estimate(pose=pose, failed=failed | known, reliable=decided)
    if single:
        return Estimate(pose=out.pose[0], failed=out.failed[0], reliable=out.reliable[0])
    return out


class FaultTracker:
    """
    The estimator along a trajectory: a sensor found faulty stays masked (failures accumulate, as in
    thesis Fig. 5.7), so that a frozen sensor that agrees again by chance is not trusted again.

    A new failure is committed once ``estimate`` has found the same faulty set at ``confirm_steps``
    consecutive readings (a transient, or a frozen sensor that has only begun to disagree, can otherwise
    point at the wrong sensor for a step or two, and a committed sensor is never trusted again); until then
    each reading's own estimate is returned.

    :param estimator: the fitted estimator
    :param confirm_steps: consecutive readings that must agree on a new failure before it is kept
    """

    def __init__(self, estimator: FaultTolerantEstimator, confirm_steps: int = 3):
        if int(confirm_steps) != confirm_steps or confirm_steps < 1:
            raise ValueError(f"confirm_steps must be a positive integer, got {confirm_steps}")
        self.estimator = estimator
        self.confirm_steps = int(confirm_steps)
        self.reset()

    def reset(self) -> None:
        """Forget the failures (a new episode, or sensors repaired)."""
        self.failed = np.zeros(N_SENSORS, bool)
        self._candidate = self.failed
        self._count = 0

    def __call__(self, lengths: np.ndarray) -> np.ndarray:
        """The pose (6,) from one reading (8,); updates ``failed``."""
        out = estimate(self.estimator, lengths, self.failed)
        if out.reliable and not np.array_equal(out.failed, self.failed):
            same = np.array_equal(out.failed, self._candidate)
            self._candidate, self._count = out.failed, (self._count + 1 if same else 1)
            if self._count >= self.confirm_steps:
                self.failed, self._count = out.failed.copy(), 0
        else:
            self._candidate, self._count = self.failed, 0
        return out.pose
