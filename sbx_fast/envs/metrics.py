"""Evaluation metrics of the elastic robots' tasks, measured by running a policy on the gymnasium env, and the
thesis's metrics of spring use (6.2.3): the spring-use ratio (eq. 6.6) and the energies along a trajectory.

A policy here is any callable from an observation to an action (``lambda obs: model.predict(obs,
deterministic=True)[0]``, or a random one). Each function runs whole episodes, seeded ``seed, seed + 1,
...``, so that two policies are compared on the same starts and targets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.common.continuity import continuity_cost

__all__ = [
    "QuadrupedEvaluation",
    "NeckEvaluation",
    "QuadrupedTrajectory",
    "evaluate_quadruped",
    "evaluate_neck",
    "continuity_cost",
    "spring_use_ratio",
    "spring_energy",
    "kinetic_energy",
    "gravitational_energy",
    "record_quadruped",
]

Policy = Callable[[Any], np.ndarray]


class _Evaluation:
    """What every evaluation offers besides its fields."""

    def as_dict(self) -> dict[str, float]:
        """:return: the fields by name."""
        return asdict(self)  # type: ignore[call-overload]


@dataclass(frozen=True)
class QuadrupedEvaluation(_Evaluation):
    """
    :param mean_speed: mean over episodes of the trunk's forward displacement divided by the episode's
        duration (m/s); an episode that ends in a fall counts with its duration up to the fall
    :param fall_fraction: fraction of episodes that ended in a fall (terminated, not truncated)
    :param mean_return: mean undiscounted return
    :param mean_seconds: mean episode duration (s)
    :param n_episodes: episodes run
    """

    mean_speed: float
    fall_fraction: float
    mean_return: float
    mean_seconds: float
    n_episodes: int


@dataclass(frozen=True)
class NeckEvaluation(_Evaluation):
    """
    :param success_rate: fraction of episodes that reached the target (10 mm and 5 degrees by default)
    :param mean_time_to_target: mean seconds to the target over the successful episodes (nan if none)
    :param continuity_cost: mean over episodes of ``continuity_cost`` of the episode's actions
    :param mean_return: mean undiscounted return
    :param n_episodes: episodes run
    """

    success_rate: float
    mean_time_to_target: float
    continuity_cost: float
    mean_return: float
    n_episodes: int


def _control_frequency(env: gym.Env) -> float:
    return float(env.unwrapped.task.config.control_frequency)


def evaluate_quadruped(env: gym.Env, policy: Policy, n_episodes: int = 5, seed: int = 100) -> QuadrupedEvaluation:
    """
    Run ``n_episodes`` of the quadruped (5 s each unless it falls) and measure its forward speed and falls.

    :param env: an ``ElasticQuadrupedEnv``, possibly wrapped (its ``info["x_position"]`` is read)
    :param policy: observation -> action
    :param n_episodes: number of episodes
    :param seed: seed of the first episode's reset
    """
    speeds, returns, seconds, falls = [], [], [], 0
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        x0, steps, total, done = float(env.unwrapped.data.qpos[0]), 0, 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            steps, total, done = steps + 1, total + float(reward), terminated or truncated
        falls += int(terminated)
        duration = steps / _control_frequency(env)
        speeds.append((info["x_position"] - x0) / duration)
        returns.append(total)
        seconds.append(duration)
    return QuadrupedEvaluation(
        mean_speed=float(np.mean(speeds)),
        fall_fraction=falls / n_episodes,
        mean_return=float(np.mean(returns)),
        mean_seconds=float(np.mean(seconds)),
        n_episodes=n_episodes,
    )


def evaluate_neck(env: gym.Env, policy: Policy, n_episodes: int = 50, seed: int = 100) -> NeckEvaluation:
    """
    Run ``n_episodes`` of the neck's reaching task and measure how often and how fast it reaches the target.

    :param env: a ``TendonNeckEnv`` (or its goal-conditioned form), possibly wrapped
    :param policy: observation -> action
    :param n_episodes: number of episodes
    :param seed: seed of the first episode's reset
    """
    space = env.action_space
    low, high = float(np.min(space.low)), float(np.max(space.high))
    successes, times, costs, returns = 0, [], [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, steps, total, actions = False, 0, 0.0, []
        while not done:
            action = np.asarray(policy(obs))
            actions.append(action)
            obs, reward, terminated, truncated, info = env.step(action)
            steps, total, done = steps + 1, total + float(reward), terminated or truncated
        if info["is_success"]:
            successes += 1
            times.append(steps / _control_frequency(env))
        cost = continuity_cost(np.array(actions), low, high)
        costs.append(0.0 if np.isnan(cost) else cost)  # a one-step episode has no pair: no wear
        returns.append(total)
    return NeckEvaluation(
        success_rate=successes / n_episodes,
        mean_time_to_target=float(np.mean(times)) if times else float("nan"),
        continuity_cost=float(np.mean(costs)),
        mean_return=float(np.mean(returns)),
        n_episodes=n_episodes,
    )


# --- spring use (thesis 6.2.3) -------------------------------------------------------------------------


def spring_use_ratio(joint_velocities: Any, motor_velocities: Any) -> np.ndarray:
    """
    Eq. 6.6 per joint: ``R_i = max_t |q_dot_i| / max_t |theta_dot_i|``, the peak joint speed over the peak
    motor speed along a trajectory. Above 1 the springs store energy and release it at the right moment
    (a rigid robot has exactly 1).

    :param joint_velocities: ``q_dot``, shape ``(T, n_joints)`` (rad/s)
    :param motor_velocities: ``theta_dot``, shape ``(T, n_joints)`` (rad/s)
    :return: ``R``, shape ``(n_joints,)`` (nan for a motor that never moved); ``np.nanmean`` of it is the
        thesis's mean R
    """
    joint = np.abs(np.asarray(joint_velocities, np.float64)).max(axis=0)
    motor = np.abs(np.asarray(motor_velocities, np.float64)).max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(motor > 0, joint / motor, np.nan)


def spring_energy(stiffness: Any, motor_angles: Any, joint_angles: Any) -> np.ndarray:
    """
    Potential energy stored in the series elastic springs, ``sum_i k_i (theta_i - q_i)^2 / 2`` (J).

    :param stiffness: ``k`` (Nm/rad), scalar or per joint
    :param motor_angles: ``theta``, shape ``(..., n_joints)``
    :param joint_angles: ``q``, same shape
    """
    deflection = np.asarray(motor_angles, np.float64) - np.asarray(joint_angles, np.float64)
    return 0.5 * (np.asarray(stiffness, np.float64) * deflection**2).sum(axis=-1)


def kinetic_energy(mass: float, com_velocity: Any) -> np.ndarray:
    """Translational kinetic energy of the centre of mass, ``M |v_com|^2 / 2`` (J); ``com_velocity``: ``(..., 3)``."""
    return 0.5 * mass * np.square(np.asarray(com_velocity, np.float64)).sum(axis=-1)


def gravitational_energy(mass: float, com_height: Any, gravity: float = 9.81) -> np.ndarray:
    """Gravitational potential energy ``M g z_com`` (J), zero at the floor."""
    return mass * gravity * np.asarray(com_height, np.float64)


@dataclass(frozen=True)
class QuadrupedTrajectory:
    """
    One episode of the quadruped, sampled at the control rate (after each step).

    :param time: seconds since the reset, shape ``(T,)``
    :param joint_angles: ``q`` (rad), ``(T, 8)``
    :param joint_velocities: ``q_dot`` (rad/s), ``(T, 8)``
    :param motor_angles: ``theta`` (rad), ``(T, 8)``
    :param motor_velocities: ``theta_dot`` (rad/s), the step's motor speed command, ``(T, 8)``
    :param actions: the policy's actions, ``(T, 8)``
    :param com_position: the robot's centre of mass (m), ``(T, 3)``
    :param com_velocity: its velocity (m/s), ``(T, 3)``
    :param spring: spring potential energy (J), ``(T,)``
    :param kinetic: translational kinetic energy of the centre of mass (J), ``(T,)``
    :param gravitational: gravitational potential energy (J), ``(T,)``
    :param fell: whether the episode ended in a fall
    """

    time: np.ndarray
    joint_angles: np.ndarray
    joint_velocities: np.ndarray
    motor_angles: np.ndarray
    motor_velocities: np.ndarray
    actions: np.ndarray
    com_position: np.ndarray
    com_velocity: np.ndarray
    spring: np.ndarray
    kinetic: np.ndarray
    gravitational: np.ndarray
    fell: bool

    @property
    def spring_use_ratio(self) -> np.ndarray:
        """Eq. 6.6 per joint over the trajectory."""
        return spring_use_ratio(self.joint_velocities, self.motor_velocities)

    @property
    def mean_spring_use_ratio(self) -> float:
        return float(np.nanmean(self.spring_use_ratio))

    @property
    def continuity_cost(self) -> float:
        """``continuity_cost`` of the actions (over [-1, 1])."""
        return continuity_cost(self.actions)


def record_quadruped(env: gym.Env, policy: Policy, seed: int = 100, max_steps: int | None = None) -> QuadrupedTrajectory:
    """
    Run one episode of the quadruped and record its joints, motors, centre of mass and energies.

    :param env: an ``ElasticQuadrupedEnv``, possibly wrapped
    :param policy: observation -> action (an ``OscillatorPolicy`` is reset first)
    :param seed: the reset's seed
    :param max_steps: stop after this many steps (default: at the episode's end)
    """
    import mujoco

    base = env.unwrapped
    model = base.model
    scratch = mujoco.MjData(model)  # the centre of mass is computed on a copy: the env's data stays untouched
    mass = float(model.body_mass.sum())
    if hasattr(policy, "reset"):
        policy.reset()
    obs, _ = env.reset(seed=seed)
    rows: dict[str, list] = {k: [] for k in ("q", "qd", "theta", "thetad", "action", "com", "comv")}
    done, terminated, steps = False, False, 0
    while not done and (max_steps is None or steps < max_steps):
        action = np.asarray(policy(obs), np.float64)
        obs, _, terminated, truncated, info = env.step(action)
        done, steps = terminated or truncated, steps + 1
        d = base.data
        scratch.qpos[:], scratch.qvel[:], scratch.act[:] = d.qpos, d.qvel, d.act
        mujoco.mj_forward(model, scratch)
        mujoco.mj_subtreeVel(model, scratch)
        for key, value in (("q", d.qpos[7:15]), ("qd", d.qvel[6:14]), ("theta", d.act), ("thetad", info["motor_velocity"])):
            rows[key].append(np.array(value))
        rows["action"].append(np.clip(action, -1.0, 1.0))
        rows["com"].append(scratch.subtree_com[1].copy())  # body 1, the trunk, is the robot's root
        rows["comv"].append(scratch.subtree_linvel[1].copy())
    arrays = {k: np.array(v) for k, v in rows.items()}
    stiffness = model.actuator_gainprm[:, 0].copy()
    return QuadrupedTrajectory(
        time=np.arange(1, steps + 1) / _control_frequency(env),
        joint_angles=arrays["q"],
        joint_velocities=arrays["qd"],
        motor_angles=arrays["theta"],
        motor_velocities=arrays["thetad"],
        actions=arrays["action"],
        com_position=arrays["com"],
        com_velocity=arrays["comv"],
        spring=spring_energy(stiffness, arrays["theta"], arrays["q"]),
        kinetic=kinetic_energy(mass, arrays["comv"]),
        gravitational=gravitational_energy(mass, arrays["com"][:, 2], -float(model.opt.gravity[2])),
        fell=bool(terminated),
    )
