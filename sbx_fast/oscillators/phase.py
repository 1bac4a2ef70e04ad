"""The phase dynamics that both kinds of oscillators share (thesis eq. 6.1):

    d psi_i / dt = omega_swing  if sin(psi_i + phi_i) > 0  (swing)
                   omega_stance otherwise                   (stance)

integrated with one explicit Euler step per control step, the rate chosen from the phase at the start of
the step. Phases are kept in [0, 2 pi) so that float32 keeps its precision over long episodes.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["in_swing", "phase_rate", "advance_phase"]

TWO_PI = 2.0 * math.pi


def in_swing(xp: Any, psi: Any, phi: Any) -> Any:
    """
    :param xp: ``numpy`` or ``jax.numpy``
    :param psi: the oscillators' phases (rad)
    :param phi: their phase shifts (rad), broadcast against ``psi``
    :return: True where the oscillator is in its swing half, ``sin(psi + phi) > 0``
    """
    return xp.sin(psi + phi) > 0


def phase_rate(xp: Any, psi: Any, phi: Any, omega_swing: Any, omega_stance: Any) -> Any:
    """
    :param xp: ``numpy`` or ``jax.numpy``
    :param psi: the oscillators' phases (rad)
    :param phi: their phase shifts (rad)
    :param omega_swing: phase rate during the swing half (rad/s)
    :param omega_stance: phase rate during the stance half (rad/s)
    :return: ``d psi / dt`` of each oscillator (rad/s)
    """
    return xp.where(in_swing(xp, psi, phi), omega_swing, omega_stance)


def advance_phase(xp: Any, psi: Any, phi: Any, omega_swing: Any, omega_stance: Any, dt: float) -> Any:
    """
    One control step of the phases.

    :param xp: ``numpy`` or ``jax.numpy``
    :param psi: the oscillators' phases (rad)
    :param phi: their phase shifts (rad)
    :param omega_swing: phase rate during the swing half (rad/s)
    :param omega_stance: phase rate during the stance half (rad/s)
    :param dt: the control period (s)
    :return: the phases ``dt`` later, in [0, 2 pi)
    """
    return xp.mod(psi + dt * phase_rate(xp, psi, phi, omega_swing, omega_stance), TWO_PI)
