"""Planar kinematics of the quadruped's two-segment legs (hip and knee bending about the lateral axis).

Frame of a leg: origin at its hip, ``x`` forward, ``z`` up; joint angles are rotations about ``+y``
(MuJoCo's convention in ``sbx_fast.envs.quadruped.model``), so a positive hip angle swings the thigh
backward. With both segments of length ``L``, the foot is at::

    x = -L (sin h + sin(h + k)) = -2 L cos(k / 2) sin(h + k / 2)
    z = -L (cos h + cos(h + k)) = -2 L cos(k / 2) cos(h + k / 2)

so the inverse is closed-form: ``|k| = 2 arccos(r / 2L)`` with ``r`` the hip-foot distance, and
``h = atan2(-x, -z) - k / 2``. The knee's sign picks the branch: the front knees bend backward (``k < 0``),
the hind knees forward (``k > 0``), as the model's standing pose has them.
"""

from __future__ import annotations

from typing import Any

__all__ = ["forward_kinematics", "inverse_kinematics"]

# Keep the leg off full extension (singular, unreachable beyond) and off full folding.
_REACH = (0.05, 0.999)


def forward_kinematics(xp: Any, hip: Any, knee: Any, length: float) -> tuple[Any, Any]:
    """
    Foot position in the hip's frame.

    :param xp: ``numpy`` or ``jax.numpy``
    :param hip: hip angle(s) (rad)
    :param knee: knee angle(s) (rad), relative to the thigh
    :param length: length of each of the two segments (m)
    :return: ``(x, z)`` of the foot (m), ``x`` forward and ``z`` up
    """
    x = -length * (xp.sin(hip) + xp.sin(hip + knee))
    z = -length * (xp.cos(hip) + xp.cos(hip + knee))
    return x, z


def inverse_kinematics(xp: Any, x: Any, z: Any, length: float, knee_sign: Any) -> tuple[Any, Any]:
    """
    Joint angles that put the foot at ``(x, z)`` in the hip's frame.

    A target out of reach is pulled onto the reachable annulus along the hip-foot line (the leg stretches
    to 99.9% of its length, or folds to 5%), so the result is always finite.

    :param xp: ``numpy`` or ``jax.numpy``
    :param x: forward foot position(s) (m)
    :param z: vertical foot position(s) (m), negative below the hip
    :param length: length of each of the two segments (m)
    :param knee_sign: -1 for a knee that bends backward (front legs), +1 forward (hind legs); broadcasts
    :return: ``(hip, knee)`` angles (rad)
    """
    r = xp.sqrt(x * x + z * z)
    ratio = xp.clip(r / (2.0 * length), *_REACH)
    knee = knee_sign * 2.0 * xp.arccos(ratio)
    hip = xp.arctan2(-x, -z) - 0.5 * knee
    return hip, knee
