"""The options of ``sbx-fast plot`` (kept apart from plot.py, which imports numpy and matplotlib)."""

from __future__ import annotations

import argparse

__all__ = ["add_plot_arguments"]


def add_plot_arguments(p: argparse.ArgumentParser) -> None:
    """``sbx-fast plot``'s options.

    :param p: the subcommand's parser.
    """
    p.description = (
        "Plot the runs under LOG_FOLDER (LOG_FOLDER/ALGO/ENV_N/): the learning curve of each algorithm on each env "
        "(the mean over runs, i.e. seeds, and a bootstrap confidence band; x in env steps or wall time), and the "
        "aggregate metrics over envs and seeds (IQM, median, mean, optimality gap with stratified bootstrap "
        "confidence intervals, performance profiles, probability of improvement). Writes PNG files and the numbers "
        "as CSV in the output folder."
    )
    p.add_argument("-f", "--log-folder", nargs="+", default=["logs"], help="folders of runs (default: %(default)s)")
    p.add_argument("--algo", "--algos", dest="algos", nargs="+", default=None, help="only these algorithms")
    p.add_argument("--env", "--envs", dest="envs", nargs="+", default=None, help="only these env ids")
    p.add_argument("--x-axis", choices=("steps", "time"), default="steps", help="env steps or wall time (s)")
    p.add_argument(
        "--source",
        choices=("eval", "train"),
        default="eval",
        help="eval: evaluations.npz (deterministic evaluations); train: the monitor files' episode "
        "returns (default: %(default)s)",
    )
    p.add_argument("-o", "--output-folder", default=None, help="where the PNG and CSV go (default: LOG_FOLDER/plots)")
    p.add_argument("--ci", type=float, default=95.0, help="confidence level in percent (default: %(default)s)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (default: %(default)s)")
    p.add_argument(
        "--final-evals",
        type=int,
        default=1,
        help="a run's score: the mean of its last this many evaluations (default: %(default)s)",
    )
    p.add_argument(
        "--score-bounds",
        nargs="+",
        default=None,
        metavar="ENV:LOW:HIGH",
        help="normalize an env's scores to (score - LOW) / (HIGH - LOW), e.g. Pendulum-v1:-1500:-150 "
        "(default: the lowest and highest score of the runs on that env)",
    )
    p.add_argument("--optimality-threshold", type=float, default=1.0, help="the optimality gap's target (normalized)")
    p.add_argument("--seed", type=int, default=0, help="the bootstrap's seed (default: %(default)s)")
    p.add_argument("--smooth", type=int, default=1, help="moving average over this many points of a curve")
