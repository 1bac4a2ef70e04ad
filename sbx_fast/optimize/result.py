"""What both optimizer forms share: the search space in Optuna's terms, the final re-evaluation of the best
candidates, and the result."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sbx_fast.optimize.objective import Objective
from sbx_fast.oscillators.base import Oscillator
from sbx_fast.oscillators.policy import OscillatorPolicy

__all__ = [
    "Candidate",
    "OptimizationResult",
    "check_action_shape",
    "distributions",
    "top_candidates",
    "normalize",
    "denormalize",
]


@dataclass(frozen=True)
class Candidate:
    """
    One of the best candidates, re-evaluated at the end.

    :param params: its parameter vector
    :param trial_value: the objective of the trial that found it (one trial's episodes)
    :param values: the objective of each re-evaluation episode
    :param trial: the trial's number in the study
    """

    params: np.ndarray
    trial_value: float
    values: np.ndarray
    trial: int

    @property
    def mean(self) -> float:
        return float(np.mean(self.values))

    @property
    def std(self) -> float:
        return float(np.std(self.values))


@dataclass
class OptimizationResult:
    """
    :param oscillator: the oscillator whose parameters were searched
    :param best_params: the candidate with the best mean over the re-evaluation episodes
    :param best_value: that mean
    :param values: the objective of every trial, in order (the optimization history)
    :param candidates: the re-evaluated candidates, best first
    :param objective: what the values mean
    :param dt: the control period of the env (s), for ``policy()``
    :param seconds: wall time of the trials (s), compilation included
    :param compile_seconds: of which the batched form's first call spent compiling (estimated as its excess over
        the mean of the later calls; 0 for the host form)
    :param study: the Optuna study that holds the trials (None when none was made)
    """

    oscillator: Oscillator
    best_params: np.ndarray
    best_value: float
    values: np.ndarray
    candidates: list[Candidate]
    objective: Objective
    dt: float
    seconds: float
    study: Any = field(default=None, repr=False)
    compile_seconds: float = 0.0

    @property
    def trials_per_second(self) -> float:
        return len(self.values) / self.seconds if self.seconds > 0 else float("nan")

    def policy(self) -> OscillatorPolicy:
        """The best candidate as a policy."""
        return OscillatorPolicy(self.oscillator, self.best_params, self.dt)

    def best_params_dict(self) -> dict[str, float]:
        return dict(zip(self.oscillator.param_names, self.best_params.tolist(), strict=True))


def check_action_shape(oscillator: Oscillator, shape: tuple[int, ...], env_name: str) -> None:
    """
    :raises ValueError: when the oscillator's actions do not fit an env's action shape
    """
    produced = np.shape(oscillator.action(np, oscillator.defaults, oscillator.initial_phase(np)))
    if tuple(produced) != tuple(shape):
        raise ValueError(
            f"{type(oscillator).__name__} produces actions of shape {produced}, {env_name} takes {tuple(shape)}: "
            "build the oscillator for this env (OscillatorPolicy.for_env, or n_joints=the action's length)"
        )


def distributions(oscillator: Oscillator) -> dict[str, Any]:
    """The oscillator's search space as Optuna distributions (one ``FloatDistribution`` per parameter)."""
    import optuna

    return {
        name: optuna.distributions.FloatDistribution(float(low), float(high))
        for name, (low, high) in zip(oscillator.param_names, oscillator.bounds, strict=True)
    }


def normalize(oscillator: Oscillator, params: np.ndarray) -> np.ndarray:
    """Parameters mapped to [0, 1] over their bounds (the space CMA-ES searches, as Optuna's sampler does)."""
    low, high = oscillator.bounds.T
    return (np.asarray(params) - low) / (high - low)


def denormalize(oscillator: Oscillator, unit: np.ndarray) -> np.ndarray:
    """The inverse of ``normalize``."""
    low, high = oscillator.bounds.T
    return low + np.asarray(unit) * (high - low)


def top_candidates(
    params: np.ndarray,
    values: np.ndarray,
    evaluate: Callable[[np.ndarray], np.ndarray],
    top_k: int = 5,
) -> list[Candidate]:
    """
    Re-evaluate the ``top_k`` best trials (thesis 6.2.4: filtering out the evaluation noise).

    :param params: every trial's parameters, shape ``(n_trials, n_params)``
    :param values: their objective values
    :param evaluate: ``evaluate(candidates of shape (k, n_params)) -> (k, n_episodes)`` values
    :param top_k: how many to re-evaluate
    :return: the candidates, best mean first
    """
    order = np.argsort(-np.asarray(values), kind="stable")[: max(1, top_k)]
    scores = np.asarray(evaluate(np.asarray(params)[order]))
    found = [Candidate(np.asarray(params)[i], float(values[i]), scores[j], int(i)) for j, i in enumerate(order)]
    return sorted(found, key=lambda c: -c.mean)
