"""Task-space oscillators for the elastic quadruped (thesis eq. 6.3, 6.4): one oscillator per leg drives its
foot along a closed curve around a nominal position under the hip,

    x_des,i = x_0 + dx_len cos(psi_i + phi_i)
    z_des,i = z_0 + dz sin(psi_i + phi_i),      dz = dz_clear in swing (sin > 0), dz_pen in stance,

and two-link inverse kinematics turns the feet's targets into joint, then motor, targets. The parameters
are eq. 6.4's alpha = (dx_len, dz_clear, dz_pen, omega_swing, omega_stance), shared by the four legs; the
gait's phase shifts are fixed (trot, pronk, ...) unless ``learn_phase_shifts`` adds them to the search.

Sign convention: the leg frame has ``x`` forward, and the phase turns the foot forward through the air and
backward along the ground, so a positive step length walks forward (eq. 6.3 with its ``x`` pointing back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sbx_fast.envs.quadruped.model import QuadrupedConfig
from sbx_fast.oscillators.base import Oscillator
from sbx_fast.oscillators.gaits import gait_phase_shifts
from sbx_fast.oscillators.kinematics import forward_kinematics, inverse_kinematics

__all__ = ["TaskSpaceOscillator", "ALPHA"]

ALPHA = ("dx_len", "dz_clear", "dz_pen", "omega_swing", "omega_stance")

# Search space of eq. 6.4's parameters (m, m, m, rad/s, rad/s): a step of up to +-6 cm around the hip,
# up to 5 cm of clearance and 3 cm of penetration (the leg is 16 cm long), cycles from 0.3 to 6 Hz.
ALPHA_BOUNDS = ((0.0, 0.06), (0.0, 0.05), (0.0, 0.03), (2.0, 40.0), (2.0, 40.0))

# Hand-tuned on ElasticQuadruped-v0 (trot) and ...Pronk-v0 (pronk), as a person would: a few minutes of
# trying values, within the motors' 4 rad/s cap (bench/locomotion.py trot measures them).
HAND_TUNED = {
    "trot": (0.03, 0.02, 0.01, 14.0, 14.0),
    "pronk": (0.0, 0.03, 0.02, 16.0, 16.0),
}


@dataclass(frozen=True)
class TaskSpaceOscillator(Oscillator):
    """
    Four foot oscillators (one per leg, ``LEG_NAMES`` order) with inverse kinematics to the quadruped's
    normalized motor targets.

    :param gait: the legs' phase shifts, one of ``sbx_fast.oscillators.GAITS`` (``"trot"``, ``"pronk"``,
        ``"bound"``, ``"pace"``); also picks the hand-tuned parameters (a trot's for gaits without their own)
    :param config: the robot, for its segment length, standing pose and motor ranges
    :param learn_phase_shifts: add the four phase shifts to the parameters (thesis 6.4.1); the gait's are
        then their defaults
    :param foot_x: forward offset of the feet's nominal position from the hips (m)
    :param foot_z: height of the feet's nominal position below the hips (m, negative); None: where the
        standing pose puts them
    :param hand_tuned: the default eq. 6.4 parameters, all five of ``ALPHA`` (None: ``HAND_TUNED`` for the gait)
    :param step_length: fix ``dx_len`` to this (m) and leave it out of the parameters (the thesis's pronk: 0,
        which ``OscillatorPolicy.for_env`` sets for the pronk task); None searches it
    """

    KIND = "task_space"

    gait: str = "trot"
    config: QuadrupedConfig = field(default_factory=QuadrupedConfig)
    learn_phase_shifts: bool = False
    foot_x: float = 0.0
    foot_z: float | None = None
    hand_tuned: tuple[float, ...] | None = None
    step_length: float | None = None

    def __post_init__(self) -> None:
        gait_phase_shifts(self.gait)
        if self.foot_z is not None and not -2 * self.config.segment_length < self.foot_z < 0:
            raise ValueError(
                f"foot_z must be below the hip and within the leg's reach (-{2 * self.config.segment_length} m, 0), "
                f"got {self.foot_z}"
            )
        if self.hand_tuned is not None and len(self.hand_tuned) != len(ALPHA):
            raise ValueError(f"hand_tuned must be the {len(ALPHA)} values of {ALPHA}, got {self.hand_tuned}")

    @property
    def n_oscillators(self) -> int:
        return 4

    @property
    def _n_alpha(self) -> int:
        return len(ALPHA) - (self.step_length is not None)

    @property
    def param_names(self) -> tuple[str, ...]:
        return ALPHA[-self._n_alpha :] + (tuple(f"phi_{i}" for i in range(4)) if self.learn_phase_shifts else ())

    @property
    def bounds(self) -> np.ndarray:
        rows = list(ALPHA_BOUNDS[-self._n_alpha :]) + ([(0.0, 2 * math.pi)] * 4 if self.learn_phase_shifts else [])
        return np.array(rows, dtype=np.float64)

    @property
    def defaults(self) -> np.ndarray:
        alpha = self.hand_tuned if self.hand_tuned is not None else HAND_TUNED.get(self.gait, HAND_TUNED["trot"])
        phases = list(gait_phase_shifts(self.gait)) if self.learn_phase_shifts else []
        return np.array(list(alpha)[-self._n_alpha :] + phases, dtype=np.float64)

    @property
    def nominal_foot(self) -> tuple[float, float]:
        """``(x_0, z_0)``: the feet's nominal position in their hip's frame (m)."""
        if self.foot_z is not None:
            return self.foot_x, self.foot_z
        c = self.config
        _, z = forward_kinematics(np, c.stance_hip, c.stance_knee, c.segment_length)
        return self.foot_x, float(z)

    def unpack(self, xp: Any, params: Any) -> dict[str, Any]:
        n = self._n_alpha
        phi = params[n : n + 4] if self.learn_phase_shifts else xp.asarray(gait_phase_shifts(self.gait))
        named = {name: params[i] for i, name in enumerate(ALPHA[-n:])}
        if self.step_length is not None:
            named["dx_len"] = self.step_length
        return {**named, "phi": phi}

    def foot_targets(self, xp: Any, params: Any, psi: Any) -> tuple[Any, Any]:
        """
        Eq. 6.3: the four feet's desired positions in their hips' frames.

        :param xp: ``numpy`` or ``jax.numpy``
        :param params: the parameter vector
        :param psi: the four legs' phases
        :return: ``(x, z)``, each of shape ``(4,)`` (m)
        """
        p = self.unpack(xp, params)
        theta = psi + p["phi"]
        s = xp.sin(theta)
        dz = xp.where(s > 0, p["dz_clear"], p["dz_pen"])
        x0, z0 = self.nominal_foot
        return x0 - p["dx_len"] * xp.cos(theta), z0 + dz * s

    def joint_targets(self, xp: Any, x: Any, z: Any) -> Any:
        """
        The eight joint angles (``JOINT_NAMES`` order) that put the feet at ``(x, z)``.

        :param xp: ``numpy`` or ``jax.numpy``
        :param x: forward foot positions of the four legs (m)
        :param z: vertical foot positions (m)
        """
        knee_sign = xp.asarray(np.sign(self.config.stance[1::2]))
        hip, knee = inverse_kinematics(xp, x, z, self.config.segment_length, knee_sign)
        return xp.stack([hip, knee], axis=-1).reshape(x.shape[:-1] + (8,))

    def motor_action(self, xp: Any, joints: Any) -> Any:
        """Joint targets (rad) as the env's normalized action (desired motor positions), clipped to [-1, 1]."""
        c = self.config
        return xp.clip((joints - xp.asarray(c.stance)) / xp.asarray(c.motor_half_range), -1.0, 1.0)

    def action(self, xp: Any, params: Any, psi: Any) -> Any:
        x, z = self.foot_targets(xp, params, psi)
        return self.motor_action(xp, self.joint_targets(xp, x, z))

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TaskSpaceOscillator:
        """Rebuild from ``to_dict``'s output."""
        values = {k: v for k, v in values.items() if k != "kind"}
        config = {k: tuple(v) if isinstance(v, list) else v for k, v in values.pop("config").items()}
        if values.get("hand_tuned") is not None:
            values["hand_tuned"] = tuple(values["hand_tuned"])
        return cls(config=QuadrupedConfig(**config), **values)
