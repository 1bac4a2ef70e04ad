"""``sbx-fast feedback``: the rating page for learning a gait from a person's ratings (thesis 6.3).

``sbx_fast.cli`` registers the command with ``add_feedback_command``; everything else is here (the standard
library at import, Flask, Optuna and MuJoCo when the command runs).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from typing import Any

from sbx_fast.common.errors import CliError
from sbx_fast.optimize.cli import add_cmaes_arguments, check_storage

__all__ = ["add_feedback_command", "feedback_command", "load_robot"]


def add_feedback_command(commands: Any) -> argparse.ArgumentParser:
    """
    Add ``feedback`` to the ``sbx-fast`` subcommands.

    :param commands: the ``add_subparsers()`` object of the main parser
    :return: the command's parser
    """
    p = commands.add_parser(
        "feedback",
        help="learn a gait from human ratings in a web page (CMA-ES over the oscillators, thesis 6.3)",
        description="Serve a web page that shows each trial of the oscillators (a video of the simulated env, or "
        "the robot itself with --robot), with five rating buttons (-2..2): a click ends the trial and tells the "
        "rating to CMA-ES (Optuna ask/tell, population 10). The study lives in --storage: stop with Ctrl-C and run "
        "the same command again to resume. Rendering without a display: MUJOCO_GL=osmesa (or egl).",
    )
    add_cmaes_arguments(
        p,
        population_size=10,
        population_default="10, the thesis'",
        storage_default="sqlite:///LOG_FOLDER/feedback/feedback.db",
        study_default="feedback_ENV_SEED",
        log_folder_help="videos and the default storage go here",
    )
    p.add_argument("--trial-seconds", type=float, default=3.0, help="simulated trial length (s) (default: %(default)s)")
    p.add_argument("--width", type=int, default=320, help="video width (default: %(default)s)")
    p.add_argument("--height", type=int, default=240, help="video height (default: %(default)s)")
    p.add_argument("--fps", type=float, default=20.0, help="video frames per second (default: %(default)s)")
    p.add_argument("--video-format", default="mp4", choices=["mp4", "webm"], help="video format (default: %(default)s)")
    p.add_argument(
        "--robot",
        default=None,
        help="run the trials on a robot instead of videos: MODULE:FUNCTION, a function of no arguments that returns an "
        "object with read_observation() and write_action(action) (optionally start_trial(), end_trial(), measured()); "
        "'sim' is the env itself run in real time",
    )
    p.add_argument("--rate-hz", type=float, default=60.0, help="--robot: control rate (default: %(default)s)")
    p.add_argument(
        "--max-trial-seconds", type=float, default=30.0, help="--robot: a trial stops after this long (default: %(default)s)"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: %(default)s)")
    p.add_argument("--port", type=int, default=5000, help="port (0: any free one) (default: %(default)s)")
    p.set_defaults(func=feedback_command)
    return p


def load_robot(spec: str) -> Any:
    """
    The robot named by ``--robot MODULE:FUNCTION``: ``FUNCTION()`` of the imported ``MODULE``.

    :raises CliError: when the module, the function or the robot's methods are missing
    """
    module_name, _, function_name = spec.partition(":")
    if not module_name or not function_name:
        raise CliError(f"--robot takes MODULE:FUNCTION (or 'sim'), got {spec!r}")
    try:
        factory = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as e:
        raise CliError(f"--robot {spec}: {e}") from None
    robot = factory()
    for name in ("read_observation", "write_action"):
        if not callable(getattr(robot, name, None)):
            raise CliError(f"--robot {spec} returned a {type(robot).__name__}, which has no {name}() method")
    return robot


def _check(args: argparse.Namespace) -> None:
    for name in ("trial_seconds", "fps", "rate_hz", "max_trial_seconds"):
        if not getattr(args, name) > 0:
            raise CliError(f"--{name.replace('_', '-')} must be positive, got {getattr(args, name)}")
    if args.population_size < 2:
        raise CliError(f"--population-size must be at least 2 (the thesis: 10), got {args.population_size}")
    if not 0 <= args.port < 65536:
        raise CliError(f"--port must be in 0..65535, got {args.port}")


def feedback_command(args: argparse.Namespace) -> int:
    """``sbx-fast feedback``: build the runner and the session, serve the page until Ctrl-C."""
    _check(args)
    if args.robot is None and "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "osmesa"  # before MuJoCo is imported: no display, render in software
    try:
        import flask  # noqa: F401
        import optuna  # noqa: F401
    except ImportError as e:
        missing = f"sbx-fast feedback needs the feedback extra ({e.name} is missing)"
        raise CliError(f"{missing}: pip install 'sbx_fast[feedback]'") from None
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401  (registers the ids)
    from sbx_fast.feedback.app import create_app, serve
    from sbx_fast.feedback.runners import RobotRunner, SimRobot, SimulatedRunner
    from sbx_fast.feedback.session import FeedbackSession
    from sbx_fast.oscillators import OscillatorPolicy

    safe_env = args.env.replace("/", "-")
    folder = os.path.join(args.log_folder, "feedback")
    os.makedirs(folder, exist_ok=True)
    storage = args.storage or f"sqlite:///{os.path.join(folder, 'feedback.db')}"
    check_storage(storage)
    study_name = args.study_name or f"feedback_{safe_env}_{args.seed}"
    # the simulated trial's length; the simulated robot's episodes outlast a trial; a real robot's env gives the geometry
    options: dict[str, Any] = {"episode_seconds": args.trial_seconds}
    if args.robot is not None:
        options = {"episode_seconds": 10 * args.max_trial_seconds} if args.robot == "sim" else {}
    try:
        env = gym.make(args.env, **options)
    except (gym.error.Error, TypeError) as e:
        raise CliError(f"cannot make env {args.env!r} (with {options}): {e}") from None
    try:
        oscillator = OscillatorPolicy.for_env(env, gait=args.gait).oscillator
        if args.robot is None:
            video_dir = os.path.join(folder, f"{study_name}_videos")
            runner: Any = SimulatedRunner(
                env, oscillator, video_dir, args.width, args.height, args.fps, args.video_format, args.seed
            )
        else:
            robot = SimRobot(env, seed=args.seed) if args.robot == "sim" else load_robot(args.robot)
            runner = RobotRunner(robot, oscillator, args.rate_hz, args.max_trial_seconds)
        session = FeedbackSession(runner, oscillator, storage, study_name, args.seed, args.population_size, args.start)
        if args.robot is None:
            session.begin()  # the first video is ready when the page opens (a robot waits for the page)
    except (ValueError, RuntimeError) as e:
        raise CliError(str(e)) from None
    resumed = f", resuming {session.n_rated} rated trials" if session.n_rated else ""
    print(f"study {study_name} in {storage}{resumed}; {oscillator.n_params} parameters ({', '.join(oscillator.param_names)})")

    def ready(url: str) -> None:
        print(f"open {url} in a browser (Ctrl-C stops; run the same command again to resume)", flush=True)

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt  # SIGTERM (kill, systemd) stops as Ctrl-C does: the running trial is stopped

    signal.signal(signal.SIGTERM, interrupt)
    try:
        serve(create_app(session), args.host, args.port, ready)
    except KeyboardInterrupt:  # Werkzeug's serve_forever ends quietly on it too
        pass
    except OSError as e:
        raise CliError(f"cannot listen on {args.host}:{args.port}: {e}") from None
    finally:
        session.close()
    print(f"stopped after {session.n_rated} rated trials in {storage}; best: {session.best()}", file=sys.stderr)
    return 0
