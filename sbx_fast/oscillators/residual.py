"""Oscillators + RL (thesis eq. 6.5): the agent adds offsets to each foot's target in Cartesian space, then the
inverse kinematics turns the corrected targets into motor targets,

    x_des,i = x_osc,i(psi_i) + pi_x,i(s_t),     z_des,i = z_osc,i(psi_i) + pi_z,i(s_t),

built on the generic ``sbx_fast.envs.residual.ResidualAction`` wrapper: ``TaskSpaceBase`` is its base controller
(the oscillators, one phase step per env step) and its ``compose`` (feet + offsets -> IK -> motor action). The
observation gets the oscillators' motor targets appended (the wrapper's ``base_action``), which is their
desired foot positions through the inverse kinematics (thesis 6.2.4 appends the foot positions themselves).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sbx_fast.oscillators.policy import OscillatorPolicy
from sbx_fast.oscillators.task_space import TaskSpaceOscillator

__all__ = ["TaskSpaceBase", "oscillators_plus_rl"]


class TaskSpaceBase:
    """
    Task-space oscillators as a ``ResidualAction`` base controller whose ``compose`` adds foot offsets.

    :param policy: an ``OscillatorPolicy`` of a ``TaskSpaceOscillator`` (its parameters and control period)
    :param offset_scale: ``(x, z)``: the agent's action +-1 moves a foot's target this far (m)
    """

    def __init__(self, policy: OscillatorPolicy, offset_scale: tuple[float, float] = (0.02, 0.02)):
        if not isinstance(policy.oscillator, TaskSpaceOscillator):
            raise TypeError(f"foot offsets need task-space oscillators, got {type(policy.oscillator).__name__}")
        if len(offset_scale) != 2 or min(offset_scale) < 0:
            raise ValueError(f"offset_scale must be two non-negative distances (x, z) in metres, got {offset_scale}")
        self.policy = policy
        self.offset_scale = np.asarray(offset_scale, dtype=np.float64)
        self.phase = policy.oscillator.initial_phase(np)
        self.feet = self._feet()

    def _feet(self) -> tuple[np.ndarray, np.ndarray]:
        return self.policy.oscillator.foot_targets(np, self.policy.params, self.phase)

    def reset(self, observation: Any, env: Any) -> None:
        """Start the phases over (``ResidualAction`` calls it at every episode start)."""
        self.phase = self.policy.oscillator.initial_phase(np)

    def __call__(self, observation: Any, env: Any) -> np.ndarray:
        """The oscillators' motor action now; their phases step on and the foot targets are kept for ``compose``."""
        o = self.policy.oscillator
        self.feet = self._feet()
        action = o.motor_action(np, o.joint_targets(np, *self.feet))
        self.phase = o.advance(np, self.policy.params, self.phase, self.policy.dt)
        return action

    def compose(self, base_action: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """
        Eq. 6.5: the feet's targets plus the agent's offsets, through the inverse kinematics.

        :param base_action: the oscillators' motor action (unused: the foot targets behind it are kept)
        :param delta: the agent's action, ``(x, z)`` per leg in ``LEG_NAMES`` order, in [-1, 1]
        :return: the motor action, in [-1, 1]
        """
        o = self.policy.oscillator
        delta = np.clip(np.asarray(delta, dtype=np.float64).reshape(4, 2), -1.0, 1.0) * self.offset_scale
        x, z = self.feet
        return o.motor_action(np, o.joint_targets(np, x + delta[:, 0], z + delta[:, 1]))


def oscillators_plus_rl(
    env: Any, policy: OscillatorPolicy | None = None, offset_scale: tuple[float, float] = (0.02, 0.02)
) -> Any:
    """
    The quadruped env wrapped for an agent that corrects the oscillators (any algorithm, any driver that takes
    a gymnasium env).

    :param env: an ``ElasticQuadrupedEnv`` (possibly wrapped)
    :param policy: the oscillators (default: the hand-tuned task-space ones for the env's task)
    :param offset_scale: ``(x, z)``: the agent's action +-1 moves a foot this far (m)
    :return: a ``ResidualAction`` env: actions are 8 foot offsets, observations 42 + 8 numbers
    """
    from sbx_fast.envs.residual import ResidualAction

    base = TaskSpaceBase(policy if policy is not None else OscillatorPolicy.for_env(env), offset_scale)
    return ResidualAction(env, base, compose=base.compose)
