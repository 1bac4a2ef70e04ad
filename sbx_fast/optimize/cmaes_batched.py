"""CMA-ES over a whole population per compiled call: the ``cmaes`` package asks for a generation, one jitted
call evaluates it on the MJX env (``batched.make_batch_evaluator``), and ``cmaes`` is told the values.

Why ``cmaes`` driving a jitted evaluation rather than a JAX CMA-ES (evosax): measured (``bench/suite.py --preset
oscillators``, bench/results/oscillators_*.jsonl), a generation's ask and tell over the 5 parameters take 0.6 ms for
8 candidates and 0.25 s for 16384, against 5 s (CPU, 8 candidates) and 8 s (H100, 16384) for evaluating them: a
device-side update could save at most 0.01% to 3% of a generation. And ``cmaes`` is the library Optuna's sampler is
built on, so both forms run the same algorithm in the same normalized search space ([0, 1] per parameter, sigma
1/6).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sbx_fast.optimize.result import (
    OptimizationResult,
    check_action_shape,
    denormalize,
    distributions,
    normalize,
    top_candidates,
)
from sbx_fast.optimize.study import check_run_options, objective_and_dt, open_study, record_reevaluation, trials_bar
from sbx_fast.oscillators.base import Oscillator

__all__ = ["optimize_batched", "default_population_size"]

# Non-finite values (a diverged simulation) rank below everything.
_WORST = -1e9


def default_population_size(n_params: int) -> int:
    """CMA-ES's default population, ``4 + floor(3 ln n)`` (Hansen), as ``cmaes`` and Optuna use."""
    return 4 + int(math.floor(3 * math.log(n_params)))


def optimize_batched(
    env: Any,
    oscillator: Oscillator,
    n_trials: int = 250,
    population_size: int | None = None,
    n_episodes: int = 1,
    seed: int = 0,
    top_k: int = 5,
    n_final_episodes: int = 10,
    storage: str | None = None,
    study_name: str | None = None,
    start: str = "center",
    progress_bar: bool = False,
    evaluator: Callable[[Any, Any], Any] | None = None,
) -> OptimizationResult:
    """
    Optimize an oscillator's parameters a generation at a time, each generation one compiled call.

    :param env: the JAX env (e.g. ``ElasticQuadrupedMJX(task="trot")``)
    :param oscillator: the oscillator, matching the env's actions
    :param n_trials: candidates to evaluate in all (rounded up to whole generations)
    :param population_size: candidates per generation (default: ``default_population_size``); larger
        fills an accelerator better
    :param n_episodes: episodes per candidate (the same starts for a whole generation)
    :param seed: seed of CMA-ES and of the episodes' keys
    :param top_k: best candidates re-evaluated at the end
    :param n_final_episodes: episodes of each re-evaluation (rounded up to a multiple of ``n_episodes``)
    :param storage: Optuna storage URL: every candidate is recorded there as a trial (None: in memory)
    :param study_name: the study's name in the storage
    :param start: where CMA-ES starts: ``"center"`` of the search space or the hand-tuned ``"defaults"``
    :param progress_bar: show a tqdm progress bar (one tick per candidate)
    :param evaluator: a ready ``make_batch_evaluator(env, oscillator, n_episodes)`` (to share its
        compilation between runs); default: one is made
    :return: the result; ``result.study`` holds the candidates as trials
    """
    import jax
    import optuna
    from cmaes import CMA

    from sbx_fast.optimize.batched import make_batch_evaluator

    check_run_options(n_trials, start)
    n = oscillator.n_params
    size = int(population_size or default_population_size(n))
    if size < 2:
        raise ValueError(f"population_size must be at least 2, got {size}")
    check_action_shape(oscillator, (env.action_size,), type(env).__name__)
    objective, dt = objective_and_dt(env)
    evaluate = evaluator or make_batch_evaluator(env, oscillator, n_episodes, objective)
    mean = np.full(n, 0.5) if start == "center" else np.clip(normalize(oscillator, oscillator.defaults), 0.0, 1.0)
    cma = CMA(mean=mean, sigma=1.0 / 6.0, bounds=np.tile([0.0, 1.0], (n, 1)), population_size=size, seed=seed)
    study = open_study(storage, study_name, oscillator, objective)  # no sampler: the candidates come from ``cma``
    space = distributions(oscillator)
    key = jax.random.key(seed)
    all_params, all_values = [], []
    bar = trials_bar(size * math.ceil(n_trials / size), progress_bar)
    start_time = time.perf_counter()
    call_seconds = []
    for generation in range(math.ceil(n_trials / size)):
        unit = np.stack([cma.ask() for _ in range(size)])
        params = denormalize(oscillator, unit)
        key, episode_key = jax.random.split(key)
        call_start = time.perf_counter()
        values = np.asarray(evaluate(params, episode_key), dtype=np.float64)
        call_seconds.append(time.perf_counter() - call_start)
        values = np.where(np.isfinite(values), values, _WORST)
        cma.tell([(u, -v) for u, v in zip(unit, values, strict=True)])  # cmaes minimizes
        all_params.append(params)
        all_values.append(values)
        study.add_trials(
            [
                optuna.trial.create_trial(
                    params=dict(zip(oscillator.param_names, row.tolist(), strict=True)),
                    distributions=space,
                    value=float(v),
                    user_attrs={"generation": generation},
                )
                for row, v in zip(params, values, strict=True)
            ]
        )
        if bar is not None:
            bar.update(size)
            bar.set_postfix(generation=generation, best=f"{max(v.max() for v in all_values):.3f}")
    seconds = time.perf_counter() - start_time
    compile_seconds = max(0.0, call_seconds[0] - float(np.mean(call_seconds[1:]))) if len(call_seconds) > 1 else 0.0
    if bar is not None:
        bar.close()
    params, values = np.concatenate(all_params), np.concatenate(all_values)
    rounds = math.ceil(n_final_episodes / n_episodes)

    def reevaluate(candidates: np.ndarray) -> np.ndarray:
        nonlocal key
        padded = np.concatenate([candidates, np.repeat(candidates[:1], size - len(candidates), axis=0)])[:size]
        scores = []
        for _ in range(rounds):  # the generation's shape again: no new compilation
            key, episode_key = jax.random.split(key)
            scores.append(np.asarray(evaluate(padded, episode_key))[: len(candidates)])
        return np.stack(scores, axis=1)

    candidates = top_candidates(params, values, reevaluate, min(top_k, size))
    best = candidates[0]
    record_reevaluation(study, candidates)
    return OptimizationResult(
        oscillator, best.params, best.mean, values, candidates, objective, dt, seconds, study, compile_seconds
    )
