"""The neck's feedforward controller (thesis 5.2.2): desired tensions for a target pose, learned from the same
static calibration poses as the pose estimator (never the simulator's table of targets).

Two inverse models, as the thesis' footnote offers:

- ``invert_linear_estimator``: the linear estimator ``q = q0 + A l~`` (``l~`` the standardized lengths)
  inverted with the pseudo-inverse over the lengths that tensions produce (``l~ = H (f - f0)``, fitted on
  the same poses): ``f = f0 + (A H)+ (q - q0)``, in pose units scaled by their spread;
- ``fit_inverse``: least squares of the tensions on (polynomial features of) the pose directly.

``FeedforwardController`` is a base controller for ``ResidualAction``: it moves the tensions toward the
inverse model's tensions for the env's target at the env's rate limit, so with a zero residual the neck
settles at the feedforward's guess.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.envs.neck.estimator import DEFAULT_RIDGE, fit_regressors, polynomial_features
from sbx_fast.envs.neck.sensed_env import quaternion_to_euler

__all__ = ["InverseModel", "fit_inverse", "invert_linear_estimator", "FeedforwardController"]


@dataclass(frozen=True)
class InverseModel:
    """
    Tensions from a 6-D pose: ``f = f0 + phi((q - q_mean) / q_scale) @ weights``.

    :param degree: degree of the pose features (1 or 2)
    :param in_mean: (6,) mean pose of the fitting data
    :param in_scale: (6,) its standard deviation
    :param out_mean: (4,) mean tensions (N)
    :param weights: (n_features, 4)
    """

    degree: int
    in_mean: np.ndarray
    in_scale: np.ndarray
    out_mean: np.ndarray
    weights: np.ndarray

    def forces(self, pose: np.ndarray) -> np.ndarray:
        """(..., 4) tensions (N, unclipped) for (..., 6) poses (x, y, z in m; theta_x, theta_y, theta_z in rad)."""
        x = (np.asarray(pose, dtype=np.float64) - self.in_mean) / self.in_scale
        return self.out_mean + polynomial_features(x, self.degree) @ self.weights


def _standardize(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    scale = x.std(0)
    return x.mean(0), np.where(scale > 1e-12, scale, 1.0)


def fit_inverse(poses: np.ndarray, forces: np.ndarray, degree: int = 1, ridge: float = DEFAULT_RIDGE) -> InverseModel:
    """
    Least squares of the tensions on the pose (the inverse problem, fitted directly).

    :param poses: (n, 6) calibration poses
    :param forces: (n, 4) the tensions that held them (N)
    :param degree: 1 (linear) or 2 (second-order polynomial)
    :param ridge: Tikhonov weight on the standardized features (0: minimum-norm least squares)
    """
    poses, forces = np.asarray(poses, dtype=np.float64), np.asarray(forces, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 6 or forces.shape != (len(poses), 4):
        raise ValueError(f"fit_inverse needs (n, 6) poses and (n, 4) forces, got {poses.shape} and {forces.shape}")
    in_mean, in_scale = _standardize(poses)
    a = polynomial_features((poses - in_mean) / in_scale, degree)
    y = forces - forces.mean(0)
    if ridge > 0:
        weights = np.linalg.solve(a.T @ a + ridge * np.eye(a.shape[1]), a.T @ y)
    else:
        weights = np.linalg.pinv(a, rcond=1e-12) @ y
    return InverseModel(degree, in_mean, in_scale, forces.mean(0), weights)


def invert_linear_estimator(
    lengths: np.ndarray, poses: np.ndarray, forces: np.ndarray, ridge: float = DEFAULT_RIDGE
) -> InverseModel:
    """
    The linear pose estimator fitted on the calibration data, inverted with the pseudo-inverse over the
    lengths the tensions can produce.

    The estimator is ``q = q0 + A l~`` (``l~`` the standardized lengths, 8 of them for 6 pose numbers);
    the lengths follow the tensions, ``l~ = H (f - f0)`` (a linear fit on the same poses). The tensions
    for a pose are the least-squares solution of ``A H (f - f0) = q - q0`` in pose units scaled by the
    poses' spread: ``f = f0 + (S A H)+ S (q - q0)``, ``S = diag(1 / std(q))``. (The bare ``A+ (q - q0)``
    gives the minimum-norm lengths, which no tension set produces: the neck's lengths lie on a 4-D
    manifold.)

    :param lengths: (n, 8) sensor readings at the calibration poses (m)
    :param poses: (n, 6) the poses
    :param forces: (n, 4) the tensions (N)
    :param ridge: Tikhonov weight of both linear fits
    """
    forces = np.asarray(forces, dtype=np.float64)
    estimator = fit_regressors(lengths, poses, degree=1, ridge=ridge)
    a = estimator.weights[1:].T  # (6, 8): pose change per standardized length
    x = (np.asarray(lengths, dtype=np.float64) - estimator.in_mean) / estimator.in_scale
    f_mean = forces.mean(0)
    df = forces - f_mean
    h = np.linalg.solve(df.T @ df + ridge * np.eye(4), df.T @ x).T  # (8, 4): standardized lengths per N
    pose_scale = np.where(np.std(poses, axis=0) > 1e-12, np.std(poses, axis=0), 1.0)
    gain = np.linalg.pinv((a @ h) / pose_scale[:, None]) / pose_scale[None, :]  # (4, 6)
    weights = np.concatenate([np.zeros((1, 4)), gain.T], axis=0)
    return InverseModel(1, estimator.out_mean.copy(), np.ones(6), f_mean, weights)


class FeedforwardController:
    """
    A base controller for the neck: tension changes toward the inverse model's tensions for the target.

    ``controller(obs, env) -> action``: reads the env's target pose and current tensions
    (``env.unwrapped.get_sim_state()``; on the robot the target is commanded and the tensions are set by
    the controller itself, so neither needs the pose sensor), and returns ``clip((f_ff - f) /
    max_force_change, -1, 1)``, the env's action that closes the gap at its rate limit.

    :param inverse: the inverse model (``fit_inverse`` or ``invert_linear_estimator``)
    """

    def __init__(self, inverse: InverseModel):
        self.inverse = inverse

    def target_forces(self, target: np.ndarray, env: gym.Env) -> np.ndarray:
        """
        The feedforward tensions (N), within the env's limits.

        :param target: the target pose, position (m) and quaternion (w, x, y, z)
        :param env: the neck env (for its tension limits)
        """
        target = np.asarray(target, dtype=np.float64)
        pose = np.concatenate([target[0:3], quaternion_to_euler(target[3:7])])
        c = env.unwrapped.task.config
        return np.clip(self.inverse.forces(pose), c.min_force, c.max_force)

    def __call__(self, obs: Any, env: gym.Env) -> np.ndarray:
        unwrapped = env.unwrapped
        state = unwrapped.get_sim_state()
        gap = self.target_forces(state["target"], env) - np.asarray(state["forces"], dtype=np.float64)
        return np.clip(gap / unwrapped.task.max_force_change, -1.0, 1.0)
