"""The neck as the robot senses it: the pose from the fault-tolerant estimator over (possibly faulty) sensors,
and the thesis' 4-D goal with its 16-D input (sections 4.5.3 and 5.1).

``gym.make("sbx_fast/TendonNeck-v0", pose_source="estimator")`` observes and rewards the pose estimated
from the 8 sensor readings, as on the robot (where no tracking system runs after calibration); the true
pose and its errors stay in ``info`` for evaluation. The estimator is calibrated once per process and
physical config on its own static poses (20 by default, drawn apart from the env's targets).

``thesis_observation=True`` gives section 4.5.3's task: the goal is ``(theta_x, theta_y, theta_z, height)``
(rad, and cm from the neutral pose: the thesis' x is the neck's axial coordinate, z here) and the
observation is 16 numbers: the 4 actuated tendon lengths (cm from neutral), the 4 normalized tensions, the
4-D pose and the 4-D target (the goal-conditioned form splits off the last 8 as achieved and desired goal).
Reward and success then use the geodesic angle between the goal orientations and the height difference.

``sensor_faults`` breaks sensors during episodes: a list of ``SensorFault`` (onset in env steps), or a
number of faults drawn per episode (random sensors and onsets, kinds from ``fault_kinds``).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbx_fast.envs.neck.estimator import DEFAULT_RIDGE, FaultTolerantEstimator, FaultTracker, fit_fault_tolerant
from sbx_fast.envs.neck.estimator_data import FAULT_KINDS, N_SENSORS, SensorFault, euler_to_quaternion, static_poses
from sbx_fast.envs.neck.gym_env import TendonNeckEnv
from sbx_fast.envs.neck.gym_env import make_tendon_neck as make_plain_tendon_neck
from sbx_fast.envs.neck.model import NeckConfig
from sbx_fast.envs.neck.task import CM, NeckTask

__all__ = [
    "EstimatorOptions",
    "SensedNeckEnv",
    "SensedNeckGoalEnv",
    "ThesisNeckTask",
    "make_tendon_neck",
    "calibrated_estimator",
]

SENSING_OPTIONS = ("pose_source", "thesis_observation", "estimator", "sensor_faults", "fault_kinds")
THESIS_GOAL_SIZE = 4


@dataclasses.dataclass(frozen=True)
class EstimatorOptions:
    """
    How the env's estimator is calibrated and used.

    :param n_poses: static calibration poses (the thesis: 20)
    :param seed: seed of their tension sets (the env's targets use 0)
    :param degree: 1 (linear) or 2 (second-order polynomial)
    :param ridge: Tikhonov weight of the least squares (0: plain)
    :param threshold_factor: the detection thresholds over the leave-one-out variances
    :param fault_tolerant: detect and mask failed sensors (``FaultTracker``); False reads every sensor
    :param confirm_steps: consecutive steps that must agree on a new failure before it is kept
    """

    n_poses: int = 20
    seed: int = 1
    degree: int = 2
    ridge: float = DEFAULT_RIDGE
    threshold_factor: float = 3.0
    fault_tolerant: bool = True
    confirm_steps: int = 3


@functools.lru_cache(maxsize=8)
def calibrated_estimator(config: NeckConfig, options: EstimatorOptions) -> FaultTolerantEstimator:
    """The estimator fitted on ``options.n_poses`` static poses of the neck ``config`` (cached per process)."""
    data = static_poses(config, options.n_poses, options.seed)
    return fit_fault_tolerant(
        data.lengths, data.pose, options.degree, options.ridge, threshold_factor=options.threshold_factor
    )


def quaternion_to_euler(quat: Any, xp: Any = np) -> Any:
    """Extrinsic x-y-z Euler angles (..., 3) of unit quaternions (..., 4) (w, x, y, z), as ``platform_pose_euler``."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return xp.stack(
        [
            xp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            xp.arcsin(xp.clip(2 * (w * y - z * x), -1.0, 1.0)),
            xp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
        ],
        axis=-1,
    )


@dataclasses.dataclass(frozen=True)
class ThesisNeckTask(NeckTask):
    """``NeckTask`` with the thesis' 4-D goal ``(theta_x, theta_y, theta_z, height in cm from neutral)``."""

    def goal(self, xp: Any, pose: Any) -> Any:
        height = CM * (pose[2] - self.poses.neutral_pose[2])
        return xp.concatenate([quaternion_to_euler(pose[3:7], xp), xp.asarray([height])])

    def errors(self, xp: Any, achieved_goal: Any, desired_goal: Any) -> tuple[Any, Any]:
        """Height error (m) and geodesic angle (rad) between 4-D goals (batched over leading axes)."""
        distance = xp.abs(achieved_goal[..., 3] - desired_goal[..., 3]) / CM
        a, d = euler_to_quaternion(achieved_goal[..., 0:3], xp), euler_to_quaternion(desired_goal[..., 0:3], xp)
        angle = 2.0 * xp.arccos(xp.clip(xp.abs(xp.sum(a * d, axis=-1)), 0.0, 1.0))
        return distance, angle


class SensedNeckEnv(TendonNeckEnv):
    """
    ``TendonNeckEnv`` observing through its sensors: the estimated pose, faulty sensors, the thesis' goal.

    ``info`` adds ``true_position_error``, ``true_orientation_error`` and ``true_is_success`` (the same
    measures on the true pose), ``estimated_pose_euler`` and ``failed_sensors`` (those the estimator
    masks); ``pose_euler`` stays the true pose.

    :param config: the neck's physical parameters (``NeckConfig``)
    :param pose_source: ``"simulator"`` (the true pose, as ``TendonNeckEnv``) or ``"estimator"`` (the
        pose estimated from the 8 sensor readings)
    :param thesis_observation: the 4-D goal and 16-D input of thesis 4.5.3 instead of the 7-D goal and 26-D
        observation
    :param estimator: ``EstimatorOptions`` or a dict of its fields
    :param sensor_faults: ``SensorFault`` list (``start`` in env steps from the episode's start; a frozen
        sensor keeps its reading at the onset), or a number of faults drawn each episode on distinct random
        sensors, with onsets uniform over the episode
    :param fault_kinds: the kinds drawn when ``sensor_faults`` is a number
    :param kwargs: ``render_mode``, ``width``, ``height``, the task options and ``NeckConfig`` overrides of
        ``TendonNeckEnv``
    """

    def __init__(
        self,
        config: NeckConfig | None = None,
        pose_source: str = "simulator",
        thesis_observation: bool = False,
        estimator: EstimatorOptions | dict[str, Any] | None = None,
        sensor_faults: Sequence[SensorFault] | int = (),
        fault_kinds: Sequence[str] = FAULT_KINDS,
        **kwargs: Any,
    ):
        if pose_source not in ("simulator", "estimator"):
            raise ValueError(f"pose_source must be 'simulator' or 'estimator', got {pose_source!r}")
        if isinstance(estimator, dict):
            estimator = EstimatorOptions(**estimator)
        self.estimator_options = estimator or EstimatorOptions()
        if isinstance(sensor_faults, int):
            if not 0 <= sensor_faults <= N_SENSORS:
                raise ValueError(f"sensor_faults as a number must be in 0..{N_SENSORS}, got {sensor_faults}")
        elif not all(isinstance(f, SensorFault) for f in sensor_faults):
            raise TypeError("sensor_faults must be a number or a list of SensorFault(sensor, kind, start)")
        if not fault_kinds or any(kind not in FAULT_KINDS for kind in fault_kinds):
            raise ValueError(f"fault_kinds must be a non-empty list of {FAULT_KINDS}, got {fault_kinds}")
        self.pose_source, self.thesis_observation = pose_source, bool(thesis_observation)
        self.sensor_faults, self.fault_kinds = sensor_faults, tuple(fault_kinds)
        super().__init__(config, **kwargs)
        if self.thesis_observation:
            self.task = ThesisNeckTask(**{f.name: getattr(self.task, f.name) for f in dataclasses.fields(NeckTask)})
            self.observation_space = _thesis_space(self.task.goal_conditioned)
        self._estimator = (
            calibrated_estimator(self.task.config, self.estimator_options) if pose_source == "estimator" else None
        )
        self._tracker = FaultTracker(self._estimator, self.estimator_options.confirm_steps) if self._estimator else None
        self._faults: list[SensorFault] = []
        self._frozen: dict[int, float] = {}
        self._estimated = np.zeros(6)

    # --- episode faults ------------------------------------------------------------------------------

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Restore a state (as ``TendonNeckEnv``) and start the episode's sensors afresh: faults drawn anew."""
        super().set_sim_state(state)
        if self._tracker is not None:
            self._tracker.reset()
        self._frozen = {}
        if isinstance(self.sensor_faults, int):
            rng, n = self.np_random, self.sensor_faults
            self._faults = [
                SensorFault(int(s), str(rng.choice(list(self.fault_kinds))), int(rng.integers(self.task.max_episode_steps)))
                for s in rng.choice(N_SENSORS, size=n, replace=False)
            ]
        else:
            self._faults = list(self.sensor_faults)

    def _read_sensors(self) -> np.ndarray:
        """The 8 readings this step, with the faults whose onset has come."""
        lengths = self.data.ten_length.copy()
        for i, fault in enumerate(self._faults):
            if self._steps < fault.start:
                continue
            if fault.kind == "slack":
                lengths[fault.sensor] = 0.0
            elif fault.kind == "frozen":
                lengths[fault.sensor] = self._frozen.setdefault(i, float(lengths[fault.sensor]))
            else:
                lengths[fault.sensor] += self.np_random.normal(0.0, fault.noise_std)
        return lengths

    # --- observation ---------------------------------------------------------------------------------

    def _observe(self) -> tuple[Any, np.ndarray, np.ndarray]:
        lengths = self._read_sensors()
        if self._estimator is not None:
            if self.estimator_options.fault_tolerant:
                self._estimated = self._tracker(lengths)
            else:
                self._estimated = self._estimator.nominal.predict(lengths)[0]
            quat = euler_to_quaternion(self._estimated[3:6])
            pose = np.concatenate([self._estimated[0:3], quat * (1.0 if quat[0] >= 0 else -1.0)])
        else:
            pose = self._pose()
            self._estimated = np.concatenate([pose[0:3], _euler(pose[3:7])])
        proprioception = self.task.proprioception(np, lengths, self.data.ctrl)
        if self.thesis_observation:
            proprioception = np.concatenate([proprioception[0:4], proprioception[8:12]])
        return self._assemble(proprioception, pose)

    def _info(self, achieved: np.ndarray, desired: np.ndarray, continuity: float = 0.0) -> dict[str, Any]:
        info = super()._info(achieved, desired, continuity)
        true_goal, desired64 = self.task.goal(np, self._pose()), desired.astype(np.float64)
        distance, angle = self.task.errors(np, true_goal, desired64)
        failed = self._tracker.failed if self._tracker is not None else np.zeros(N_SENSORS, bool)
        return {
            **info,
            "true_position_error": float(distance),
            "true_orientation_error": float(angle),
            "true_is_success": bool(self.task.success(np, true_goal, desired64)),
            "estimated_pose_euler": self._estimated.copy(),
            "failed_sensors": np.flatnonzero(failed),
        }


class SensedNeckGoalEnv(SensedNeckEnv):
    """``SensedNeckEnv`` as a goal-conditioned env (Dict observations and ``compute_reward``)."""

    _goal_conditioned = True

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray | float:
        return self._reward(achieved_goal, desired_goal, info)

    compute_reward.__doc__ = TendonNeckEnv._reward.__doc__


def _euler(quat: np.ndarray) -> np.ndarray:
    return quaternion_to_euler(np.asarray(quat, dtype=np.float64))


def _thesis_space(goal_conditioned: bool) -> spaces.Space:
    goal = spaces.Box(-np.inf, np.inf, shape=(THESIS_GOAL_SIZE,), dtype=np.float32)
    if goal_conditioned:
        observation = spaces.Box(-np.inf, np.inf, shape=(8 + THESIS_GOAL_SIZE,), dtype=np.float32)
        return spaces.Dict({"observation": observation, "achieved_goal": goal, "desired_goal": goal})
    return spaces.Box(-np.inf, np.inf, shape=(8 + 2 * THESIS_GOAL_SIZE,), dtype=np.float32)


def make_tendon_neck(goal_conditioned: bool = False, **kwargs: Any) -> gym.Env:
    """
    Entry point of ``sbx_fast/TendonNeck-v0``: ``TendonNeckEnv`` / ``TendonNeckGoalEnv``, or with any of the
    sensing options (``pose_source``, ``thesis_observation``, ``estimator``, ``sensor_faults``,
    ``fault_kinds``) ``SensedNeckEnv`` / ``SensedNeckGoalEnv``.
    """
    if any(name in kwargs for name in SENSING_OPTIONS):
        return SensedNeckGoalEnv(**kwargs) if goal_conditioned else SensedNeckEnv(**kwargs)
    return make_plain_tendon_neck(goal_conditioned, **kwargs)
