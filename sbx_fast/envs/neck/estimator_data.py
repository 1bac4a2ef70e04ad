"""Data for the neck's pose estimator (thesis 5.1.3): static poses, a dynamic trajectory, sensor faults, errors.

The eight "sensors" are the lengths (m) of the four actuated tendons and of the four passive sensing
tendons, as the real neck's motor encoders and string sensors; the pose is the platform's 6-D pose
``(x, y, z, theta_x, theta_y, theta_z)`` (m, rad; extrinsic x-y-z Euler angles, as the thesis writes it).

- ``static_poses``: command random admissible tension sets, let the neck settle, record lengths and pose
  (the thesis' 200 static poses, 20 to fit and 180 to test).
- ``dynamic_trajectory``: drive the neck through a sequence of such tension sets at the env's control rate
  and rate limit, recording at every control step (the estimator, fit on static poses, sees transients).
- ``inject_faults``: a slack tendon (reads 0), a frozen sensor (keeps the reading it had when it froze),
  a noisy one; any number at once, each from its own onset step.
- ``pose_errors``: position error (mm) and geodesic orientation error (degrees) between 6-D poses.

numpy and MuJoCo only (no JAX).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.envs.neck.model import NeckConfig
from sbx_fast.envs.neck.task import platform_pose_euler, reachable_poses

__all__ = [
    "PoseData",
    "SensorFault",
    "FAULT_KINDS",
    "N_SENSORS",
    "static_poses",
    "dynamic_trajectory",
    "inject_faults",
    "random_faults",
    "euler_to_quaternion",
    "pose_errors",
]

N_SENSORS = 8
FAULT_KINDS = ("slack", "frozen", "noise")


@dataclass(frozen=True)
class PoseData:
    """
    Recorded sensor readings and true poses.

    :param lengths: (n, 8) the four actuated and four sensing tendon lengths (m)
    :param pose: (n, 6) the true platform pose (x, y, z in m; theta_x, theta_y, theta_z in rad)
    :param forces: (n, 4) the commanded tensions (N)
    """

    lengths: np.ndarray
    pose: np.ndarray
    forces: np.ndarray

    def __len__(self) -> int:
        return len(self.lengths)

    def subset(self, index: np.ndarray) -> PoseData:
        """The records at ``index`` (an integer or boolean index array)."""
        return PoseData(self.lengths[index], self.pose[index], self.forces[index])


def _euler(pose7: np.ndarray) -> np.ndarray:
    return np.array([platform_pose_euler(p) for p in np.atleast_2d(pose7)])


def static_poses(config: NeckConfig | None = None, n: int = 200, seed: int = 1) -> PoseData:
    """
    The neck at rest under ``n`` random tension sets (uniform in [min_force, max_force]^4), each settled
    from the neutral state on CPU MuJoCo (``reachable_poses``; 1 s, within 1e-6 of the equilibrium).

    :param config: the neck's physical parameters (default ``NeckConfig()``)
    :param n: number of poses
    :param seed: seed of the tension sets; the env draws its targets with seed 0, so the default 1 keeps
        the estimator's calibration poses apart from the targets
    """
    poses = reachable_poses(config or NeckConfig(), n, seed)
    return PoseData(lengths=poses.tendon_length.copy(), pose=_euler(poses.pose), forces=poses.forces.copy())


def dynamic_trajectory(
    config: NeckConfig | None = None,
    n_waypoints: int = 40,
    hold_steps: int = 15,
    max_force_change: float = 5.0,
    seed: int = 2,
) -> PoseData:
    """
    Drive the neck through ``n_waypoints`` random tension sets, ``hold_steps`` control steps each, the
    tensions moving toward each set by at most ``max_force_change`` per control step (the env's limit), and
    record every control step: the estimator then sees the transients between static poses.

    :param config: the neck's physical parameters (default ``NeckConfig()``)
    :param n_waypoints: number of tension sets visited
    :param hold_steps: control steps spent on each (at 30 Hz, 15 steps = 0.5 s)
    :param max_force_change: largest change of a tension per control step (N)
    :param seed: seed of the tension sets
    :return: ``n_waypoints * hold_steps`` records, in time order
    """
    import mujoco

    from sbx_fast.envs.neck.model import make_xml

    config = config or NeckConfig()
    if n_waypoints < 1 or hold_steps < 1 or max_force_change <= 0:
        raise ValueError(
            f"dynamic_trajectory needs n_waypoints >= 1, hold_steps >= 1 and max_force_change > 0, got "
            f"{n_waypoints}, {hold_steps}, {max_force_change}"
        )
    model = mujoco.MjModel.from_xml_string(make_xml(config))
    data = mujoco.MjData(model)
    platform = model.body("platform").id
    rng = np.random.default_rng(seed)
    waypoints = rng.uniform(config.min_force, config.max_force, size=(n_waypoints, 4))
    data.ctrl[:] = 0.5 * (config.min_force + config.max_force)
    mujoco.mj_step(model, data, nstep=int(round(1.0 / model.opt.timestep)))  # start at rest, mid-range
    lengths, pose, forces = [], [], []
    for target in waypoints:
        for _ in range(hold_steps):
            data.ctrl[:] = data.ctrl + np.clip(target - data.ctrl, -max_force_change, max_force_change)
            mujoco.mj_step(model, data, nstep=config.n_substeps)
            mujoco.mj_forward(model, data)
            lengths.append(data.ten_length.copy())
            pose.append(np.concatenate([data.xpos[platform], data.xquat[platform]]))
            forces.append(data.ctrl.copy())
    return PoseData(lengths=np.array(lengths), pose=_euler(np.array(pose)), forces=np.array(forces))


@dataclass(frozen=True)
class SensorFault:
    """
    One failed sensor.

    :param sensor: which of the 8 sensors (0-3 the actuated tendons, 4-7 the sensing tendons)
    :param kind: ``"slack"`` (a slack tendon: the reading drops to 0), ``"frozen"`` (the reading stays at
        its value at the onset) or ``"noise"`` (Gaussian noise of ``noise_std`` is added)
    :param start: index of the first faulty record (the onset; 0: from the start)
    :param noise_std: standard deviation of the ``"noise"`` fault (m)
    """

    sensor: int
    kind: str = "slack"
    start: int = 0
    noise_std: float = 0.005

    def __post_init__(self) -> None:
        if not 0 <= self.sensor < N_SENSORS or int(self.sensor) != self.sensor:
            raise ValueError(f"SensorFault.sensor must be an integer in 0..{N_SENSORS - 1}, got {self.sensor}")
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"SensorFault.kind must be one of {FAULT_KINDS}, got {self.kind!r}")
        if self.start < 0 or self.noise_std < 0:
            raise ValueError(f"SensorFault needs start >= 0 and noise_std >= 0, got {self.start}, {self.noise_std}")


def inject_faults(
    lengths: np.ndarray,
    faults: Sequence[SensorFault],
    rng: np.random.Generator | None = None,
    frozen_values: np.ndarray | None = None,
) -> np.ndarray:
    """
    Sensor readings with faults: a copy of ``lengths`` where each fault changes its sensor from its onset.

    :param lengths: (n, 8) readings in record order (a trajectory, or independent static poses)
    :param faults: the faults; two on the same sensor apply in order
    :param rng: generator of the noise faults' noise (default: seeded with 0)
    :param frozen_values: (8,) the value a frozen sensor keeps; default its reading at the onset (on a
        trajectory, where it froze). For independent static poses pass the reading of some other pose
        (where the neck was when the sensor froze)
    :return: (n, 8) the faulty readings
    """
    out = np.array(lengths, dtype=np.float64, copy=True)
    if out.ndim != 2 or out.shape[1] != N_SENSORS:
        raise ValueError(f"lengths must have shape (n, {N_SENSORS}), got {out.shape}")
    rng = rng if rng is not None else np.random.default_rng(0)
    for fault in faults:
        rows = slice(fault.start, None)
        if fault.kind == "slack":
            out[rows, fault.sensor] = 0.0
        elif fault.kind == "frozen":
            if frozen_values is not None:
                value = frozen_values[fault.sensor]
            else:
                value = out[min(fault.start, len(out) - 1), fault.sensor]
            out[rows, fault.sensor] = value
        else:
            out[rows, fault.sensor] += rng.normal(0.0, fault.noise_std, size=out[rows, fault.sensor].shape)
    return out


def random_faults(
    rng: np.random.Generator, n_faults: int, kinds: Sequence[str] = FAULT_KINDS, noise_std: float = 0.005
) -> list[SensorFault]:
    """``n_faults`` faults on distinct random sensors, each of a kind drawn from ``kinds``, from record 0."""
    if not 0 <= n_faults <= N_SENSORS:
        raise ValueError(f"n_faults must be in 0..{N_SENSORS}, got {n_faults}")
    sensors = rng.choice(N_SENSORS, size=n_faults, replace=False)
    return [SensorFault(int(s), str(rng.choice(list(kinds))), noise_std=noise_std) for s in sensors]


def euler_to_quaternion(euler: Any, xp: Any = np) -> Any:
    """
    Unit quaternions (w, x, y, z) of extrinsic x-y-z Euler angles (the inverse of ``platform_pose_euler``).

    :param euler: (..., 3) theta_x, theta_y, theta_z (rad)
    :param xp: ``numpy`` or ``jax.numpy``
    """
    half = 0.5 * euler
    cx, cy, cz = xp.cos(half[..., 0]), xp.cos(half[..., 1]), xp.cos(half[..., 2])
    sx, sy, sz = xp.sin(half[..., 0]), xp.sin(half[..., 1]), xp.sin(half[..., 2])
    return xp.stack(
        [
            cx * cy * cz + sx * sy * sz,
            sx * cy * cz - cx * sy * sz,
            cx * sy * cz + sx * cy * sz,
            cx * cy * sz - sx * sy * cz,
        ],
        axis=-1,
    )


def pose_errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Position error (mm) and geodesic orientation error (degrees) of 6-D poses.

    :param estimate: (..., 6) estimated poses
    :param truth: (..., 6) true poses
    """
    estimate, truth = np.asarray(estimate, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    position = 1000.0 * np.linalg.norm(estimate[..., :3] - truth[..., :3], axis=-1)
    dot = np.abs(np.sum(euler_to_quaternion(estimate[..., 3:]) * euler_to_quaternion(truth[..., 3:]), axis=-1))
    return position, np.rad2deg(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))
