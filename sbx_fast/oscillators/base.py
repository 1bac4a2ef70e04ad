"""What every oscillator shares: a flat parameter vector with names, bounds and hand-tuned defaults (what a
black-box optimizer searches), the phase state, and a description that saves to JSON.

An oscillator is a frozen dataclass of its *structure* (how many oscillators, which variant, the robot's
geometry); its *parameters* are a separate flat vector, so that a population of candidates is a matrix
and ``jax.vmap`` evaluates it row by row.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from sbx_fast.oscillators.phase import advance_phase

__all__ = ["Oscillator"]


class Oscillator:
    """
    Base of ``JointSpaceOscillator`` and ``TaskSpaceOscillator``. A subclass defines ``param_names``,
    ``bounds``, ``defaults``, ``n_oscillators``, ``unpack`` and ``action``.
    """

    #: the name ``save`` writes and ``load`` dispatches on
    KIND = ""

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the parameter vector's entries."""
        raise NotImplementedError

    @property
    def bounds(self) -> np.ndarray:
        """Search space of each parameter, shape ``(n_params, 2)`` (low, high)."""
        raise NotImplementedError

    @property
    def defaults(self) -> np.ndarray:
        """Hand-tuned parameters, shape ``(n_params,)``."""
        raise NotImplementedError

    @property
    def n_oscillators(self) -> int:
        """Number of phases ``psi`` the oscillator carries."""
        raise NotImplementedError

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    def unpack(self, xp: Any, params: Any) -> dict[str, Any]:
        """
        The named quantities of a parameter vector; always has ``phi`` (one per oscillator),
        ``omega_swing`` and ``omega_stance`` (what the phase dynamics need).
        """
        raise NotImplementedError

    def action(self, xp: Any, params: Any, psi: Any) -> Any:
        """
        :param xp: ``numpy`` or ``jax.numpy``
        :param params: the parameter vector
        :param psi: the phases, shape ``(n_oscillators,)``
        :return: the env action at these phases
        """
        raise NotImplementedError

    def initial_phase(self, xp: Any = np) -> Any:
        """The phases at an episode's start: all zero (the phase shifts set where each oscillator starts)."""
        return xp.zeros(self.n_oscillators)

    def advance(self, xp: Any, params: Any, psi: Any, dt: float) -> Any:
        """The phases one control step of ``dt`` seconds later (eq. 6.1's rate switching)."""
        p = self.unpack(xp, params)
        return advance_phase(xp, psi, p["phi"], p["omega_swing"], p["omega_stance"], dt)

    def check_params(self, params: Any) -> np.ndarray:
        """
        :param params: a parameter vector, or a dict from parameter names to values (all of them)
        :return: the vector as float64 numpy
        :raises ValueError: on a wrong length, unknown or missing names, or a non-finite value
        """
        if isinstance(params, dict):
            unknown = set(params) - set(self.param_names)
            missing = [n for n in self.param_names if n not in params]
            if unknown or missing:
                raise ValueError(
                    f"{type(self).__name__} parameters: unknown {sorted(unknown)}, missing {missing}; "
                    f"the names are {list(self.param_names)}"
                )
            params = [params[n] for n in self.param_names]
        vector = np.asarray(params, dtype=np.float64)
        if vector.shape != (self.n_params,):
            raise ValueError(
                f"{type(self).__name__} takes {self.n_params} parameters ({', '.join(self.param_names)}), "
                f"got an array of shape {vector.shape}"
            )
        if not np.isfinite(vector).all():
            raise ValueError(f"{type(self).__name__} parameters must be finite, got {vector}")
        return vector

    def to_dict(self) -> dict[str, Any]:
        """The structure as JSON-ready values (``from_dict`` rebuilds it)."""
        return {"kind": self.KIND, **_jsonable(dataclasses.asdict(self))}

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
