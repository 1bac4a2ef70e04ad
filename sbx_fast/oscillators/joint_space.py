"""Joint-space oscillators (thesis eq. 6.1) and their ablations (eq. 6.2): one oscillator per actuator,

    a_des_i = a_i sin(psi_i + phi_i) + b_i,     d psi_i / dt = omega_swing if sin(psi_i + phi_i) > 0
                                                               else omega_stance,

with the two frequencies shared by all actuators. The variants of eq. 6.2 drop parts of it:

============  ==============================================  ===========================
variant       equation                                        parameters
============  ==============================================  ===========================
full          a_i sin(psi_i + phi_i) + b_i                    omega_swing, omega_stance, a, b, phi
no_swing      a_i sin(omega t + phi_i) + b_i                  omega, a, b, phi
no_phase      a_i sin(psi_i) + b_i                            omega_swing, omega_stance, a, b
neither       a_i sin(omega t) + b_i                          omega, a, b
============  ==============================================  ===========================

The output is the env's action directly (for the quadruped: desired motor positions, normalized), clipped
to the action bounds ``low``, ``high``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.oscillators.base import Oscillator
from sbx_fast.oscillators.gaits import gait_phase_shifts

__all__ = ["JointSpaceOscillator", "VARIANTS"]

VARIANTS = ("full", "no_swing", "no_phase", "neither")


@dataclass(frozen=True)
class JointSpaceOscillator(Oscillator):
    """
    One oscillator per action dimension, eq. 6.1 (``variant="full"``) or one of eq. 6.2's ablations.

    :param n_joints: number of actuators (the action's length)
    :param variant: ``"full"``, ``"no_swing"`` (one frequency), ``"no_phase"`` (no phase shifts) or
        ``"neither"``
    :param low: lower bound of the action (the amplitude's and offset's search space follow from it)
    :param high: upper bound of the action
    :param omega_range: search space of the frequencies (rad/s)
    :param hand_tuned: the default parameter vector (None: amplitude a quarter of the action range, no
        offset, 1 Hz, phase shifts spread over the circle)
    """

    KIND = "joint_space"

    n_joints: int
    variant: str = "full"
    low: float = -1.0
    high: float = 1.0
    omega_range: tuple[float, float] = (0.5, 40.0)
    hand_tuned: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if int(self.n_joints) != self.n_joints or self.n_joints < 1:
            raise ValueError(f"n_joints must be a positive integer, got {self.n_joints}")
        if self.variant not in VARIANTS:
            raise ValueError(f"Unknown joint-space oscillator variant {self.variant!r}; choose one of {VARIANTS}")
        if not self.low < self.high:
            raise ValueError(f"low must be below high, got low={self.low}, high={self.high}")
        if not 0 < self.omega_range[0] < self.omega_range[1]:
            raise ValueError(f"omega_range must be (low, high) with 0 < low < high, got {self.omega_range}")
        if self.hand_tuned is not None:
            self.check_params(self.hand_tuned)

    @classmethod
    def for_quadruped(cls, variant: str = "full", gait: str = "trot", config: Any = None) -> JointSpaceOscillator:
        """
        Eight oscillators for the elastic quadruped's actions (hip and knee of each leg, ``JOINT_NAMES``
        order), whose hand-tuned parameters are the first harmonic of the hand-tuned task-space gait's
        motor targets (so both start from the same gait; a variant without phase shifts keeps only the
        amplitudes and offsets).

        :param variant: one of ``VARIANTS``
        :param gait: the gait of the task-space oscillator whose motion is copied
        :param config: the robot (``QuadrupedConfig``; default: the nominal one)
        """
        from sbx_fast.oscillators.task_space import TaskSpaceOscillator

        task_space = TaskSpaceOscillator(gait=gait) if config is None else TaskSpaceOscillator(gait=gait, config=config)
        alpha = task_space.unpack(np, task_space.defaults)
        theta = np.linspace(0.0, 2 * math.pi, 256, endpoint=False)
        # the motor targets of each leg over one cycle of its own phase (phase shift removed)
        zero_shift = task_space.replace(gait="pronk", hand_tuned=tuple(task_space.defaults[:5]))
        y = np.stack([zero_shift.action(np, zero_shift.defaults, np.full(4, t)) for t in theta])  # (256, 8)
        b = y.mean(axis=0)
        s = 2 * (y * np.sin(theta)[:, None]).mean(axis=0)
        c = 2 * (y * np.cos(theta)[:, None]).mean(axis=0)
        legs = np.repeat(np.array(gait_phase_shifts(gait)), 2)
        phi = (np.arctan2(c, s) + legs) % (2 * math.pi)
        structure = cls(n_joints=8, variant=variant)
        omega = float(alpha["omega_swing"]), float(alpha["omega_stance"])
        named = dict(zip(("omega_swing", "omega_stance"), omega, strict=True)) if structure._two_rates else {}
        if not structure._two_rates:
            named["omega"] = 0.5 * (omega[0] + omega[1])
        for i in range(8):
            named[f"a_{i}"], named[f"b_{i}"] = float(np.hypot(s[i], c[i])), float(b[i])
            if structure._learns_phase:
                named[f"phi_{i}"] = float(phi[i])
        return cls(n_joints=8, variant=variant, hand_tuned=tuple(structure.check_params(named)))

    @property
    def _two_rates(self) -> bool:
        return self.variant in ("full", "no_phase")

    @property
    def _learns_phase(self) -> bool:
        return self.variant in ("full", "no_swing")

    @property
    def n_oscillators(self) -> int:
        return self.n_joints

    @property
    def param_names(self) -> tuple[str, ...]:
        n = self.n_joints
        names = ["omega_swing", "omega_stance"] if self._two_rates else ["omega"]
        names += [f"a_{i}" for i in range(n)] + [f"b_{i}" for i in range(n)]
        if self._learns_phase:
            names += [f"phi_{i}" for i in range(n)]
        return tuple(names)

    @property
    def bounds(self) -> np.ndarray:
        n, half = self.n_joints, 0.5 * (self.high - self.low)
        rows = [self.omega_range] * (2 if self._two_rates else 1)
        rows += [(0.0, half)] * n + [(self.low, self.high)] * n
        if self._learns_phase:
            rows += [(0.0, 2 * math.pi)] * n
        return np.array(rows, dtype=np.float64)

    @property
    def defaults(self) -> np.ndarray:
        if self.hand_tuned is not None:
            return np.array(self.hand_tuned, dtype=np.float64)
        n = self.n_joints
        omega = [2 * math.pi] * (2 if self._two_rates else 1)
        middle = 0.5 * (self.low + self.high)
        values = omega + [0.25 * (self.high - self.low)] * n + [middle] * n
        if self._learns_phase:
            values += list(np.arange(n) * 2 * math.pi / n)
        return np.array(values, dtype=np.float64)

    def unpack(self, xp: Any, params: Any) -> dict[str, Any]:
        n = self.n_joints
        start = 2 if self._two_rates else 1
        swing, stance = (params[0], params[1]) if self._two_rates else (params[0], params[0])
        return {
            "omega_swing": swing,
            "omega_stance": stance,
            "a": params[start : start + n],
            "b": params[start + n : start + 2 * n],
            "phi": params[start + 2 * n : start + 3 * n] if self._learns_phase else xp.zeros(n),
        }

    def action(self, xp: Any, params: Any, psi: Any) -> Any:
        p = self.unpack(xp, params)
        return xp.clip(p["a"] * xp.sin(psi + p["phi"]) + p["b"], self.low, self.high)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> JointSpaceOscillator:
        """Rebuild from ``to_dict``'s output."""
        values = {k: v for k, v in values.items() if k != "kind"}
        values["omega_range"] = tuple(values["omega_range"])
        if values.get("hand_tuned") is not None:
            values["hand_tuned"] = tuple(values["hand_tuned"])
        return cls(**values)
