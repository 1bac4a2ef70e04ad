"""The neck's reaching task, written once for both of its forms (``xp`` is ``numpy`` or ``jax.numpy``).

Pose of the platform: position ``p`` (m) and orientation quaternion ``q`` (w, x, y, z). The targets are
poses the neck actually reaches: each is the equilibrium under four tensions drawn uniformly in
[min_force, max_force], computed once (per physical config) on CPU MuJoCo by ``reachable_poses``, so every
target is reachable by construction. The start of an episode is another such equilibrium, drawn
independently of the target (only never the same entry), so an episode starts at rest. With the default
neck a random policy reaches the target in about 5% of the episodes (``examples/train_neck.py`` prints it).

Observation (26 numbers; the goal-conditioned form splits it into ``observation`` (19),
``achieved_goal`` (7) and ``desired_goal`` (7)):

===========================  ====  ===================================================================
actuated tendon lengths        4   cm, relative to the neutral pose (all tensions at mid-range)
sensor tendon lengths          4   cm, relative to the neutral pose
tendon tensions                4   (f - mid) / half-range, in [-1, 1]
platform position              3   cm, relative to the neutral pose
platform orientation           4   unit quaternion, sign chosen so that w >= 0
target position                3   cm, relative to the neutral pose
target orientation             4   unit quaternion, w >= 0
===========================  ====  ===================================================================

Reward: ``-angle(q, q_target) - position_weight * |p - p_target| - continuity_weight * mean(((a_t -
a_{t-1}) / 2)^2)``, where the angle is the geodesic distance between orientations (rad) and positions
are in m. Success (the episode terminates): within ``success_distance`` and ``success_angle``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.envs.neck.model import NeckConfig, make_xml
from sbx_fast.envs.randomization import Randomization
from sbx_fast.envs.robot_task import RobotTask, check_sim_to_real_options, split_env_kwargs

__all__ = ["NeckTask", "ReachablePoses", "reachable_poses", "OBS_SIZE", "ACTION_SIZE", "GOAL_SIZE"]

ACTION_SIZE = 4
OBS_SIZE = 26
GOAL_SIZE = 7
CM = 100.0


@dataclass(frozen=True)
class ReachablePoses:
    """
    Equilibria of the neck under random tensions: the targets and the starts of episodes.

    :param forces: (n, 4) tensions (N)
    :param qpos: (n, nq) joint positions at equilibrium
    :param pose: (n, 7) platform position (m) and quaternion (w >= 0)
    :param tendon_length: (n, 8) lengths of the four actuated and four sensor tendons (m)
    :param neutral_pose: (7,) the pose with every tension at mid-range
    :param neutral_length: (8,) the tendon lengths with every tension at mid-range
    """

    forces: np.ndarray
    qpos: np.ndarray
    pose: np.ndarray
    tendon_length: np.ndarray
    neutral_pose: np.ndarray
    neutral_length: np.ndarray


@dataclass(frozen=True)
class NeckTask(RobotTask):
    """
    Everything the neck env is made of, besides its physics engine.

    :param config: the neck's physical parameters
    :param episode_seconds: time limit of an episode (s); reaching it is a truncation
    :param max_force_change: the largest change of a tension in one control step (N); action +-1 maps to it
    :param position_weight: weight of the position error (per m) against the orientation error (per rad)
    :param continuity_weight: weight of the continuity cost on consecutive actions
    :param success_distance: position tolerance of a success (m)
    :param success_angle: orientation tolerance of a success (rad)
    :param n_targets: number of reachable poses to draw targets and starts from
    :param obs_noise_std: standard deviation of Gaussian noise added to every observed entry (not to the
        target, which is known exactly)
    :param action_latency: number of control steps between an action and its effect (0: none)
    :param randomization: ranges of the factors on joint stiffness, masses and tendon friction
    :param goal_conditioned: observe a Dict (observation, achieved_goal, desired_goal), for hindsight
        relabelling, instead of one vector
    """

    config: NeckConfig = NeckConfig()
    episode_seconds: float = 5.0
    max_force_change: float = 5.0
    position_weight: float = 10.0
    continuity_weight: float = 0.05
    success_distance: float = 0.010
    success_angle: float = float(np.deg2rad(5.0))
    n_targets: int = 512
    obs_noise_std: float = 0.0
    action_latency: int = 0
    randomization: Randomization = Randomization()
    goal_conditioned: bool = False

    def __post_init__(self) -> None:
        check_sim_to_real_options(self)
        if self.n_targets < 2:
            raise ValueError(f"n_targets must be at least 2, got {self.n_targets}")
        if self.max_force_change <= 0:
            raise ValueError(f"max_force_change must be positive, got {self.max_force_change}")

    @classmethod
    def from_kwargs(cls, config: NeckConfig | None = None, **kwargs: Any) -> NeckTask:
        """Build from an env constructor's keyword arguments: task options and ``NeckConfig`` overrides."""
        config, options = split_env_kwargs("neck", cls, config or NeckConfig(), kwargs)
        return cls(config=config, **options)

    @property
    def xml(self) -> str:
        return make_xml(self.config)

    @property
    def poses(self) -> ReachablePoses:
        return reachable_poses(self.config, self.n_targets)

    # --- actions -------------------------------------------------------------------------------------

    def next_forces(self, xp: Any, forces: Any, action: Any) -> Any:
        """Change the tensions by at most ``max_force_change`` and keep them within [min_force, max_force]."""
        c = self.config
        return xp.clip(forces + self.max_force_change * xp.clip(action, -1.0, 1.0), c.min_force, c.max_force)

    # --- observations and rewards --------------------------------------------------------------------

    def goal(self, xp: Any, pose: Any) -> Any:
        """A pose as the 7 goal entries: position in cm relative to neutral, quaternion with w >= 0."""
        neutral = self.poses.neutral_pose
        quat = pose[3:7] * xp.where(pose[3] < 0, -1.0, 1.0)
        return xp.concatenate([CM * (pose[0:3] - xp.asarray(neutral[0:3])), quat])

    def proprioception(self, xp: Any, tendon_length: Any, forces: Any) -> Any:
        """Tendon lengths (cm, relative to neutral) and normalized tensions."""
        c = self.config
        mid, half = 0.5 * (c.max_force + c.min_force), 0.5 * (c.max_force - c.min_force)
        lengths = CM * (tendon_length - xp.asarray(self.poses.neutral_length))
        return xp.concatenate([lengths, (forces - mid) / half])

    def observation(self, xp: Any, proprioception: Any, achieved_goal: Any, desired_goal: Any) -> Any:
        """
        The observation the policy sees, from its parts (already noisy and in the observation's dtype).

        :param xp: ``numpy`` or ``jax.numpy``
        :param proprioception: the tendon lengths and tensions (``proprioception``)
        :param achieved_goal: the measured pose as a goal
        :param desired_goal: the target as a goal
        :return: a Dict (``observation``: proprioception and achieved goal; ``achieved_goal``; ``desired_goal``)
            when ``goal_conditioned``, else the three concatenated
        """
        if self.goal_conditioned:
            return {
                "observation": xp.concatenate([proprioception, achieved_goal]),
                "achieved_goal": achieved_goal,
                "desired_goal": desired_goal,
            }
        return xp.concatenate([proprioception, achieved_goal, desired_goal])

    def errors(self, xp: Any, achieved_goal: Any, desired_goal: Any) -> tuple[Any, Any]:
        """
        Position error (m) and geodesic orientation error (rad) between goals (batched over leading axes).
        """
        distance = xp.linalg.norm(achieved_goal[..., 0:3] - desired_goal[..., 0:3], axis=-1) / CM
        dot = xp.abs(xp.sum(achieved_goal[..., 3:7] * desired_goal[..., 3:7], axis=-1))
        norms = xp.linalg.norm(achieved_goal[..., 3:7], axis=-1) * xp.linalg.norm(desired_goal[..., 3:7], axis=-1)
        angle = 2.0 * xp.arccos(xp.clip(dot / norms, 0.0, 1.0))
        return distance, angle

    def goal_reward(self, xp: Any, achieved_goal: Any, desired_goal: Any) -> Any:
        """The goal part of the reward: ``-angle - position_weight * distance``."""
        distance, angle = self.errors(xp, achieved_goal, desired_goal)
        return -angle - self.position_weight * distance

    def continuity_cost(self, xp: Any, action: Any, previous_action: Any) -> Any:
        """``continuity_weight * mean(((a_t - a_{t-1}) / (a_max - a_min))^2)``, actions in [-1, 1]."""
        return self.continuity_weight * xp.mean(((action - previous_action) / 2.0) ** 2)

    def success(self, xp: Any, achieved_goal: Any, desired_goal: Any) -> Any:
        distance, angle = self.errors(xp, achieved_goal, desired_goal)
        return (distance < self.success_distance) & (angle < self.success_angle)


def platform_pose_euler(pose: np.ndarray) -> np.ndarray:
    """
    A pose (x, y, z, quaternion) as (x, y, z, theta_x, theta_y, theta_z): extrinsic x-y-z Euler angles in
    radians, for reports only (the env observes and rewards quaternions).
    """
    w, x, y, z = pose[3:7]
    theta_x = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta_y = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    theta_z = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([*pose[0:3], theta_x, theta_y, theta_z])


@functools.lru_cache(maxsize=8)
def reachable_poses(config: NeckConfig, n: int = 512, seed: int = 0, settle_seconds: float = 1.0) -> ReachablePoses:
    """
    Equilibria of the neck under ``n`` random tension vectors (uniform in [min_force, max_force]^4).

    Each is simulated from the neutral state for ``settle_seconds`` on CPU MuJoCo (the neck settles within
    a few control steps); the same table, fixed by ``seed``, serves both forms of the env.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string(make_xml(config))
    data = mujoco.MjData(model)
    platform = model.body("platform").id
    n_steps = int(round(settle_seconds / model.opt.timestep))

    def settle(forces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        mujoco.mj_resetData(model, data)
        data.ctrl[:] = forces
        mujoco.mj_step(model, data, nstep=n_steps)
        mujoco.mj_forward(model, data)
        quat = data.xquat[platform] * (1.0 if data.xquat[platform][0] >= 0 else -1.0)
        return data.qpos.copy(), np.concatenate([data.xpos[platform], quat]), data.ten_length.copy()

    rng = np.random.default_rng(seed)
    forces = rng.uniform(config.min_force, config.max_force, size=(n, ACTION_SIZE))
    qpos, pose, length = zip(*(settle(f) for f in forces), strict=True)
    _, neutral_pose, neutral_length = settle(np.full(ACTION_SIZE, 0.5 * (config.min_force + config.max_force)))
    return ReachablePoses(
        forces=forces,
        qpos=np.array(qpos),
        pose=np.array(pose),
        tendon_length=np.array(length),
        neutral_pose=neutral_pose,
        neutral_length=neutral_length,
    )
