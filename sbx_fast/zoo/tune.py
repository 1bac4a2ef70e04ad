"""``sbx-fast tune``: rl-zoo3's hyperparameter optimization with Optuna.

Each trial draws hyperparameters from the algorithm's search space (search_spaces.yml), trains on top of the
env's hyperparameters (the file's entry and ``--hyperparams``), evaluates ``--n-evaluations`` times, reports each
mean return to Optuna and stops early when the pruner says so. The study lives in ``--storage``: by default a
SQLite file ``LOG_FOLDER/ALGO/ENV_tune.db`` (no set-up); a PostgreSQL URL (``postgresql://user@host/db``) lets
processes on many machines share one study (each takes the next trial from the database; give each its own
``--seed`` so their random start-up trials differ). The results go to ``LOG_FOLDER/ALGO/tune_ENV_STUDY/``:
``best_hyperparams.yml`` (a hyperparameter file for ``sbx-fast train --conf-file``), ``trials.csv``, and
Optuna's plots ``history.png`` and ``importances.png``. ``--vectorized K`` (envs with a JAX form) trains K trials at
a time in one compiled program (:mod:`sbx_fast.zoo.tune_population`).
"""

from __future__ import annotations

import argparse
import csv
import os
import socket
import warnings
from typing import Any

from sbx_fast.common.errors import CliError
from sbx_fast.zoo.config_file import dump_yaml
from sbx_fast.zoo.run_folders import env_name
from sbx_fast.zoo.search_space import convert_params, load_search_space, sample_params

__all__ = ["make_pruner", "make_sampler", "open_study", "tune"]


def make_sampler(name: str, seed: int, n_startup_trials: int) -> Any:
    """rl-zoo3's ``_create_sampler`` (plus CMA-ES).

    :param name: "tpe", "random" or "cmaes".
    :param seed: the sampler's seed.
    :param n_startup_trials: random trials before TPE / CMA-ES take over.
    """
    import optuna

    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(n_startup_trials=n_startup_trials, seed=seed, multivariate=True)
    if name == "cmaes":  # categorical parameters are drawn by the independent (random) sampler
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=n_startup_trials, warn_independent_sampling=False)
    raise CliError(f"unknown sampler {name!r}: tpe, random or cmaes")


def make_pruner(name: str, n_startup_trials: int, n_evaluations: int) -> Any:
    """rl-zoo3's ``_create_pruner``.

    :param name: "median", "halving" or "none".
    :param n_startup_trials: trials that are never pruned (median).
    :param n_evaluations: evaluations per trial (the median pruner waits for a third of them).
    """
    import optuna

    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials, n_warmup_steps=n_evaluations // 3)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise CliError(f"unknown pruner {name!r}: median, halving or none")


def open_study(storage: str, study_name: str, sampler: Any, pruner: Any) -> Any:
    """Create the study, or load it if it exists (several processes may start at once).

    :param storage: an Optuna storage URL, or a ``.log`` journal file.
    :param study_name: its name.
    :param sampler: the sampler.
    :param pruner: the pruner.
    :return: the study.
    """
    import optuna

    if storage.endswith(".log"):
        os.makedirs(os.path.dirname(os.path.abspath(storage)), exist_ok=True)
        storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
    elif "://" not in storage:
        raise CliError(f"--storage {storage!r}: expected a URL (sqlite:///FILE, postgresql://USER@HOST/DB) or a FILE.log")
    else:
        storage = _rdb_storage(storage)
    return optuna.create_study(
        storage=storage, study_name=study_name, sampler=sampler, pruner=pruner, direction="maximize", load_if_exists=True
    )


def _rdb_storage(url: str) -> Any:
    """Optuna's RDBStorage, retried: processes starting at once race to create the tables of a new database."""
    import importlib.util
    import time

    import optuna

    if url.startswith(("postgresql://", "postgres://")) and importlib.util.find_spec("psycopg") is None:
        # SQLAlchemy 2.1 reads a bare postgresql:// as psycopg (3); psycopg2 is what the tune extra installs
        url = "postgresql+psycopg2://" + url.split("://", 1)[1]
    for attempt in range(5):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(url, heartbeat_interval=60, grace_period=120)
        except ImportError as e:
            raise CliError(
                f"--storage {url}: needs a database driver: {e} (PostgreSQL: pip install psycopg2-binary)"
            ) from None
        except Exception as e:  # SQLAlchemy's errors: the server is unreachable, or another process made the tables
            if not type(e).__module__.startswith(("sqlalchemy", "psycopg", "optuna")) or attempt == 4:
                raise CliError(f"cannot open the storage {url}: {type(e).__name__}: {str(e).splitlines()[0]}") from None
            time.sleep(0.5 + attempt)


def _objective(args: argparse.Namespace, algo_cls: type, base: dict[str, Any], space: dict[str, Any],
               n_timesteps: int, n_evaluations: int) -> Any:  # fmt: skip
    """rl-zoo3's ``objective``: train with the trial's hyperparameters, report intermediate evaluations."""
    import optuna

    from sbx_fast.common.callbacks import EvalCallback
    from sbx_fast.common.errors import SbxFastInputError
    from sbx_fast.zoo.experiment import EVAL_SEED_OFFSET, build_env, build_model
    from sbx_fast.zoo.preprocess import preprocess_hyperparams

    class TrialEvalCallback(EvalCallback):
        """Evaluate, report to the trial, stop when the pruner says so (rl-zoo3's callback)."""

        def __init__(self, trial: Any, **kwargs: Any) -> None:
            super().__init__(**kwargs)
            self.trial, self.eval_idx, self.is_pruned = trial, 0, False

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                super()._on_step()
                self.eval_idx += 1
                self.trial.report(self.last_mean_reward, self.eval_idx)
                if self.trial.should_prune():
                    self.is_pruned = True
                    return False
            return True

    def objective(trial: Any) -> float:
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        hyperparams = {**base, **convert_params(args.algo, sample_params(trial, space))}
        settings = preprocess_hyperparams(hyperparams, n_timesteps)
        if args.env_kwargs is not None:  # the command line's, over the file's
            settings.env_kwargs = dict(args.env_kwargs)
        seed = args.seed + trial.number  # rl-zoo3 leaves trials unseeded; here a study replays
        env = build_env(args.env, settings, settings.n_envs, seed, vec_env=args.vec_env)
        eval_env = build_env(args.env, settings, args.n_eval_envs, seed + EVAL_SEED_OFFSET, eval_env=True,
                             vec_env=args.vec_env, env_kwargs=args.eval_env_kwargs)  # fmt: skip
        try:
            model = build_model(algo_cls, settings, env, seed, verbose=max(args.verbose - 1, 0), device=args.device)
            callback = TrialEvalCallback(trial, eval_env=eval_env, n_eval_episodes=args.eval_episodes,
                                         eval_freq=max(n_timesteps // n_evaluations // settings.n_envs, 1))  # fmt: skip
            model.learn(n_timesteps, callback=[*settings.make_callbacks(), callback])
        except (CliError, SbxFastInputError, ValueError, FloatingPointError) as e:
            # hyperparameters the algorithm refuses, or that diverge (NaN): pruned, as rl-zoo3 does
            trial.set_user_attr("error", str(e)[:500])
            raise optuna.TrialPruned(str(e)) from None
        finally:
            env.close()
            eval_env.close()
        if callback.is_pruned:
            raise optuna.TrialPruned()
        return float(callback.last_mean_reward)

    return objective


def tune(args: argparse.Namespace, algo_cls: type) -> int:
    """``sbx-fast tune`` (and ``sbx-fast train -optimize``).

    :param args: the parsed arguments (those of train plus the tuning options).
    :param algo_cls: the algorithm class.
    :return: the exit status.
    """
    for option in ("n_trials", "n_jobs", "eval_episodes", "n_eval_envs", "vectorized"):
        value = getattr(args, option, None)  # vectorized: None unless given
        if value is not None and value < 1:
            raise CliError(f"--{option.replace('_', '-')} must be >= 1, got {value}")
    try:
        import optuna
    except ImportError:
        raise CliError("sbx-fast tune needs Optuna: pip install 'sbx_fast[tune]'") from None
    from sbx_fast.zoo.train import prepare

    settings, saved = prepare(args, algo_cls)
    n_timesteps = settings.n_timesteps
    n_evaluations = args.n_evaluations or max(1, n_timesteps // 100_000)
    if n_evaluations < 1:
        raise CliError(f"--n-evaluations must be >= 1, got {n_evaluations}")
    space = load_search_space(args.algo, args.search_space)
    base = {k: v for k, v in saved.items() if k not in ("n_timesteps",)}
    name = env_name(args.env)
    storage = args.storage
    if storage is None:
        os.makedirs(os.path.join(args.log_folder, args.algo), exist_ok=True)
        storage = f"sqlite:///{os.path.abspath(os.path.join(args.log_folder, args.algo, name + '_tune.db'))}"
    study_name = args.study_name or f"{args.algo}_{name}"
    optuna.logging.set_verbosity(optuna.logging.INFO if args.verbose > 0 else optuna.logging.WARNING)
    sampler = make_sampler(args.sampler, args.seed, args.n_startup_trials)
    study = open_study(storage, study_name, sampler, make_pruner(args.pruner, args.n_startup_trials, n_evaluations))
    if "command" not in study.user_attrs:
        study.set_user_attr("command", " ".join(getattr(__import__("sys"), "orig_argv", [])))
    objective = _objective(args, algo_cls, base, space, n_timesteps, n_evaluations)
    counted = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.PRUNED)
    try:
        if getattr(args, "vectorized", None) is not None:  # K trials at a time, one population (its own module)
            from sbx_fast.zoo.tune_population import optimize_population

            optimize_population(args, algo_cls, study, settings, base, space, n_timesteps)
        elif args.max_total_trials is not None:
            if len(study.get_trials(states=counted)) < args.max_total_trials:
                study.optimize(objective, n_jobs=args.n_jobs, gc_after_trial=True,
                               callbacks=[optuna.study.MaxTrialsCallback(args.max_total_trials, states=counted)])  # fmt: skip
        else:
            study.optimize(objective, n_trials=args.n_trials, n_jobs=args.n_jobs, gc_after_trial=True)
    except KeyboardInterrupt:
        pass
    return _report(args, study, saved, name, study_name, n_timesteps)


def _report(args: argparse.Namespace, study: Any, saved: dict[str, Any], name: str, study_name: str,
            n_timesteps: int) -> int:  # fmt: skip
    """Print the best trial; write best_hyperparams.yml, trials.csv and the plots."""
    import optuna

    from sbx_fast.zoo.experiment import plain

    folder = os.path.join(args.log_folder, args.algo, f"tune_{name}_{study_name}")
    os.makedirs(folder, exist_ok=True)
    trials = study.get_trials(deepcopy=False)
    _write_trials(os.path.join(folder, "trials.csv"), trials)
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    print(f"== sbx-fast tune: {args.algo} on {args.env}, study {study_name}: {len(trials)} trials "
          f"({len(complete)} complete, {sum(t.state.name == 'PRUNED' for t in trials)} pruned) ==")  # fmt: skip
    if not complete:
        print(f"no trial completed yet; trials in {os.path.join(folder, 'trials.csv')}")
        return 0
    best = study.best_trial
    hyperparams = {**saved, **convert_params(args.algo, best.params), "n_timesteps": n_timesteps}
    best_file = os.path.join(folder, "best_hyperparams.yml")
    dump_yaml(best_file, {args.env: {k: plain(v) for k, v in sorted(hyperparams.items())}})
    print(f"best        trial {best.number}: {best.value:.2f} with {best.params}")
    print(f"best file   {best_file} (sbx-fast train --algo {args.algo} --env {args.env} --conf-file {best_file})")
    if not args.no_optim_plots:
        print(f"plots       {', '.join(_plots(study, folder)) or 'none (matplotlib missing or too few trials)'}")
    return 0


def _write_trials(path: str, trials: list[Any]) -> None:
    names = sorted({p for t in trials for p in t.params})
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["number", "state", "value", "duration_s", "worker", *names])
        for t in trials:
            duration = t.duration.total_seconds() if t.duration is not None else ""
            writer.writerow([t.number, t.state.name, "" if t.value is None else t.value, duration,
                             t.user_attrs.get("worker", ""), *(t.params.get(n, "") for n in names)])  # fmt: skip


def _plots(study: Any, folder: str) -> list[str]:
    """Optuna's optimization history and parameter importances as PNG files."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from optuna.visualization import matplotlib as optuna_plots
    except ImportError:
        return []
    import warnings

    written = []
    for file_name, draw in (("history.png", optuna_plots.plot_optimization_history),
                            ("importances.png", optuna_plots.plot_param_importances)):  # fmt: skip
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # Optuna's "experimental" warnings
                ax = draw(study)
            path = os.path.join(folder, file_name)
            ax.figure.savefig(path, dpi=100, bbox_inches="tight")
            plt.close(ax.figure)
            written.append(path)
        except (ValueError, RuntimeError, ZeroDivisionError):
            continue  # e.g. importances need two complete trials with different values
    return written
