"""The quadruped's tasks, observations and action mapping, written once for both of its forms.

Every function takes the array module ``xp`` (``numpy`` for the CPU MuJoCo env, ``jax.numpy`` for the MJX
env), so that the two forms compute their observations and rewards with the same code and can only
differ where their physics differ.

Observation (42 numbers, in ``JOINT_NAMES`` order for the per-joint blocks):

====================  ====  ============================================================
joint angles q          8   rad
joint velocities        8   rad/s
motor angles theta      8   rad (the servos' positions, part of the physics state)
spring torques          8   Nm, ``k (theta - q)``
accelerometer           3   in units of g, trunk frame (reads +1 on z at rest)
gyro                    3   rad/s, trunk frame
trunk orientation       4   unit quaternion (w, x, y, z), sign chosen so that w >= 0
====================  ====  ============================================================
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.envs.quadruped.model import QuadrupedConfig, make_xml
from sbx_fast.envs.randomization import Randomization
from sbx_fast.envs.robot_task import RobotTask, check_sim_to_real_options, split_env_kwargs

__all__ = ["QuadrupedTask", "OBS_SIZE", "ACTION_SIZE", "settled_stance"]

ACTION_SIZE = 8
OBS_SIZE = 42
GRAVITY = 9.81
TASKS = ("trot", "pronk")


@dataclass(frozen=True)
class QuadrupedTask(RobotTask):
    """
    Everything the quadruped env is made of, besides its physics engine: model, task and sim-to-real options.

    :param task: ``"trot"`` (reward: forward displacement of the trunk during the step, divided by the
        control period, i.e. the step's mean forward speed in m/s) or ``"pronk"`` (reward:
        ``w1 |v_z| - w2 (roll_rate^2 + yaw_rate^2) - w3 xy_drift^2``, drift measured from where the episode
        started)
    :param config: the robot's physical parameters
    :param episode_seconds: time limit of an episode (s); reaching it is a truncation
    :param min_trunk_height: the episode terminates (a fall) when the trunk's centre is lower (m)
    :param min_up: ... or when the z component of the trunk's up axis is lower (0: lying on its side)
    :param pronk_weights: ``(w1, w2, w3)`` of the pronk reward
    :param obs_noise_std: standard deviation of Gaussian noise added to every observation entry
    :param action_latency: number of control steps between an action and its effect (0: none)
    :param randomization: ranges of the factors on spring stiffness, masses and friction
    :param reset_noise_scale: half-width (rad) of the uniform perturbation of the standing pose at reset
    """

    task: str = "trot"
    config: QuadrupedConfig = QuadrupedConfig()
    episode_seconds: float = 5.0
    min_trunk_height: float = 0.07
    min_up: float = 0.0
    pronk_weights: tuple[float, float, float] = (1.0, 0.05, 10.0)
    obs_noise_std: float = 0.0
    action_latency: int = 0
    randomization: Randomization = Randomization()
    reset_noise_scale: float = 0.05

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"Unknown quadruped task {self.task!r}; choose one of {TASKS}")
        check_sim_to_real_options(self)
        if self.episode_seconds <= 0:
            raise ValueError(f"episode_seconds must be positive, got {self.episode_seconds}")

    @classmethod
    def from_kwargs(cls, task: str = "trot", config: QuadrupedConfig | None = None, **kwargs: Any) -> QuadrupedTask:
        """
        Build from an env constructor's keyword arguments: task options, and ``QuadrupedConfig`` fields
        (``spring_stiffness=3.1, extra_mass=1.4``) that override ``config``.
        """
        config, options = split_env_kwargs("quadruped", cls, config or QuadrupedConfig(), kwargs, ("task", "config"))
        if "pronk_weights" in options:
            options["pronk_weights"] = tuple(options["pronk_weights"])
        return cls(task=task, config=config, **options)

    @property
    def xml(self) -> str:
        return make_xml(self.config)

    # --- actions -------------------------------------------------------------------------------------

    def desired_motor_angles(self, xp: Any, action: Any) -> Any:
        """Map normalized actions in [-1, 1] to motor angles around the standing pose."""
        c = self.config
        return xp.asarray(c.stance) + xp.asarray(c.motor_half_range) * xp.clip(action, -1.0, 1.0)

    def motor_velocity_command(self, xp: Any, action: Any, motor_angles: Any) -> Any:
        """
        The motor velocities (the actuators' ``ctrl``) that reach the desired angles by the end of this
        control step, within the speed cap. MuJoCo clips ``ctrl`` to the cap as well.
        """
        c = self.config
        velocity = (self.desired_motor_angles(xp, action) - motor_angles) / c.control_dt
        return xp.clip(velocity, -c.motor_speed_limit, c.motor_speed_limit)

    # --- observations and rewards --------------------------------------------------------------------

    def observation(self, xp: Any, qpos: Any, qvel: Any, act: Any, sensordata: Any, stiffness: Any) -> Any:
        """The 42 observation entries (see the module docstring), before sensor noise."""
        q = qpos[7:15]
        quat = qpos[3:7]
        quat = quat * xp.where(quat[0] < 0, -1.0, 1.0)
        return xp.concatenate([q, qvel[6:14], act, stiffness * (act - q), sensordata[0:3] / GRAVITY, sensordata[3:6], quat])

    def resting_imu(self, xp: Any, qpos: Any, qvel: Any) -> Any:
        """
        What the IMU (accelerometer, gyro: ``sensordata``) reads at a reset state: the accelerometer
        measures gravity alone (the robot starts standing still), the gyro the trunk's angular velocity.

        Computing it here spares the reset a full forward pass of the physics (in MJX, a compilation
        about as long as the step's).
        """
        w, x, y, z = qpos[3], qpos[4], qpos[5], qpos[6]
        up_in_trunk = xp.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])
        return xp.concatenate([GRAVITY * up_in_trunk, qvel[3:6]])

    def reward(self, xp: Any, qpos_before: Any, qpos: Any, qvel: Any, origin: Any) -> tuple[Any, dict[str, Any]]:
        """The step's reward and its terms (``metrics``)."""
        dt = self.config.control_dt
        forward_velocity = (qpos[0] - qpos_before[0]) / dt
        if self.task == "trot":
            return forward_velocity, {"forward_velocity": forward_velocity}
        w1, w2, w3 = self.pronk_weights
        # trunk-frame angular velocity of the free joint: (roll, pitch, yaw) rates
        vertical = xp.abs(qvel[2])
        rotation = qvel[3] ** 2 + qvel[5] ** 2
        drift = (qpos[0] - origin[0]) ** 2 + (qpos[1] - origin[1]) ** 2
        reward = w1 * vertical - w2 * rotation - w3 * drift
        return reward, {"z_speed": vertical, "rotation_cost": w2 * rotation, "drift_cost": w3 * drift}

    def fallen(self, xp: Any, qpos: Any) -> Any:
        """True when the trunk is too low or tipped over (the episode terminates)."""
        x, y = qpos[4], qpos[5]
        up_z = 1.0 - 2.0 * (x * x + y * y)
        return (qpos[2] < self.min_trunk_height) | (up_z < self.min_up)


@functools.lru_cache(maxsize=16)
def settled_stance(config: QuadrupedConfig) -> tuple[np.ndarray, np.ndarray]:
    """
    The standing pose after the springs have taken the robot's weight, where episodes start.

    Simulated once per config on CPU MuJoCo (two seconds with the motors held at the stance) so that
    episodes do not begin with the robot dropping onto unloaded springs.

    :return: ``qpos`` (with the trunk moved back over the origin) and the motor angles ``act``
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string(make_xml(config))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_step(model, data, nstep=int(round(2.0 / model.opt.timestep)))
    qpos = data.qpos.copy()
    qpos[0:2] = 0.0
    return qpos, data.act.copy()
