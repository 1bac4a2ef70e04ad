"""The command line, the RL Zoo's jobs under one name (the work is in sbx_fast/zoo/):

- ``sbx-fast train``: rl-zoo3's ``train.py`` (hyperparameter files, run folders ``logs/ALGO/ENV_N/``);
  with no options SAC on Pendulum-v1 with the RL Zoo's hyperparameters and a summary (return, env steps/s)
- ``sbx-fast enjoy`` / ``sbx-fast record-video``: run a saved model / record a video of it
- ``sbx-fast tune``: Optuna (rl-zoo3's search spaces, pruning, SQLite or PostgreSQL storage)
- ``sbx-fast plot``: learning curves and aggregate metrics (IQM, optimality gap, ...) of run folders
- ``sbx-fast bench``: the benchmark suite against SB3 and SBX (bench/suite.py of a source checkout)

This module imports only the standard library (and the dependency-free zoo modules) at the top, so that
``--help`` stays quick; JAX and the agents are imported by the command that needs them. User mistakes (an
unknown algorithm or env, bad ``--hyperparams``, a missing model file) end with one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from sbx_fast.common.errors import CliError, SbxFastInputError
from sbx_fast.zoo.args import DEFAULT_ALGO, add_enjoy_arguments, add_train_arguments, given_options
from sbx_fast.zoo.literals import parse_hyperparams  # noqa: F401 (sbx_fast.cli.parse_hyperparams, as before)

# CLI name -> the class name sbx_fast exports. An algorithm is available here as soon as
# ``getattr(sbx_fast, NAME)`` finds it (until then ``--algo NAME`` says it is not available yet);
# an algorithm class sbx_fast lists in ``__all__`` but not here works too, under its lower-cased name.
ALGOS: dict[str, str] = {
    "sac": "SAC",
    "droq": "DroQ",
    "crossq": "CrossQ",
    "tqc": "TQC",
    "td3": "TD3",
    "ddpg": "DDPG",
    "dqn": "DQN",
    "ppo": "PPO",
    "a2c": "A2C",
}


def resolve_algo(name: str) -> type:
    """The algorithm class for a CLI name, looked up in the package so that new algorithms need no change here.

    :param name: a key of ALGOS, or the lower-cased name of any algorithm class sbx_fast exports.
    :return: the class.
    """
    exported = exported_algos()
    cls = exported.get(name.lower())
    if cls is None:
        known = "is not in this version of sbx_fast yet" if name.lower() in ALGOS else "unknown"
        raise CliError(f"algorithm {name!r} {known}: available are {', '.join(exported)}")
    return cls


def exported_algos() -> dict[str, type]:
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


def _setup(args: argparse.Namespace) -> None:
    """What every command does first: --gym-packages, --device (JAX's platform, before JAX loads), --seed -1."""
    import importlib

    for module in getattr(args, "gym_packages", None) or []:
        try:
            importlib.import_module(module)
        except ImportError as e:
            raise CliError(f"--gym-packages {module}: {e}") from None
    device = getattr(args, "device", "auto")
    platforms = {"cpu": "cpu", "cuda": "cuda", "gpu": "cuda", "tpu": "tpu"}
    if device not in ("auto", *platforms) and not device.startswith("cuda:"):
        raise CliError(f"--device must be auto, cpu, cuda (or gpu), got {device!r}")
    if device != "auto" and "jax" not in sys.modules:
        os.environ["JAX_PLATFORMS"] = platforms.get(device.split(":")[0], "cuda")
    if getattr(args, "seed", None) == -1 and args.command in ("train", "tune"):
        import secrets

        args.seed = secrets.randbelow(2**31 - 1)


def _train(args: argparse.Namespace) -> int:
    from sbx_fast.zoo.train import resolve_conf, train

    resolve_conf(args, args.given)
    args.algo = args.algo.lower()
    algo_cls = resolve_algo(args.algo)
    _setup(args)
    for option, value, low in (("--eval-episodes", args.eval_episodes, 1), ("--n-eval-envs", args.n_eval_envs, 1)):
        if value < low:
            raise CliError(f"{option} must be >= {low}, got {value}")
    if args.n_timesteps == 0 or args.n_timesteps < -1:
        raise CliError(f"-n/--n-timesteps must be >= 1, got {args.n_timesteps}")
    if args.n_envs is not None and args.n_envs < 1:
        raise CliError(f"--n-envs must be >= 1, got {args.n_envs}")
    args.uuid_suffix = f"_{__import__('uuid').uuid4()}" if args.uuid else ""
    if args.optimize_hyperparameters:
        from sbx_fast.zoo.tune import tune

        return tune(args, algo_cls)
    return train(args, algo_cls)


def _tune(args: argparse.Namespace) -> int:
    from sbx_fast.zoo.tune import tune

    args.algo = args.algo.lower()
    algo_cls = resolve_algo(args.algo)
    _setup(args)
    return tune(args, algo_cls)


def _saved_model_algos(args: argparse.Namespace) -> dict[str, type]:
    """What enjoy and record-video do first: ``_setup``, check a given ``--algo``; the algorithms a model may be."""
    _setup(args)
    if args.algo is not None:
        resolve_algo(args.algo)
    return exported_algos()


def _enjoy(args: argparse.Namespace) -> int:
    from sbx_fast.zoo.enjoy import enjoy

    return enjoy(args, _saved_model_algos(args))


def _record_video(args: argparse.Namespace) -> int:
    from sbx_fast.zoo.enjoy import record_video

    return record_video(args, _saved_model_algos(args))


def _plot(args: argparse.Namespace) -> int:
    from sbx_fast.zoo.plot import plot

    return plot(args)


def _add_video_arguments(p: argparse.ArgumentParser, algo_help: str) -> None:
    add_enjoy_arguments(p, algo_help, video=True)


class ZooCommand(NamedTuple):
    """One of the RL Zoo's jobs as a subcommand: its name, ``add_arguments(parser, algo_help)``, handler and texts."""

    name: str
    add_arguments: Callable[[argparse.ArgumentParser, str], None]
    func: Callable[[argparse.Namespace], int]
    help: str
    description: str


ZOO_COMMANDS = (
    ZooCommand(
        "train",
        add_train_arguments,
        _train,
        "train an agent with RL Zoo hyperparameters, evaluate it, save the run",
        "Train with the hyperparameters of sbx_fast/zoo/hyperparams/ALGO.yml (or --conf-file), evaluate "
        "periodically (best model kept), and save the run in LOG_FOLDER/ALGO/ENV_N/ (the model ENV.zip, "
        "best_model.zip, evaluations.npz, monitor files, progress.csv; ENV/ holds config.yml, args.yml, "
        "env_kwargs.yml, versions.yml and the VecNormalize statistics). `train --conf-file RUN/ENV/config.yml` "
        "trains that run again.",
    ),
    ZooCommand(
        "tune",
        add_train_arguments,
        _tune,
        "tune hyperparameters with Optuna",
        "Tune with Optuna: rl-zoo3's "
        "search spaces, pruning on intermediate evaluations, SQLite (default) or PostgreSQL storage "
        "shared by several processes; the best hyperparameters written as a hyperparameter file.",
    ),
    ZooCommand(
        "enjoy",
        add_enjoy_arguments,
        _enjoy,
        "run a saved model and print its returns",
        "Load a run's model (the latest run of ALGO on ENV under LOG_FOLDER, or "
        "--model PATH) and run it: -n steps, or --eval-episodes episodes.",
    ),
    ZooCommand(
        "record-video",
        _add_video_arguments,
        _record_video,
        "record a video of a saved model (MP4)",
        "Record -n steps of a run's model as an MP4 (imageio; MuJoCo renders offscreen with MUJOCO_GL=egl or osmesa).",
    ),
)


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

    only_ours = any(
        a == "--libs=sbx_fast" or (a == "--libs" and suite_args[i + 1 : i + 2] == ["sbx_fast"])
        for i, a in enumerate(suite_args)
    )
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


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sbx-fast`` and its subcommands."""
    from sbx_fast.version import __version__

    parser = argparse.ArgumentParser(
        prog="sbx-fast",
        description="Train, tune, evaluate and plot JAX-compiled RL agents with Stable-Baselines3's API and the RL "
        "Zoo's command line.",
        epilog="Run `sbx-fast train` for the main job: SAC on Pendulum-v1 with the RL Zoo's hyperparameters.",
    )
    parser.add_argument("--version", action="version", version=f"sbx_fast {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    algo_help = f"algorithm: {', '.join(ALGOS)} (default {DEFAULT_ALGO})"

    for command in ZOO_COMMANDS:
        p = commands.add_parser(command.name, help=command.help, description=command.description)
        command.add_arguments(p, algo_help)
        p.set_defaults(func=command.func)

    from sbx_fast.zoo.plot_args import add_plot_arguments

    p = commands.add_parser("plot", help="learning curves and aggregate metrics of run folders (PNG + CSV)")
    add_plot_arguments(p)
    p.set_defaults(func=_plot)

    from sbx_fast.optimize.cli import add_optimize_command

    add_optimize_command(commands)

    from sbx_fast.feedback.cli import add_feedback_command

    add_feedback_command(commands)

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
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        args.given = given_options(parser, argv)
        return args.func(args)
    except (CliError, SbxFastInputError) as e:
        print(f"sbx-fast {argv[0] if argv else ''}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `sbx-fast enjoy | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
