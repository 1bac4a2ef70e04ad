"""``sbx-fast plot`` and its metrics: IQM, median, mean, optimality gap, stratified bootstrap intervals,
performance profiles and the probability of improvement against scipy and their definitions (rliable's
formulas; rliable itself does not import here), and the plots of synthetic run folders."""

from __future__ import annotations

import contextlib
import csv
import io
import os

import numpy as np
import pytest
import scipy.stats

from sbx_fast.cli import main
from sbx_fast.zoo import metrics


def test_point_estimates_as_rliable_defines_them():
    rng = np.random.default_rng(0)
    scores = rng.normal(size=(7, 5))
    assert metrics.aggregate_iqm(scores) == pytest.approx(scipy.stats.trim_mean(scores, 0.25, axis=None))
    assert metrics.aggregate_median(scores) == pytest.approx(np.median(scores.mean(axis=0)))
    assert metrics.aggregate_mean(scores) == pytest.approx(scores.mean())
    assert metrics.aggregate_optimality_gap(scores, 0.5) == pytest.approx(0.5 - np.minimum(scores, 0.5).mean())
    # rliable's README example: IQM of 0..9 (per task 10 runs) drops the lowest and highest 2 of each 10
    ten = np.arange(10.0)[:, None]
    assert metrics.aggregate_iqm(ten) == pytest.approx(np.mean(np.arange(2.0, 8.0)))
    assert metrics.aggregate_optimality_gap(np.full((3, 2), 2.0)) == 0.0


def test_stratified_bootstrap_resamples_runs_within_each_task():
    rng = np.random.default_rng(1)
    idx = metrics.stratified_bootstrap_indices(4, 3, 500, rng)
    assert idx.shape == (500, 4, 3) and idx.min() == 0 and idx.max() == 3
    # tasks with constant scores: every resample has the same task means
    scores = np.tile(np.array([0.0, 1.0, 2.0]), (4, 1))
    value, low, high = metrics.interval_estimates(scores, metrics.aggregate_mean, reps=200)
    assert value == low == high == 1.0
    noisy = np.random.default_rng(2).normal(size=(10, 4))
    value, low, high = metrics.interval_estimates(noisy, metrics.aggregate_iqm, reps=1000, seed=3)
    assert low < value < high
    more = np.random.default_rng(2).normal(size=(200, 4))
    _, low2, high2 = metrics.interval_estimates(more, metrics.aggregate_iqm, reps=1000, seed=3)
    assert high2 - low2 < (high - low) / 2  # 20x the runs: about sqrt(20)x narrower


def test_performance_profile_and_probability_of_improvement():
    scores = np.array([[0.1, 0.5], [0.3, 0.9], [0.7, 0.2]])
    profile, low, high = metrics.performance_profile(scores, np.array([0.0, 0.25, 0.6, 1.0]), reps=300)
    np.testing.assert_allclose(profile, [1.0, 4 / 6, 2 / 6, 0.0])
    assert np.all(low <= profile) and np.all(profile <= high)
    rng = np.random.default_rng(4)
    x, y = rng.normal(0.3, 1, size=(8, 3)), rng.normal(0.0, 1, size=(6, 3))
    expected = np.mean([scipy.stats.mannwhitneyu(x[:, t], y[:, t]).statistic / (8 * 6) for t in range(3)])
    value, low, high = metrics.probability_of_improvement(x, y, reps=500)
    assert value == pytest.approx(expected)
    assert low <= value <= high
    same = rng.normal(size=(5, 2))
    assert metrics.probability_of_improvement(same, same, reps=10)[0] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="same tasks"):
        metrics.probability_of_improvement(x, y[:, :2])


def _fake_run(log: str, algo: str, env_id: str, n: int, level: float, seed: int) -> None:
    run = os.path.join(log, algo, f"{env_id}_{n}")
    os.makedirs(os.path.join(run, env_id))
    with open(os.path.join(run, env_id, "args.yml"), "w") as f:
        f.write(f"algo: {algo}\nenv: {env_id}\nseed: {seed}\n")
    rng = np.random.default_rng(seed)
    steps = np.arange(1, 6) * 200
    results = level * steps[:, None] / 1000 + rng.normal(0, 0.05, size=(5, 3))
    np.savez(os.path.join(run, "evaluations.npz"), timesteps=steps, results=results, ep_lengths=np.full((5, 3), 200))
    with open(os.path.join(run, "0.monitor.csv"), "w") as f:
        f.write('#{"t_start": 0, "env_id": "' + env_id + '"}\nr,l,t\n')
        for i in range(5):
            f.write(f"{level * i:.3f},200,{0.5 * (i + 1):.3f}\n")


def test_plot_writes_curves_and_aggregates(tmp_path):
    log = str(tmp_path)
    for i, seed in enumerate((0, 1, 2)):
        for env_id in ("Pendulum-v1", "HalfCheetah-v5"):
            _fake_run(log, "sac", env_id, i + 1, 1.0, seed)
            _fake_run(log, "td3", env_id, i + 1, 0.5, seed + 10)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["plot", "-f", log, "--reps", "200"]) == 0
    assert "12 runs of 2 algorithms on 2 envs" in out.getvalue()
    plots = tmp_path / "plots"
    for name in ("learning_curves", "aggregate_metrics", "performance_profiles"):
        assert (plots / f"{name}.png").stat().st_size > 0
        assert (plots / f"{name}.csv").is_file()
    with open(plots / "aggregate_metrics.csv") as f:
        rows = {(r["metric"], r["algo"]): r for r in csv.DictReader(f)}
    assert float(rows[("IQM", "sac")]["value"]) > float(rows[("IQM", "td3")]["value"])
    assert rows[("IQM", "sac")]["runs"] == "3" and rows[("IQM", "sac")]["envs"] == "2"
    with open(plots / "probability_of_improvement.csv") as f:
        improvement = {(r["x"], r["y"]): float(r["P(x > y)"]) for r in csv.DictReader(f)}
    assert improvement[("sac", "td3")] == 1.0 and improvement[("td3", "sac")] == 0.0
    with open(plots / "learning_curves.csv") as f:
        curve = [r for r in csv.DictReader(f) if r["algo"] == "sac" and r["env"] == "Pendulum-v1"]
    assert [float(r["steps"]) for r in curve] == [200, 400, 600, 800, 1000]
    assert float(curve[-1]["ci95_low"]) <= float(curve[-1]["mean"]) <= float(curve[-1]["ci95_high"])
    # wall time from the monitor files, the training episodes, one env, fixed bounds
    argv = ["plot", "-f", log, "--x-axis", "time", "--source", "train", "--env", "Pendulum-v1", "--reps", "50",
            "--score-bounds", "Pendulum-v1:0:4", "-o", str(tmp_path / "other")]  # fmt: skip
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(argv) == 0
    with open(tmp_path / "other" / "aggregate_metrics.csv") as f:
        mean = next(r for r in csv.DictReader(f) if r["metric"] == "Mean" and r["algo"] == "sac")
    assert float(mean["value"]) == pytest.approx(1.0)  # the last training episode's return 4.0 on bounds 0..4


def test_plot_without_runs_says_so(tmp_path, capsys):
    assert main(["plot", "-f", str(tmp_path)]) == 2
    assert "no runs with evaluations.npz" in capsys.readouterr().err
    assert main(["plot", "-f", str(tmp_path), "--score-bounds", "Pendulum-v1:1"]) == 2
