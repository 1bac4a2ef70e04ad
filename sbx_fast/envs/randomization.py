"""Domain randomization shared by the robots' two forms (numpy only: the CPU envs must not need JAX)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["Randomization", "as_randomization"]


@dataclass(frozen=True)
class Randomization:
    """
    Ranges of the multiplicative factors drawn for each world (MJX) or each episode (CPU MuJoCo).

    Each range is ``(low, high)``; a factor is drawn uniformly in it. ``(1, 1)`` leaves the parameter as
    the model has it.

    :param stiffness: factor on the spring stiffnesses (the quadruped's series elastic springs, the
        neck's joint springs), one factor for all springs of a world
    :param mass: factor on each body's mass and inertia, drawn independently for every body
    :param friction: factor on the friction coefficients (the quadruped's floor contacts; the neck's
        tendon friction loss, which is zero unless the env is given some)
    """

    stiffness: tuple[float, float] = (1.0, 1.0)
    mass: tuple[float, float] = (1.0, 1.0)
    friction: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("stiffness", "mass", "friction"):
            low, high = getattr(self, name)
            if not 0 < low <= high:
                raise ValueError(f"Randomization.{name} must be a range (low, high) with 0 < low <= high, got {(low, high)}")

    @property
    def active(self) -> bool:
        return any(getattr(self, name) != (1.0, 1.0) for name in ("stiffness", "mass", "friction"))


def as_randomization(value: Randomization | Mapping[str, tuple[float, float]] | None) -> Randomization:
    """Accept a ``Randomization``, a dict of its fields (``{"mass": (0.8, 1.2)}``) or None (no randomization)."""
    if value is None:
        return Randomization()
    if isinstance(value, Randomization):
        return value
    if isinstance(value, Mapping):
        unknown = set(value) - {"stiffness", "mass", "friction"}
        if unknown:
            raise ValueError(f"Unknown randomization keys {sorted(unknown)}; use stiffness, mass and friction")
        return Randomization(**{k: tuple(v) for k, v in value.items()})
    raise TypeError(f"randomization must be a Randomization, a dict or None, got {type(value).__name__}")
