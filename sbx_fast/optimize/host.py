"""CMA-ES as the thesis ran it on the robot (6.1.2, 6.2.5): Optuna's ``CmaEsSampler``, one trial per episode
of a gymnasium env: ask for parameters, run an episode, tell its objective. The trials live in an Optuna
study (in memory, or in ``storage``: SQLite, PostgreSQL, ...), so a run can be resumed and inspected.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from sbx_fast.optimize.objective import run_episode
from sbx_fast.optimize.result import OptimizationResult, check_action_shape, distributions, top_candidates
from sbx_fast.optimize.study import (
    check_run_options,
    check_start,
    objective_and_dt,
    open_study,
    record_reevaluation,
    trials_bar,
)
from sbx_fast.oscillators.base import Oscillator
from sbx_fast.oscillators.policy import OscillatorPolicy

__all__ = ["optimize_host", "make_sampler"]

# Episodes of the final re-evaluation are seeded apart from the trials'.
REEVALUATION_SEED = 1_000_000


def make_sampler(oscillator: Oscillator, seed: int = 0, start: str = "center", population_size: int | None = None) -> Any:
    """
    Optuna's CMA-ES sampler over the oscillator's search space.

    :param oscillator: gives the parameters and their bounds
    :param seed: the sampler's seed
    :param start: ``"center"`` (the search space's middle, Optuna's default: no prior) or ``"defaults"``
        (the hand-tuned parameters)
    :param population_size: CMA-ES's population (default: ``4 + 3 ln(n_params)``)
    """
    import optuna

    check_start(start)
    x0 = None
    if start == "defaults":
        x0 = dict(zip(oscillator.param_names, oscillator.defaults.tolist(), strict=True))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # x0 is deprecated in Optuna 4.9, still the way to start
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.CmaEsSampler(x0=x0, seed=seed, popsize=population_size)


def optimize_host(
    env: Any,
    oscillator: Oscillator,
    n_trials: int = 250,
    seed: int = 0,
    top_k: int = 5,
    n_final_episodes: int = 10,
    storage: str | None = None,
    study_name: str | None = None,
    start: str = "center",
    population_size: int | None = None,
    progress_bar: bool = False,
    callback: Callable[[int, float], None] | None = None,
) -> OptimizationResult:
    """
    Optimize an oscillator's parameters with one episode per trial.

    :param env: the gymnasium env (e.g. ``gym.make("sbx_fast/ElasticQuadruped-v0")``)
    :param oscillator: the oscillator, matching the env's actions
    :param n_trials: trials (episodes) to run; a resumed study counts its earlier ones toward the history
        but runs ``n_trials`` more
    :param seed: seed of the sampler; trial ``i``'s episode is reset with seed ``seed * 100_000 + i``
    :param top_k: best trials re-evaluated at the end
    :param n_final_episodes: episodes of each re-evaluation
    :param storage: Optuna storage URL (``sqlite:///optimize.db``); None keeps the study in memory
    :param study_name: the study's name in the storage (created, or resumed if it exists)
    :param start: where CMA-ES starts: ``"center"`` of the search space or the hand-tuned ``"defaults"``
    :param population_size: CMA-ES's population (default: Optuna's)
    :param progress_bar: show a tqdm progress bar
    :param callback: called as ``callback(trial_number, value)`` after each trial
    :return: the result; ``result.study`` is the Optuna study
    """
    import optuna

    check_run_options(n_trials, start)
    unwrapped = getattr(env, "unwrapped", env)
    check_action_shape(oscillator, env.action_space.shape, type(unwrapped).__name__)
    objective, dt = objective_and_dt(unwrapped)
    space = distributions(oscillator)
    study = open_study(storage, study_name, oscillator, objective, make_sampler(oscillator, seed, start, population_size))
    policy = OscillatorPolicy(oscillator, oscillator.defaults, dt)
    bar = trials_bar(n_trials, progress_bar)
    start_time = time.perf_counter()
    for _ in range(n_trials):
        trial = study.ask(space)
        policy.params = oscillator.check_params(trial.params)
        episode_return, _, _ = run_episode(env, policy, seed=seed * 100_000 + trial.number)
        value = float(objective(episode_return))
        study.tell(trial, value)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(value=f"{value:.3f}", best=f"{study.best_value:.3f}")
        if callback is not None:
            callback(trial.number, value)
    seconds = time.perf_counter() - start_time
    if bar is not None:
        bar.close()
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    params = np.array([oscillator.check_params(t.params) for t in done])
    values = np.array([t.value for t in done])

    def reevaluate(candidates: np.ndarray) -> np.ndarray:
        rows = []
        for row in candidates:
            policy.params = row
            returns = [run_episode(env, policy, REEVALUATION_SEED + e)[0] for e in range(n_final_episodes)]
            rows.append(objective(np.array(returns)))
        return np.array(rows)

    candidates = top_candidates(params, values, reevaluate, top_k)
    best = candidates[0]
    record_reevaluation(study, candidates)
    return OptimizationResult(oscillator, best.params, best.mean, values, candidates, objective, dt, seconds, study)
