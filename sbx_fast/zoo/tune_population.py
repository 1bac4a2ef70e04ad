"""``sbx-fast tune --vectorized K``: Optuna's trials K at a time, each generation trained as one population.

For an env with a JAX form (Pendulum-v1: :class:`sbx_fast.envs.pendulum.Pendulum`; the elastic quadruped's ids: its
MJX form), Optuna's ask/tell interface asks K trials, :func:`sbx_fast.drivers.population.train_population` trains
them together (one compiled program per group of trials with equal structural hyperparameters: the continuous ones,
learning_rate, gamma, tau, ..., are traced per member; batch_size, net_arch, train_freq, ... are not), and each trial
is told its value: the mean return of its last ``--eval-episodes`` training episodes (stochastic actions, over its
worlds; no separate evaluation env). Trial ``n`` is seeded ``--seed + n``, as in ``sbx-fast tune``. There are no
intermediate reports, so nothing is pruned; the study, ``best_hyperparams.yml`` and ``trials.csv`` are those of
:mod:`sbx_fast.zoo.tune`. A search space of continuous parameters only (``--search-space``) trains each generation
as one program; the shipped spaces also sample batch_size, train_freq and net_arch, which split it into groups.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import time
import warnings
from typing import Any

from sbx_fast.common.errors import CliError, SbxFastInputError
from sbx_fast.zoo.search_space import convert_params, sample_params

__all__ = ["jax_env_for", "optimize_population"]

_QUADRUPED = "sbx_fast.envs.quadruped.gym_env:ElasticQuadrupedEnv"


def jax_env_for(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """The JAX form of a gymnasium env id (Pendulum-v1, the elastic quadruped's ids).

    :param env_id: the gymnasium id.
    :param env_kwargs: the env's keyword arguments (the hyperparameters' ``env_kwargs``).
    :return: the :class:`~sbx_fast.envs.jax_env.JaxEnv`.
    :raises CliError: when the env has none.
    """
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401  (registers the ids)

    spec = gym.spec(env_id)
    try:
        if spec.id == "Pendulum-v1":
            from sbx_fast.envs.pendulum import Pendulum

            return Pendulum(**env_kwargs)
        if spec.entry_point == _QUADRUPED:
            from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

            return ElasticQuadrupedMJX(**{**spec.kwargs, **env_kwargs})
    except TypeError as e:
        raise CliError(f"cannot make the JAX form of {env_id} with env_kwargs {env_kwargs}: {e}") from None
    raise CliError(
        f"--vectorized needs an env with a JAX form (Pendulum-v1, sbx_fast/ElasticQuadruped*-v0); {env_id} has none"
    )


def _check_settings(settings: Any) -> None:
    """Refuse what a population on a JAX env cannot do (these wrap gymnasium envs or act on the host)."""
    unsupported = {
        "normalize": settings.normalize,
        "frame_stack": settings.frame_stack is not None,
        "env_wrapper": settings.env_wrapper is not None,
        "vec_env_wrapper": settings.vec_env_wrapper is not None,
        "callback": bool(settings.callbacks),
        "noise_type": settings.noise_type is not None,
    }
    bad = [name for name, used in unsupported.items() if used]
    if bad:
        raise CliError(f"--vectorized trains on the env's JAX form: the hyperparameters' {', '.join(bad)} cannot apply")


def _trial_kwargs(args: argparse.Namespace, trial: Any, base: dict[str, Any], space: dict[str, Any], n_timesteps: int) -> dict:
    """A trial's constructor arguments (its sampled values over the env's hyperparameters), without policy."""
    from sbx_fast.zoo.preprocess import preprocess_hyperparams

    hyperparams = {**base, **convert_params(args.algo, sample_params(trial, space))}
    kwargs = dict(preprocess_hyperparams(hyperparams, n_timesteps).model_kwargs)
    kwargs.pop("policy", None)
    return kwargs


def optimize_population(
    args: argparse.Namespace,
    algo_cls: type,
    study: Any,
    settings: Any,
    base: dict[str, Any],
    space: dict[str, Any],
    n_timesteps: int,
) -> None:
    """Run the study's trials ``args.vectorized`` at a time (see the module docstring); results stay in the study.

    :param args: the parsed arguments (``vectorized``, ``n_trials`` / ``max_total_trials``, ``eval_episodes``, ...).
    :param algo_cls: the algorithm class (the SAC family).
    :param study: the Optuna study.
    :param settings: the env's preprocessed hyperparameters (n_envs, env_kwargs, policy).
    :param base: the env's hyperparameters under the sampled ones.
    :param space: the search space.
    :param n_timesteps: env steps per trial.
    """
    import optuna

    from sbx_fast.drivers.population import train_population

    _check_settings(settings)
    env = jax_env_for(args.env, settings.env_kwargs)
    policy = settings.model_kwargs.get("policy", "MlpPolicy")
    counted = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.PRUNED)
    if args.max_total_trials is not None:
        n_trials = max(args.max_total_trials - len(study.get_trials(deepcopy=False, states=counted)), 0)
    else:
        n_trials = args.n_trials
    worker = f"{socket.gethostname()}:{os.getpid()}"
    generation = 0
    while n_trials > 0:
        with warnings.catch_warnings():  # the RDB storage's heartbeat (set for study.optimize) is idle under ask/tell
            warnings.filterwarnings("ignore", message="Heartbeat of storage")
            trials = [study.ask() for _ in range(min(args.vectorized, n_trials))]
        n_trials -= len(trials)
        members, configs = [], []
        for trial in trials:
            trial.set_user_attr("worker", worker)
            trial.set_user_attr("generation", generation)
            try:
                configs.append(_trial_kwargs(args, trial, base, space, n_timesteps))
                members.append(trial)
            except CliError as e:  # a value the hyperparameters refuse: pruned, as sbx-fast tune does
                trial.set_user_attr("error", str(e)[:500])
                study.tell(trial, state=optuna.trial.TrialState.PRUNED)
        if not members:
            generation += 1
            continue
        start = time.perf_counter()
        try:
            result = train_population(
                algo_cls, env, configs, n_timesteps, seed=[args.seed + t.number for t in members], policy=policy,
                n_envs=settings.n_envs, verbose=0,
            )  # fmt: skip
        except (SbxFastInputError, ValueError, FloatingPointError, TypeError) as e:
            for trial in members:  # the algorithm refused one of them: the generation's trials are pruned
                trial.set_user_attr("error", f"{type(e).__name__}: {str(e)[:480]}")
                study.tell(trial, state=optuna.trial.TrialState.PRUNED)
            print(f"generation {generation}: {len(members)} trials pruned: {type(e).__name__}: {e}")
            generation += 1
            continue
        values = result.final_returns(args.eval_episodes)
        for trial, value in zip(members, values, strict=True):
            if math.isfinite(value):
                study.tell(trial, value)
            else:  # no episode ended, or the training diverged
                trial.set_user_attr("error", "no finite episode return")
                study.tell(trial, state=optuna.trial.TrialState.PRUNED)
        if args.verbose > 0:
            best = max((v for v in values if math.isfinite(v)), default=float("nan"))
            print(f"generation {generation}: {len(members)} trials in {time.perf_counter() - start:.1f} s, "
                  f"{len(result.groups)} program(s), best {best:.2f}")  # fmt: skip
        generation += 1
