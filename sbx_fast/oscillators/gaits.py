"""Phase shifts of the classic quadruped gaits, one per leg in ``LEG_NAMES`` order (fl, fr, hl, hr).

Legs with the same shift move together: a trot pairs the diagonals, a pronk moves all four at once
(thesis 6.2.4), a bound pairs the front and the hind legs, a pace the legs of each side.
"""

from __future__ import annotations

import math

__all__ = ["GAITS", "gait_phase_shifts"]

GAITS: dict[str, tuple[float, float, float, float]] = {
    "trot": (0.0, math.pi, math.pi, 0.0),
    "pronk": (0.0, 0.0, 0.0, 0.0),
    "bound": (0.0, 0.0, math.pi, math.pi),
    "pace": (0.0, math.pi, 0.0, math.pi),
}


def gait_phase_shifts(gait: str) -> tuple[float, float, float, float]:
    """
    :param gait: one of ``GAITS``
    :return: its four phase shifts (rad)
    """
    if gait not in GAITS:
        raise ValueError(f"Unknown gait {gait!r}; choose one of {sorted(GAITS)}")
    return GAITS[gait]
