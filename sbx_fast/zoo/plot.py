"""``sbx-fast plot``: learning curves and aggregate metrics of the RL Zoo's run folders (PNG and CSV).

A run is ``LOG_FOLDER/ALGO/ENV_N/`` (its env id read from ``ENV/args.yml``). Its curve is the mean return of each
evaluation in ``evaluations.npz`` (``--source eval``) or the return of each training episode in its monitor files
(``--source train``), against env steps or wall time (from the monitor files' clock). The runs of one algorithm
on one env (its seeds) are put on a common x grid; the plot shows their mean and a bootstrap confidence band.
A run's score is the mean of its last ``--final-evals`` points; scores are normalized per env (``--score-bounds``,
else the lowest and highest score of all runs on that env) and aggregated over envs and runs with metrics.py.
"""

from __future__ import annotations

import argparse
import csv
import glob
import os
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.common.errors import CliError
from sbx_fast.zoo import metrics
from sbx_fast.zoo.config_file import load_yaml

__all__ = ["Run", "bootstrap_band", "common_grid", "find_runs", "plot", "run_curve"]


@dataclass
class Run:
    """One run folder.

    :param algo: the algorithm's folder name.
    :param env_id: the env id.
    :param path: the run folder.
    """

    algo: str
    env_id: str
    path: str


def find_runs(log_folders: list[str], algos: list[str] | None = None, envs: list[str] | None = None) -> list[Run]:
    """The run folders ``LOG/ALGO/ENV_N`` under the log folders.

    :param log_folders: the folders.
    :param algos: keep only these algorithms (None: all).
    :param envs: keep only these env ids (None: all).
    :return: the runs, sorted.
    """
    runs = []
    for log_folder in log_folders:
        for path in sorted(glob.glob(os.path.join(glob.escape(log_folder), "*", "*_[0-9]*"))):
            if not os.path.isdir(path) or not re.search(r"_\d+(_[0-9a-f-]+)?$", path):
                continue
            algo = os.path.basename(os.path.dirname(path))
            args_files = glob.glob(os.path.join(glob.escape(path), "*", "args.yml"))
            saved = load_yaml(args_files[0]) if len(args_files) == 1 else None
            env_id = saved.get("env") if isinstance(saved, dict) else re.sub(r"_\d+.*$", "", os.path.basename(path))
            if (algos is None or algo in algos) and (envs is None or env_id in envs):
                runs.append(Run(algo, str(env_id), path))
    return runs


def _monitor(path: str) -> np.ndarray | None:
    """``(episodes, 3)``: return, length, wall time of every episode of a run's monitor files, in time order."""
    rows = []
    for file in glob.glob(os.path.join(glob.escape(path), "*monitor.csv")):
        with open(file) as f:
            lines = [line for line in f if not line.startswith("#")]
        for record in csv.DictReader(lines):
            rows.append((float(record["r"]), float(record["l"]), float(record["t"])))
    if not rows:
        return None
    table = np.array(rows)
    return table[np.argsort(table[:, 2], kind="stable")]


def run_curve(run: Run, source: str = "eval", x_axis: str = "steps") -> tuple[np.ndarray, np.ndarray] | None:
    """A run's learning curve.

    :param run: the run.
    :param source: "eval" (evaluations.npz) or "train" (monitor files).
    :param x_axis: "steps" or "time" (seconds, from the monitor files' clock).
    :return: (x, return), or None if the run has no such data.
    """
    monitor = _monitor(run.path)
    if source == "eval":
        file = os.path.join(run.path, "evaluations.npz")
        if not os.path.isfile(file):
            return None
        with np.load(file, allow_pickle=False) as data:
            x, y = data["timesteps"].astype(np.float64), np.mean(data["results"], axis=1)
        if x_axis == "time":
            if monitor is None:
                return None
            x = np.interp(x, np.cumsum(monitor[:, 1]), monitor[:, 2])
        return x, y
    if monitor is None:
        return None
    x = monitor[:, 2] if x_axis == "time" else np.cumsum(monitor[:, 1])
    return x, monitor[:, 0]


def common_grid(curves: list[tuple[np.ndarray, np.ndarray]], points: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """The curves of several runs on one x grid (up to the shortest run), each linearly interpolated.

    :param curves: (x, y) of each run, x increasing.
    :param points: grid points (a run's own x values when all runs share them).
    :return: (grid, ``(runs, points)`` values).
    """
    xs = [c[0] for c in curves]
    if all(len(x) == len(xs[0]) and np.array_equal(x, xs[0]) for x in xs):
        return xs[0], np.stack([c[1] for c in curves])
    end = min(x[-1] for x in xs)
    start = max(x[0] for x in xs)
    grid = np.linspace(start, end, points) if end > start else np.array([end])
    return grid, np.stack([np.interp(grid, x, y) for x, y in curves])


def bootstrap_band(values: np.ndarray, confidence: float, reps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A percentile bootstrap confidence band of the mean over runs at each x.

    :param values: ``(runs, points)``.
    :param confidence: the band's level.
    :param reps: bootstrap resamples.
    :param seed: the seed.
    :return: (lower, upper).
    """
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, values.shape[0], size=(reps, values.shape[0]))
    means = values[idx].mean(axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.percentile(means, [100 * alpha, 100 * (1 - alpha)], axis=0)
    return low, high


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(y) < window:
        return y
    kernel = np.ones(window) / window
    return np.concatenate([y[: window - 1], np.convolve(y, kernel, mode="valid")])


def _bounds(items: list[str] | None) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items or []:
        env_id, sep, rest = item.rpartition(":")
        low_env, sep2, low = env_id.rpartition(":")
        try:
            if not sep or not sep2:
                raise ValueError
            out[low_env] = (float(low), float(rest))
        except ValueError:
            raise CliError(f"--score-bounds {item!r}: expected ENV:LOW:HIGH, e.g. Pendulum-v1:-1500:-150") from None
        if out[low_env][1] == out[low_env][0]:
            raise CliError(f"--score-bounds {item!r}: LOW and HIGH must differ")
    return out


def plot(args: argparse.Namespace) -> int:
    """``sbx-fast plot``.

    :param args: the parsed arguments (see zoo/plot_args.py).
    :return: the exit status.
    """
    if not 0 < args.ci < 100 or args.reps < 1 or args.final_evals < 1 or args.smooth < 1:
        raise CliError("--ci must be in (0, 100); --reps, --final-evals and --smooth must be >= 1")
    runs = find_runs(args.log_folder, args.algos, args.envs)
    curves: dict[tuple[str, str], list[tuple[np.ndarray, np.ndarray]]] = {}
    for run in runs:
        curve = run_curve(run, args.source, args.x_axis)
        if curve is not None and len(curve[0]):
            curves.setdefault((run.algo, run.env_id), []).append(curve)
    if not curves:
        what = "evaluations.npz" if args.source == "eval" else "monitor files"
        raise CliError(f"no runs with {what} under {', '.join(args.log_folder)} (LOG/ALGO/ENV_N/): train some first")
    out = args.output_folder or os.path.join(args.log_folder[0], "plots")
    os.makedirs(out, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    written = _learning_curves(args, curves, out)
    written += _aggregates(args, curves, out)
    print(f"== sbx-fast plot: {sum(len(c) for c in curves.values())} runs of {len({a for a, _ in curves})} algorithms "
          f"on {len({e for _, e in curves})} envs ==")  # fmt: skip
    for path in written:
        print(f"wrote       {path}")
    return 0


def _learning_curves(args: argparse.Namespace, curves: dict, out: str) -> list[str]:
    import matplotlib.pyplot as plt

    envs = sorted({e for _, e in curves})
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.8), squeeze=False)
    rows = []
    for ax, env_id in zip(axes[0], envs, strict=True):
        for algo in sorted({a for a, e in curves if e == env_id}):
            grid, values = common_grid(curves[(algo, env_id)])
            values = np.stack([_smooth(v, args.smooth) for v in values])
            mean = values.mean(axis=0)
            low, high = bootstrap_band(values, args.ci / 100, args.reps, args.seed)
            ax.plot(grid, mean, label=f"{algo} ({values.shape[0]} runs)")
            ax.fill_between(grid, low, high, alpha=0.25)
            rows += [(env_id, algo, values.shape[0], x, m, lo, hi) for x, m, lo, hi in zip(grid, mean, low, high, strict=True)]
        ax.set_title(env_id)
        ax.set_xlabel("env steps" if args.x_axis == "steps" else "wall time (s)")
        ax.set_ylabel("eval return" if args.source == "eval" else "episode return")
        ax.legend(fontsize="small")
    fig.tight_layout()
    png, table = os.path.join(out, "learning_curves.png"), os.path.join(out, "learning_curves.csv")
    fig.savefig(png, dpi=100)
    plt.close(fig)
    _write_csv(table, ["env", "algo", "runs", args.x_axis, "mean", f"ci{args.ci:g}_low", f"ci{args.ci:g}_high"], rows)
    return [png, table]


def _scores(args: argparse.Namespace, curves: dict) -> tuple[dict[str, np.ndarray], list[str]]:
    """algo -> ``(runs, envs)`` normalized final scores, on the envs every algorithm ran (runs: the fewest any
    algorithm has on an env)."""
    final = {key: [float(np.mean(y[-args.final_evals :])) for _, y in runs] for key, runs in curves.items()}
    algos = sorted({a for a, _ in final})
    envs = sorted(e for e in {e for _, e in final} if all((a, e) in final for a in algos))
    bounds = _bounds(args.score_bounds)
    out = {}
    n_runs = {a: min(len(final[(a, e)]) for e in envs) for a in algos} if envs else {}
    for algo in algos:
        columns = []
        for env_id in envs:
            low, high = bounds.get(env_id) or (min(min(final[(a, env_id)]) for a in algos),
                                               max(max(final[(a, env_id)]) for a in algos))  # fmt: skip
            raw = np.array(final[(algo, env_id)][: n_runs[algo]])
            columns.append((raw - low) / (high - low) if high > low else np.ones_like(raw))
        if envs:
            out[algo] = np.stack(columns, axis=1)
    return out, envs


def _aggregates(args: argparse.Namespace, curves: dict, out: str) -> list[str]:
    import matplotlib.pyplot as plt

    scores, envs = _scores(args, curves)
    if not scores:
        return []
    confidence, gamma = args.ci / 100, args.optimality_threshold
    names = {"IQM": metrics.aggregate_iqm, "Median": metrics.aggregate_median, "Mean": metrics.aggregate_mean,
             "Optimality gap": lambda s: metrics.aggregate_optimality_gap(s, gamma)}  # fmt: skip
    rows = []
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 0.6 + 0.5 * len(scores)), squeeze=False)
    for col, (name, fn) in enumerate(names.items()):
        ax = axes[0][col]
        for row, (algo, matrix) in enumerate(sorted(scores.items())):
            value, low, high = metrics.interval_estimates(matrix, fn, args.reps, confidence, args.seed)
            rows.append((name, algo, matrix.shape[0], matrix.shape[1], value, low, high))
            ax.barh(row, high - low, left=low, height=0.6, alpha=0.6)
            ax.plot([value, value], [row - 0.3, row + 0.3], color="black")
        ax.set_yticks(range(len(scores)), sorted(scores) if col == 0 else [""] * len(scores))
        ax.set_title(name)
        ax.set_xlabel("normalized score")
    fig.tight_layout()
    written = [os.path.join(out, "aggregate_metrics.png"), os.path.join(out, "aggregate_metrics.csv")]
    fig.savefig(written[0], dpi=100)
    plt.close(fig)
    _write_csv(written[1], ["metric", "algo", "runs", "envs", "value", f"ci{args.ci:g}_low", f"ci{args.ci:g}_high"], rows)
    written += _profiles(args, scores, out, confidence)
    return written


def _profiles(args: argparse.Namespace, scores: dict[str, np.ndarray], out: str, confidence: float) -> list[str]:
    import matplotlib.pyplot as plt

    taus = np.linspace(0.0, 1.0, 101)
    fig, ax = plt.subplots(figsize=(5, 3.8))
    rows: list[tuple[Any, ...]] = []
    for algo, matrix in sorted(scores.items()):
        profile, low, high = metrics.performance_profile(matrix, taus, args.reps, confidence, args.seed)
        ax.plot(taus, profile, label=algo)
        ax.fill_between(taus, low, high, alpha=0.25)
        rows += [(algo, t, p, lo, hi) for t, p, lo, hi in zip(taus, profile, low, high, strict=True)]
    ax.set_xlabel(r"normalized score $\tau$")
    ax.set_ylabel(r"fraction of runs with score > $\tau$")
    ax.legend(fontsize="small")
    fig.tight_layout()
    written = [os.path.join(out, "performance_profiles.png"), os.path.join(out, "performance_profiles.csv")]
    fig.savefig(written[0], dpi=100)
    plt.close(fig)
    _write_csv(written[1], ["algo", "tau", "fraction", f"ci{args.ci:g}_low", f"ci{args.ci:g}_high"], rows)
    algos = sorted(scores)
    pairs = [(x, y) for x in algos for y in algos if x != y]
    if pairs:
        improvement = [(x, y, *metrics.probability_of_improvement(scores[x], scores[y], args.reps, confidence, args.seed))
                       for x, y in pairs]  # fmt: skip
        path = os.path.join(out, "probability_of_improvement.csv")
        _write_csv(path, ["x", "y", "P(x > y)", f"ci{args.ci:g}_low", f"ci{args.ci:g}_high"], improvement)
        written.append(path)
    return written


def _write_csv(path: str, header: list[str], rows: list[tuple[Any, ...]]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
