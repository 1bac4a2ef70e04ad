"""``sbx-fast optimize``: CMA-ES over an oscillator policy's parameters, on the host (Optuna, one episode per
trial) or batched (a generation per compiled MJX call); the study in Optuna's storage, the best policy, the
optimization-history plot and a summary in a run folder.

``sbx_fast.cli`` registers the command with ``add_optimize_command``; everything else is here (standard
library at import, the rest when the command runs).
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from sbx_fast.common.errors import CliError

__all__ = ["add_cmaes_arguments", "add_optimize_command", "check_storage", "optimize_command", "make_batched_env"]

QUADRUPED_ID = "sbx_fast/ElasticQuadruped-v0"
QUADRUPED_ENTRY = "sbx_fast.envs.quadruped.gym_env:ElasticQuadrupedEnv"


def add_optimize_command(commands: Any) -> argparse.ArgumentParser:
    """
    Add ``optimize`` to the ``sbx-fast`` subcommands.

    :param commands: the ``add_subparsers()`` object of the main parser
    :return: the command's parser
    """
    p = commands.add_parser(
        "optimize",
        help="optimize open-loop oscillators with CMA-ES (host: Optuna, one episode a trial; or batched on MJX)",
        description="Optimize an oscillator policy's parameters with CMA-ES (thesis chapter 6): --form host runs "
        "Optuna's CmaEsSampler, one episode of the gymnasium env per trial, as on a real robot; --form batched "
        "evaluates a whole CMA-ES generation in one compiled MJX call. The 5 best are re-evaluated over more "
        "episodes; the study goes to --storage, and LOG_FOLDER/optimize/ENV_FORM_SEED/ gets policy.json (load with "
        "OscillatorPolicy.load), history.png and result.json.",
    )
    p.add_argument("--policy", default="oscillators", choices=["oscillators"], help="the policy family (default: %(default)s)")
    add_cmaes_arguments(
        p,
        population_size=None,
        population_default="4 + 3 ln(n_params)",
        storage_default="in memory; e.g. sqlite:///optimize.db",
        study_default="oscillators_ENV_FORM_SEED",
        log_folder_help="where the run folder is written",
    )
    p.add_argument(
        "--oscillator",
        default=None,
        choices=["task_space", "joint_space"],
        help="task_space (eq. 6.3: feet + inverse kinematics, the quadruped only; its default) or joint_space (eq. 6.1)",
    )
    p.add_argument(
        "--variant",
        default="full",
        choices=["full", "no_swing", "no_phase", "neither"],
        help="joint-space variant of eq. 6.2 (default: %(default)s)",
    )
    p.add_argument("--learn-phase-shifts", action="store_true", help="task space: search the legs' phase shifts too")
    p.add_argument(
        "--form", default="host", choices=["host", "batched"], help="host (Optuna) or batched (MJX) (default: host)"
    )
    p.add_argument("--trials", type=int, default=250, help="trials (episodes or candidates) to run (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=1, help="batched: episodes per candidate (default: %(default)s)")
    p.add_argument("--top-k", type=int, default=5, help="best trials re-evaluated at the end (default: %(default)s)")
    p.add_argument("--final-episodes", type=int, default=10, help="episodes per re-evaluation (default: %(default)s)")
    p.add_argument("--no-progress-bar", dest="progress_bar", action="store_false", help="hide the progress bar")
    p.set_defaults(func=optimize_command)
    return p


def add_cmaes_arguments(
    p: argparse.ArgumentParser,
    *,
    population_size: int | None,
    population_default: str,
    storage_default: str,
    study_default: str,
    log_folder_help: str,
) -> None:
    """
    The options of a CMA-ES study over an oscillator's parameters, as ``sbx-fast optimize`` and ``sbx-fast
    feedback`` both take them (the same names, defaults and meanings).

    :param p: the command's parser
    :param population_size: ``--population-size``'s default (None: CMA-ES's own)
    :param population_default: that default in words, for the help
    :param storage_default: what ``--storage``'s default is, for the help
    :param study_default: what ``--study-name``'s default is, for the help
    :param log_folder_help: what the command writes in ``--log-folder`` (its help, before the default)
    """
    p.add_argument("--env", default=QUADRUPED_ID, help="gymnasium env id (default: %(default)s)")
    p.add_argument("--gait", default=None, help="trot, pronk, bound or pace (default: pronk for the pronk task, else trot)")
    p.add_argument("--seed", type=int, default=0, help="seed of CMA-ES and the episodes (default: %(default)s)")
    p.add_argument(
        "--population-size", type=int, default=population_size, help=f"CMA-ES population (default: {population_default})"
    )
    p.add_argument("--start", default="center", choices=["center", "defaults"], help="CMA-ES's start (default: %(default)s)")
    p.add_argument("--storage", default=None, help=f"Optuna storage URL (default: {storage_default})")
    p.add_argument("--study-name", default=None, help=f"study name in the storage (default: {study_default})")
    p.add_argument("--log-folder", default="logs", help=f"{log_folder_help} (default: %(default)s)")


def check_storage(storage: str | None) -> None:
    """
    Open an Optuna storage once, so that a wrong URL is one clear line before any trial runs.

    :param storage: the URL (None: in memory, nothing to check)
    :raises CliError: when it cannot be opened
    """
    if storage is None:
        return
    import optuna

    try:
        optuna.storages.get_storage(storage)
    except Exception as e:  # SQLAlchemy's and the database drivers' errors have no common base
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise CliError(
            f"cannot open the Optuna storage {storage!r} ({first}); for SQLite give sqlite:///PATH in a folder that exists"
        ) from None


def make_batched_env(env_id: str) -> Any:
    """
    The MJX form of a gymnasium env id, with the id's registered options.

    :raises CliError: when the env has no JAX form
    """
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401  (registers the ids)

    spec = gym.spec(env_id)
    if spec.entry_point != QUADRUPED_ENTRY:
        raise CliError(f"--form batched needs an MJX form of the env; {env_id} has none: use --form host")
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    return ElasticQuadrupedMJX(**spec.kwargs)


def _oscillator_policy(args: argparse.Namespace, env: Any) -> Any:
    from sbx_fast.oscillators import OscillatorPolicy

    unwrapped = env.unwrapped
    is_quadruped = hasattr(getattr(getattr(unwrapped, "task", None), "config", None), "segment_length")
    kind = args.oscillator or ("task_space" if is_quadruped else "joint_space")
    options: dict[str, Any] = {}
    if kind == "task_space":
        if args.variant != "full":
            raise CliError("--variant is for joint-space oscillators; add --oscillator joint_space")
        options["learn_phase_shifts"] = args.learn_phase_shifts
    else:
        if args.learn_phase_shifts:
            raise CliError("--learn-phase-shifts is for task-space oscillators (joint-space ones learn theirs)")
        options["variant"] = args.variant
    try:
        return OscillatorPolicy.for_env(env, kind=kind, gait=args.gait, **options)
    except ValueError as e:
        raise CliError(str(e)) from None


def optimize_command(args: argparse.Namespace) -> int:
    """``sbx-fast optimize``: run the optimization, write the run folder, print a summary."""
    import gymnasium as gym
    import numpy as np

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.optimize.objective import objective_of, run_episode
    from sbx_fast.optimize.plot import plot_history

    for name in ("trials", "top_k", "final_episodes", "episodes"):
        if getattr(args, name) < 1:
            raise CliError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    try:
        env = gym.make(args.env)
    except gym.error.Error as e:
        raise CliError(f"cannot make env {args.env!r}: {e}") from None
    policy = _oscillator_policy(args, env)
    check_storage(args.storage)
    oscillator = policy.oscillator
    safe_env = args.env.replace("/", "-")
    study_name = args.study_name or f"oscillators_{safe_env}_{args.form}_{args.seed}"
    common = dict(
        n_trials=args.trials,
        seed=args.seed,
        top_k=args.top_k,
        n_final_episodes=args.final_episodes,
        storage=args.storage,
        study_name=study_name,
        start=args.start,
        population_size=args.population_size,
        progress_bar=args.progress_bar,
    )
    print(f"optimizing {oscillator.n_params} parameters ({', '.join(oscillator.param_names)}) on {args.env}, form {args.form}")
    if args.form == "host":
        from sbx_fast.optimize.host import optimize_host

        result = optimize_host(env, oscillator, **common)
    else:
        from sbx_fast.optimize.cmaes_batched import optimize_batched

        result = optimize_batched(make_batched_env(args.env), oscillator, n_episodes=args.episodes, **common)
    objective = objective_of(getattr(env.unwrapped, "task", None))
    # both, on the gymnasium env (for --form batched: a transfer from MJX to CPU MuJoCo)
    seeds = range(2_000_000, 2_000_000 + args.final_episodes)
    scores = {}
    for label, params in (("hand-tuned", oscillator.defaults), ("optimized", result.best_params)):
        policy.params = params
        scores[label] = np.array([objective(run_episode(env, policy, s)[0]) for s in seeds])
    folder = os.path.join(args.log_folder, "optimize", f"{safe_env}_{args.form}_{args.seed}")
    os.makedirs(folder, exist_ok=True)
    result.policy().save(os.path.join(folder, "policy.json"))
    plot_history(
        result.values,
        os.path.join(folder, "history.png"),
        ylabel=result.objective.name,
        title=f"CMA-ES on {args.env} ({args.form})",
        reference={"hand-tuned": float(scores["hand-tuned"].mean())},
    )
    summary = {
        "env": args.env,
        "form": args.form,
        "objective": result.objective.name,
        "trials": len(result.values),
        "seconds": result.seconds,
        "trials_per_second": result.trials_per_second,
        "compile_seconds": result.compile_seconds,
        "best_params": result.best_params_dict(),
        "reevaluation": [
            {"trial": c.trial, "trial_value": c.trial_value, "mean": c.mean, "std": c.std} for c in result.candidates
        ],
        "gymnasium_eval": {k: {"mean": float(v.mean()), "std": float(v.std())} for k, v in scores.items()},
        "study_name": study_name,
        "storage": args.storage,
    }
    with open(os.path.join(folder, "result.json"), "w") as f:
        json.dump(summary, f, indent=2)
    rate = f"{result.trials_per_second:.2f} trials/s"
    if result.compile_seconds > 0:
        after = len(result.values) / max(result.seconds - result.compile_seconds, 1e-9)
        rate += f"; {result.compile_seconds:.0f} s of it compiling, {after:.2f} trials/s after"
    print(f"{len(result.values)} trials in {result.seconds:.1f} s ({rate})")
    print(f"re-evaluated best {len(result.candidates)} over {args.final_episodes} episodes ({result.objective.name}):")
    for c in result.candidates:
        print(f"  trial {c.trial:4d}: {c.mean:8.3f} +- {c.std:.3f}   (trial value {c.trial_value:.3f})")
    for label, values in scores.items():
        print(f"{label:10s} on the gymnasium env: {values.mean():.3f} +- {values.std():.3f}")
    print(f"saved {folder}/policy.json, history.png, result.json")
    return 0
