"""The command line: ``sbx-fast train`` trains an agent and saves it, ``sbx-fast enjoy`` evaluates a saved one,
``sbx-fast bench`` runs the benchmark suite against SB3 and SBX (bench/suite.py of a source checkout).

``sbx-fast train`` with no options is the main job: SAC on Pendulum-v1 for 20 000 steps with the
RL Zoo's hyperparameters, a progress bar, an evaluation every 2 000 steps (best model kept), the
final model and its logs in ``logs/sac_Pendulum-v1_0/``, and a summary (return, env steps/s).

This module imports only the standard library (and the dependency-free errors module) at the top,
so that ``--help`` stays quick; JAX and the agents are imported by the command that needs them.
User mistakes (an unknown algorithm or env, bad ``--hyperparams``, a missing model file) end with
one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from sbx_fast.common.errors import CliError, SbxFastInputError
from sbx_fast.zoo.hyperparams import check_hyperparams, parse_hyperparams
from sbx_fast.zoo.run_folders import BEST_MODEL_NAME, CONFIG_NAME, MODEL_NAME, latest_run, run_folder, safe_name

# CLI name -> the class name sbx_fast exports. An algorithm is available here as soon as
# ``getattr(sbx_fast, NAME)`` finds it (until then ``--algo NAME`` says it is not available yet);
# an algorithm class sbx_fast lists in ``__all__`` but not here works too, under its lower-cased name.
ALGOS: dict[str, str] = {"sac": "SAC", "droq": "DroQ", "crossq": "CrossQ", "tqc": "TQC", "ppo": "PPO"}

# Tuned hyperparameters per (algo, env); anything not listed uses the algorithm's own (SB3) defaults.
# SAC and TQC on Pendulum-v1 are the RL Zoo's (20 000 steps, learning_rate 1e-3).
PRESETS: dict[tuple[str, str], dict[str, Any]] = {
    ("sac", "Pendulum-v1"): {"learning_rate": 1e-3},
    ("tqc", "Pendulum-v1"): {"learning_rate": 1e-3},
}

DEFAULT_ALGO = "sac"
DEFAULT_ENV = "Pendulum-v1"
DEFAULT_TIMESTEPS = 20_000
# The eval env gets seeds the training envs (seed .. seed + n_envs - 1) never use.
EVAL_SEED_OFFSET = 10_000


# ---------------------------------------------------------------------------------------------
# Algorithms and run folders
# ---------------------------------------------------------------------------------------------


def resolve_algo(name: str) -> type:
    """The algorithm class for a CLI name, looked up in the package so that new algorithms need no change here.

    :param name: a key of ALGOS, or the lower-cased name of any algorithm class sbx_fast exports.
    :return: the class.
    """
    exported = _exported_algos()
    cls = exported.get(name.lower())
    if cls is None:
        known = "is not in this version of sbx_fast yet" if name.lower() in ALGOS else "unknown"
        raise CliError(f"algorithm {name!r} {known}: available are {', '.join(exported)}")
    return cls


def _exported_algos() -> dict[str, type]:
    """CLI name -> class, for the algorithms sbx_fast exports now (ALGOS first, then any other it lists in __all__)."""
    import sbx_fast

    found = {}
    for name, class_name in ALGOS.items():
        cls = getattr(sbx_fast, class_name, None)
        if _is_algorithm(cls):
            found[name] = cls
    for class_name in getattr(sbx_fast, "__all__", ()):
        cls = getattr(sbx_fast, class_name, None)
        if _is_algorithm(cls):
            found.setdefault(class_name.lower(), cls)
    return found


def _is_algorithm(obj: Any) -> bool:
    return isinstance(obj, type) and all(callable(getattr(obj, m, None)) for m in ("learn", "predict", "load"))


# ---------------------------------------------------------------------------------------------
# train
# ---------------------------------------------------------------------------------------------


def _make_env(env_id: str, n_envs: int, seed: int) -> Any:
    import gymnasium as gym

    from sbx_fast.common.env_util import make_vec_env

    try:
        return make_vec_env(env_id, n_envs=n_envs, seed=seed)
    except gym.error.Error as e:
        raise CliError(f"unknown environment {env_id!r}: {e}") from None


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value if isinstance(value, str | int | float | bool | type(None)) else repr(value)


def train(args: argparse.Namespace) -> int:
    """``sbx-fast train``: train, evaluate periodically, save the model and logs, print a summary."""
    for option, value, low in (
        ("--timesteps", args.timesteps, 1),
        ("--n-envs", args.n_envs, 1),
        ("--eval-episodes", args.eval_episodes, 1),
    ):
        if value < low:
            raise CliError(f"{option} must be >= {low}, got {value}")
    user_hyperparams = parse_hyperparams(args.hyperparams)
    wall_start = time.perf_counter()

    import jax
    import numpy as np
    from gymnasium import spaces

    from sbx_fast.common.evaluation import evaluate_policy
    from sbx_fast.common.logger import configure

    algo = args.algo.lower()
    algo_cls = resolve_algo(algo)
    hyperparams = {**PRESETS.get((algo, args.env), {}), **user_hyperparams}
    check_hyperparams(algo_cls, hyperparams)
    env = _make_env(args.env, args.n_envs, args.seed)
    eval_env = _make_env(args.env, 1, args.seed + EVAL_SEED_OFFSET)
    policy = hyperparams.pop("policy", "MultiInputPolicy" if isinstance(env.observation_space, spaces.Dict) else "MlpPolicy")
    try:
        model = algo_cls(policy, env, seed=args.seed, verbose=args.verbose, **hyperparams)
    except (SbxFastInputError, NotImplementedError, TypeError, ValueError) as e:
        if args.verbose >= 2:
            raise
        raise CliError(f"invalid hyperparameters for {algo_cls.__name__}: {e}") from None

    folder = _prepare_run_folder(args, algo, policy, hyperparams)
    formats = (["stdout"] if args.verbose >= 1 else []) + ["log", "csv"]
    if _has_tensorboardx():
        formats.append("tensorboard")
    logger = configure(folder, formats)
    model.set_logger(logger)
    eval_freq = args.eval_freq if args.eval_freq is not None else max(args.timesteps // 10, 1)
    eval_callback = _timed_eval_callback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        # EvalCallback counts calls, and each call is n_envs steps
        eval_freq=max(eval_freq // args.n_envs, 1) if eval_freq > 0 else 0,
        log_path=folder,
        best_model_save_path=folder,
        deterministic=True,
        verbose=args.verbose,
    )

    model_path = os.path.join(folder, MODEL_NAME)
    learn_start = time.perf_counter()
    try:
        model.learn(total_timesteps=args.timesteps, callback=eval_callback, progress_bar=args.progress_bar)
    except KeyboardInterrupt:
        model.save(model_path)
        print(f"\nInterrupted after {model.num_timesteps} steps; the model so far is in {model_path}", file=sys.stderr)
        return 130
    finally:
        logger.close()
    learn_time = time.perf_counter() - learn_start
    model.save(model_path)

    eval_start = time.perf_counter()
    final_env = _make_env(args.env, 1, args.seed + EVAL_SEED_OFFSET)
    mean_return, std_return = evaluate_policy(model, final_env, n_eval_episodes=args.eval_episodes, deterministic=True)
    for e in (final_env, eval_env, env):
        e.close()
    final_eval_time = time.perf_counter() - eval_start

    steps = model.num_timesteps
    speed = f"learn()     {steps / learn_time:.0f} env steps/s ({steps} steps in {learn_time:.1f} s"
    if eval_callback.eval_time > 0:
        train_time = max(learn_time - eval_callback.eval_time, 1e-9)
        speed += f"; {steps / train_time:.0f} steps/s without its {eval_callback.eval_time:.1f} s of periodic evaluation"
    lines = [
        f"== sbx-fast train: {algo} on {args.env}, seed {args.seed}, {steps} steps, JAX on {jax.default_backend()} ==",
        f"return      {mean_return:.1f} ± {std_return:.1f} over {args.eval_episodes} episodes (final model, deterministic)",
    ]
    if eval_callback.evaluations_timesteps:
        best = int(np.argmax([np.mean(r) for r in eval_callback.evaluations_results]))
        best_step = eval_callback.evaluations_timesteps[best]
        lines.append(
            f"best eval   {eval_callback.best_mean_reward:.1f} at step {best_step} ({os.path.join(folder, BEST_MODEL_NAME)})"
        )
    logs = ", ".join(sorted(f for f in os.listdir(folder) if f != MODEL_NAME and f != BEST_MODEL_NAME))
    lines += [
        speed + ")",
        f"wall time   {time.perf_counter() - wall_start:.1f} s (setup {learn_start - wall_start:.1f} s: imports, envs, "
        f"building and compiling the model; learn() {learn_time:.1f} s; final evaluation {final_eval_time:.1f} s)",
        f"model       {model_path}",
        f"logs        {folder}{os.sep}: {logs}",
    ]
    print("\n".join(lines))
    return 0


def _prepare_run_folder(args: argparse.Namespace, algo: str, policy: Any, hyperparams: dict[str, Any]) -> str:
    folder = run_folder(args.log_folder, algo, args.env, args.seed)
    try:
        os.makedirs(folder, exist_ok=True)
    except (NotADirectoryError, FileExistsError, PermissionError) as e:
        raise CliError(f"cannot create the run folder {folder!r} (--log-folder {args.log_folder!r}): {e.strerror}") from None
    # a rerun of the same (algo, env, seed) replaces the earlier one, and stale event files would mix two runs
    for entry in os.listdir(folder):
        if entry.startswith("events.out.tfevents."):
            os.remove(os.path.join(folder, entry))
    config = {
        "algo": algo,
        "env": args.env,
        "seed": args.seed,
        "timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "policy": _jsonable(policy),
        "hyperparams": _jsonable(hyperparams),
    }
    with open(os.path.join(folder, CONFIG_NAME), "w") as f:
        json.dump(config, f, indent=2)
    return folder


def _has_tensorboardx() -> bool:
    import importlib.util

    return importlib.util.find_spec("tensorboardX") is not None


def _timed_eval_callback(eval_env: Any, **kwargs: Any) -> Any:
    """An EvalCallback that also adds up the time spent evaluating, so the summary can give training speed alone."""
    from sbx_fast.common.callbacks import EvalCallback

    class TimedEvalCallback(EvalCallback):
        eval_time = 0.0

        def _on_step(self) -> bool:
            start = time.perf_counter()
            try:
                return super()._on_step()
            finally:
                self.eval_time += time.perf_counter() - start

    return TimedEvalCallback(eval_env, **kwargs)


# ---------------------------------------------------------------------------------------------
# enjoy
# ---------------------------------------------------------------------------------------------


def _has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def enjoy(args: argparse.Namespace) -> int:
    """``sbx-fast enjoy``: load a saved model and evaluate it."""
    if args.eval_episodes < 1:
        raise CliError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    if args.render and not _has_display():
        raise CliError("--render needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set)")

    saved: dict[str, Any] = {}
    if args.model is not None:
        model_path = args.model
        if not os.path.isfile(model_path) and os.path.isfile(model_path + ".zip"):
            model_path += ".zip"
        if not os.path.isfile(model_path):
            raise CliError(f"no model file {args.model!r}")
        saved = _read_config(os.path.dirname(model_path))
    algo = args.algo or saved.get("algo", DEFAULT_ALGO)
    env_id = args.env or saved.get("env", DEFAULT_ENV)
    algo_cls = resolve_algo(algo)
    if args.model is None:
        name = BEST_MODEL_NAME if args.load_best else MODEL_NAME
        model_path = latest_run(args.log_folder, algo, env_id, name)
        if model_path is None:
            pattern = os.path.join(args.log_folder, f"{algo.lower()}_{safe_name(env_id)}_<seed>", name)
            raise CliError(
                f"no saved {algo} model for {env_id} (looked for {pattern}): train one with "
                f"`sbx-fast train --algo {algo} --env {env_id}`, or pass --model PATH"
            )
        saved = _read_config(os.path.dirname(model_path))
    seed = args.seed if args.seed is not None else int(saved.get("seed", 0))

    import gymnasium as gym
    import numpy as np

    from sbx_fast.common.evaluation import evaluate_policy
    from sbx_fast.common.monitor import Monitor
    from sbx_fast.common.vec_env import DummyVecEnv

    try:
        model = algo_cls.load(model_path, allow_pickle=args.allow_pickle)
    except SbxFastInputError as e:
        raise CliError(f"cannot load {model_path}: {e}") from None
    try:
        env = gym.make(env_id, render_mode="human") if args.render else gym.make(env_id)
    except gym.error.Error as e:
        raise CliError(f"unknown environment {env_id!r}: {e}") from None
    if env.observation_space != model.observation_space or env.action_space != model.action_space:
        raise CliError(
            f"{model_path} was trained on other spaces than {env_id} has: observations {model.observation_space} vs "
            f"{env.observation_space}, actions {model.action_space} vs {env.action_space}"
        )
    venv = DummyVecEnv([lambda: Monitor(env)])
    # the episodes train's summary was computed on
    venv.seed(seed + EVAL_SEED_OFFSET)
    start = time.perf_counter()
    rewards, lengths = evaluate_policy(
        model, venv, n_eval_episodes=args.eval_episodes, deterministic=not args.stochastic, return_episode_rewards=True
    )
    elapsed = time.perf_counter() - start
    venv.close()

    mode = "stochastic" if args.stochastic else "deterministic"
    print(f"== sbx-fast enjoy: {algo} on {env_id}, {model_path} ==")
    print(f"return      {np.mean(rewards):.1f} ± {np.std(rewards):.1f} over {len(rewards)} episodes ({mode})")
    print(f"episodes    {np.mean(lengths):.0f} steps on average, {sum(lengths) / elapsed:.0f} steps/s")
    return 0


def _read_config(folder: str) -> dict[str, Any]:
    try:
        with open(os.path.join(folder, CONFIG_NAME)) as f:
            config = json.load(f)
    except (OSError, ValueError):
        return {}
    return config if isinstance(config, dict) else {}


# ---------------------------------------------------------------------------------------------
# bench
# ---------------------------------------------------------------------------------------------

# What the suite's SB3 / SBX columns import (the bench extra); sbx_fast itself never imports them.
BENCH_EXTRA = ("torch", "stable_baselines3", "sb3_contrib", "sbx")


def _suite_path() -> str | None:
    """bench/suite.py of the source checkout sbx_fast runs from (editable install), else of the current directory."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for root in (here, os.getcwd()):
        path = os.path.join(root, "bench", "suite.py")
        if os.path.isfile(path):
            return path
    return None


def bench(suite_args: list[str]) -> int:
    """``sbx-fast bench ARGS``: ``python bench/suite.py ARGS`` (the benchmark suite against SB3 and SBX)."""
    import importlib.util

    only_ours = any(a == "--libs=sbx_fast" or (a == "--libs" and suite_args[i + 1 : i + 2] == ["sbx_fast"])
                    for i, a in enumerate(suite_args))  # fmt: skip
    missing = [m for m in BENCH_EXTRA if importlib.util.find_spec(m) is None]
    if missing and not only_ours and not {"-h", "--help"} & set(suite_args):
        raise CliError(
            f"the benchmark needs the bench extra (missing: {', '.join(missing)}): pip install 'sbx_fast[bench]' "
            "(or run sbx_fast alone: sbx-fast bench --libs sbx_fast)"
        )
    path = _suite_path()
    if path is None:
        raise CliError("bench/suite.py not found: the suite runs from a source checkout (pip install -e '.[bench]' there)")
    spec = importlib.util.spec_from_file_location("sbx_fast_bench_suite", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main(suite_args)


# ---------------------------------------------------------------------------------------------
# argument parsing
# ---------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sbx-fast`` and its subcommands."""
    from sbx_fast.version import __version__

    parser = argparse.ArgumentParser(
        prog="sbx-fast",
        description="Train and evaluate JAX-compiled RL agents with Stable-Baselines3's API.",
        epilog="Run `sbx-fast train` for the main job: SAC on Pendulum-v1 with tuned defaults.",
    )
    parser.add_argument("--version", action="version", version=f"sbx_fast {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    algo_help = f"algorithm: {', '.join(ALGOS)} (those sbx_fast exports; default {DEFAULT_ALGO})"

    p = commands.add_parser(
        "train",
        help="train an agent, evaluate it periodically, save the model and logs",
        description="Train an agent, evaluate it periodically (best model kept), save the final model and its logs "
        "(progress.csv, log.txt, evaluations.npz, tensorboard events if tensorboardX is installed) in "
        "LOG_FOLDER/<algo>_<env>_<seed>/, and print a summary. A rerun with the same algo, env and seed replaces it.",
    )
    p.add_argument("--algo", default=DEFAULT_ALGO, help=algo_help)
    p.add_argument("--env", default=DEFAULT_ENV, help="gymnasium environment id (default: %(default)s)")
    p.add_argument("--timesteps", type=int, default=DEFAULT_TIMESTEPS, help="env steps to train for (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed of networks, exploration and envs (default: %(default)s)")
    p.add_argument("--n-envs", type=int, default=1, help="number of parallel training envs (default: %(default)s)")
    p.add_argument(
        "--hyperparams",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="constructor arguments overriding the defaults, values as Python literals, e.g. learning_rate=1e-3 "
        'batch_size=128 train_freq="(1, \'step\')" policy_kwargs="dict(net_arch=[64, 64])"',
    )
    p.add_argument(
        "--eval-freq", type=int, default=None, help="evaluate every this many env steps (default: timesteps // 10; 0 disables)"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=10, help="episodes per evaluation and in the summary (default: %(default)s)"
    )
    p.add_argument("--log-folder", default="logs", help="where run folders are written (default: %(default)s)")
    p.add_argument("--no-progress-bar", dest="progress_bar", action="store_false", help="hide the progress bar")
    p.add_argument(
        "--verbose",
        type=int,
        default=1,
        choices=(0, 1, 2),
        help="0: summary only; 1: training logs and evaluations (default); 2: tracebacks for bad hyperparameters too",
    )
    p.set_defaults(func=train)

    p = commands.add_parser(
        "enjoy",
        help="load a saved model and evaluate it",
        description="Load a saved model (by default the most recently saved run of ALGO on ENV under LOG_FOLDER) "
        "and print its mean ± std return.",
    )
    p.add_argument("--algo", default=None, help=f"{algo_help}; with --model, read from its config.json if there is one")
    p.add_argument("--env", default=None, help=f"gymnasium environment id (default {DEFAULT_ENV}, or the model's)")
    p.add_argument("--model", default=None, help="path of a model zip (default: the latest run's model.zip)")
    p.add_argument("--log-folder", default="logs", help="where runs are looked for without --model (default: %(default)s)")
    p.add_argument("--load-best", action="store_true", help="load the run's best_model.zip instead of model.zip")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes to evaluate (default: %(default)s)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="evaluate on the episodes `train --seed SEED` reports in its summary (default: the run's seed, or 0)",
    )
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of taking the mode")
    p.add_argument("--render", action="store_true", help="show the episodes (needs a display)")
    p.add_argument(
        "--allow-pickle",
        action="store_true",
        help="also load model files of sbx_fast 0.1, whose entries are pickled: unpickling runs code stored in the file, "
        "so only for files you trust (see SECURITY.md)",
    )
    p.set_defaults(func=enjoy)

    from sbx_fast.optimize.cli import add_optimize_command

    add_optimize_command(commands)

    commands.add_parser(
        "bench",
        add_help=False,
        help="the benchmark suite against SB3 and SBX (bench/suite.py; needs the bench extra): sbx-fast bench --help",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sbx-fast`` and ``python -m sbx_fast``.

    :param argv: the arguments (default: ``sys.argv[1:]``).
    :return: the exit status: 0 on success, 2 for a user mistake.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["bench"]:  # everything after it belongs to bench/suite.py's own parser
        try:
            return bench(argv[1:])
        except CliError as e:
            print(f"sbx-fast bench: error: {e}", file=sys.stderr)
            return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except (CliError, SbxFastInputError) as e:
        print(f"sbx-fast {args.command}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `sbx-fast enjoy | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
