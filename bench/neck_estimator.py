#!/usr/bin/env python
"""The neck's fault-tolerant pose estimator in simulation, in the shape of thesis Tables 5.1 / 5.2 and Fig. 5.7,
and the feedforward controller alone (thesis 5.2.2).

One command:

    python bench/neck_estimator.py                      # ~2 min on one core
    python bench/neck_estimator.py --seeds 3 --quick    # a smoke run

Writes ``--out`` (default ``bench/results/neck_estimator``) ``.md`` (the tables, the command, the machine)
and ``.jsonl`` (one raw record per measured row). Protocol as the thesis: 200 static poses (random
admissible tension sets, settled), 20 fitting / 180 test poses per seed, 10 seeds; a dynamic trajectory
(40 tension sets, 0.5 s each, rate-limited at 5 N per 30 Hz step) with the estimator fitted on static
poses only; runtime of one estimate and of a batch; error against the number of failed sensors with and
without the fault handling; four failures along the trajectory (Fig. 5.7).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from sbx_fast.envs.neck.estimator import FaultTracker, estimate, fit_fault_tolerant, fit_regressors  # noqa: E402
from sbx_fast.envs.neck.estimator_data import (  # noqa: E402
    SensorFault,
    dynamic_trajectory,
    inject_faults,
    pose_errors,
    random_faults,
    static_poses,
)

RIDGE = 1e-2
TABLE_ROWS = [  # name, degree, ridge, n_fit, sensors
    ("Linear (plain least squares)", 1, 0.0, 20, None),
    ("Polynomial (plain least squares)", 2, 0.0, 20, None),
    ("Linear baseline", 1, RIDGE, 20, None),
    ("Polynomial baseline", 2, RIDGE, 20, None),
    ("Linear (3 sensors)", 1, RIDGE, 20, (0, 1, 2)),
    ("Linear (4 sensors)", 1, RIDGE, 20, (0, 1, 2, 3)),
    ("Polynomial (3 sensors)", 2, RIDGE, 20, (0, 1, 2)),
    ("Polynomial (4 sensors)", 2, RIDGE, 20, (0, 1, 2, 3)),
    ("Polynomial (5 datapoints)", 2, RIDGE, 5, None),
    ("Polynomial (10 datapoints)", 2, RIDGE, 10, None),
    ("Polynomial (40 datapoints)", 2, RIDGE, 40, None),
]


def _pm(x: np.ndarray) -> str:
    return f"{np.mean(x):.2f} +/- {np.std(x):.2f}"


def _split(n: int, n_fit: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    index = np.random.default_rng(seed).permutation(n)
    return index[:n_fit], index[n_fit:]


def static_and_dynamic(data: Any, trajectory: Any, seeds: int) -> list[dict]:
    """Tables 5.1 / 5.2: mean error over the test poses (pooled over seeds) and along the trajectory."""
    records = []
    for name, degree, ridge, n_fit, sensors in TABLE_ROWS:
        used = None
        if sensors is not None:
            used = np.zeros((1, 8), bool)
            used[0, list(sensors)] = True
        static_p, static_o, dyn_p, dyn_o = [], [], [], []
        for seed in range(seeds):
            fit, test = _split(len(data), n_fit, seed)
            fit, test = fit[:n_fit], test[: len(data) - 20]  # always 180 test poses
            model = fit_regressors(data.lengths[fit], data.pose[fit], used, degree, ridge)
            p, o = pose_errors(model.predict(data.lengths[test])[:, 0], data.pose[test])
            static_p.append(p), static_o.append(o)
            p, o = pose_errors(model.predict(trajectory.lengths)[:, 0], trajectory.pose)
            dyn_p.append(p), dyn_o.append(o)
        sp, so, dp, do = (np.concatenate(x) for x in (static_p, static_o, dyn_p, dyn_o))
        records.append(
            dict(
                part="accuracy",
                name=name,
                degree=degree,
                ridge=ridge,
                n_fit=n_fit,
                sensors=list(sensors) if sensors else list(range(8)),
                seeds=seeds,
                static_position_mm=[float(sp.mean()), float(sp.std())],
                static_orientation_deg=[float(so.mean()), float(so.std())],
                dynamic_position_mm=[float(dp.mean()), float(dp.std())],
                dynamic_orientation_deg=[float(do.mean()), float(do.std())],
            )
        )
        print(f"{name:36s} static {_pm(sp)} mm {_pm(so)} deg | dynamic {_pm(dp)} mm {_pm(do)} deg", flush=True)
    return records


def _time(fn: Any, repeats: int) -> float:
    fn()
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def runtime(data: Any, quick: bool) -> list[dict]:
    """Seconds per estimate: one reading, and per reading in a batch of 1000 (numpy; JAX jit batched)."""
    records, repeats = [], 200 if quick else 1000
    fit, test = _split(len(data), 20, 0)
    batch = data.lengths[np.resize(test, 1000)]
    one = data.lengths[test[0]]
    for degree, name in ((1, "Linear"), (2, "Polynomial")):
        est = fit_fault_tolerant(data.lengths[fit], data.pose[fit], degree=degree)
        single = _time(lambda est=est: est.nominal.predict(one), repeats)
        batched = _time(lambda est=est: est.nominal.predict(batch), max(repeats // 50, 5)) / len(batch)
        ft_single = _time(lambda est=est: estimate(est, one), max(repeats // 5, 20))
        ft_batched = _time(lambda est=est: estimate(est, batch), 5) / len(batch)
        broken = inject_faults(batch, [SensorFault(3), SensorFault(6)])
        ft_faulty = _time(lambda est=est, broken=broken: estimate(est, broken), 5) / len(batch)
        row = dict(
            part="runtime",
            name=name,
            single_s=single,
            batched_s=batched,
            fault_tolerant_single_s=ft_single,
            fault_tolerant_batched_s=ft_batched,
            fault_tolerant_batched_two_failures_s=ft_faulty,
        )
        try:
            import jax
            import jax.numpy as jnp

            predict = jax.jit(lambda x, est=est: est.nominal.predict(x, jnp))
            jb = jnp.asarray(batch, jnp.float32)
            row["jax_batched_s"] = _time(lambda p=predict, x=jb: p(x).block_until_ready(), 50) / len(batch)
            j1 = jnp.asarray(one, jnp.float32)
            row["jax_single_s"] = _time(lambda p=predict, x=j1: p(x).block_until_ready(), repeats)
        except ImportError:
            pass
        records.append(row)
        print(
            f"runtime {name}: one {single * 1e6:.1f} us ({1 / single:.0f} Hz), batched {batched * 1e6:.2f} us; "
            f"fault-tolerant one {ft_single * 1e6:.0f} us, batched {ft_batched * 1e6:.1f} us "
            f"(two failures {ft_faulty * 1e6:.1f} us)",
            flush=True,
        )
    return records


def failures(data: Any, seeds: int) -> list[dict]:
    """Error vs number of failed sensors (0..4) on the static test poses, with and without the handling."""
    records = []
    for kinds in (("slack",), ("frozen",), ("noise",), ("slack", "frozen", "noise")):
        for n_failed in range(5):
            handled_p, handled_o, raw_p, raw_o, identified = [], [], [], [], []
            for seed in range(seeds):
                rng = np.random.default_rng(1000 + seed)
                fit, test = _split(len(data), 20, seed)
                est = fit_fault_tolerant(data.lengths[fit], data.pose[fit])
                readings = []
                truth = np.zeros((len(test), 8), bool)
                for row, i in enumerate(test):
                    faults = random_faults(rng, n_failed, kinds)
                    # a frozen sensor reads what it read at another pose (where the neck was when it froze)
                    frozen = data.lengths[fit[rng.integers(len(fit))]]
                    readings.append(inject_faults(data.lengths[i : i + 1], faults, rng, frozen)[0])
                    truth[row, [f.sensor for f in faults]] = True
                readings = np.array(readings)
                out = estimate(est, readings)
                p, o = pose_errors(out.pose, data.pose[test])
                handled_p.append(p), handled_o.append(o)
                p, o = pose_errors(est.nominal.predict(readings)[:, 0], data.pose[test])
                raw_p.append(p), raw_o.append(o)
                identified.append(np.all(out.failed == truth, axis=1))
            hp, ho, rp, ro, ident = (np.concatenate(x) for x in (handled_p, handled_o, raw_p, raw_o, identified))
            records.append(
                dict(
                    part="failures",
                    kinds=list(kinds),
                    n_failed=n_failed,
                    seeds=seeds,
                    handled_position_mm=[float(hp.mean()), float(hp.std()), float(np.median(hp))],
                    handled_orientation_deg=[float(ho.mean()), float(ho.std()), float(np.median(ho))],
                    unhandled_position_mm=[float(rp.mean()), float(rp.std()), float(np.median(rp))],
                    unhandled_orientation_deg=[float(ro.mean()), float(ro.std()), float(np.median(ro))],
                    identified=float(ident.mean()),
                )
            )
            print(
                f"{'+'.join(kinds):18s} {n_failed} failed: handled {_pm(hp)} mm {_pm(ho)} deg | without "
                f"{_pm(rp)} mm {_pm(ro)} deg | found exactly {ident.mean():.2f}",
                flush=True,
            )
    return records


FIG_5_7 = [
    SensorFault(5, "slack", 20),
    SensorFault(1, "frozen", 150),
    SensorFault(4, "slack", 300),
    SensorFault(2, "noise", 450),
]


def trajectory_with_failures(data: Any, trajectory: Any, seeds: int) -> list[dict]:
    """Fig. 5.7: four failures along the trajectory, the tracker's detections and its error per segment."""
    records = []
    onsets = [f.start for f in FIG_5_7] + [len(trajectory)]
    for seed in range(seeds):
        fit, _ = _split(len(data), 20, seed)
        est = fit_fault_tolerant(data.lengths[fit], data.pose[fit])
        readings = inject_faults(trajectory.lengths, FIG_5_7, np.random.default_rng(seed))
        tracker, poses, failed = FaultTracker(est), [], []
        for reading in readings:
            poses.append(tracker(reading))
            failed.append(tracker.failed.copy())
        failed = np.array(failed)
        p, o = pose_errors(np.array(poses), trajectory.pose)
        rp, ro = pose_errors(est.nominal.predict(readings)[:, 0], trajectory.pose)
        detected = {
            int(f.sensor): (int(np.argmax(failed[:, f.sensor])) if failed[:, f.sensor].any() else None) for f in FIG_5_7
        }
        segments = [
            dict(
                steps=[a, b],
                handled_position_mm=float(p[a:b].mean()),
                handled_orientation_deg=float(o[a:b].mean()),
                unhandled_position_mm=float(rp[a:b].mean()),
                unhandled_orientation_deg=float(ro[a:b].mean()),
            )
            for a, b in zip([0, *onsets[:-1]], onsets, strict=True)
        ]
        wrong = sorted(set(np.flatnonzero(failed.any(0)).tolist()) - {f.sensor for f in FIG_5_7})
        records.append(
            dict(part="trajectory_failures", seed=seed, detected_at=detected, false_alarms=wrong, segments=segments)
        )
        print(f"seed {seed}: onsets {[(f.sensor, f.kind, f.start) for f in FIG_5_7]} detected {detected} wrong {wrong}")
    return records


def feedforward(episodes: int) -> list[dict]:
    """The feedforward controller alone: success rate and final errors on the env's targets."""
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.envs.neck.feedforward import FeedforwardController, fit_inverse, invert_linear_estimator

    calibration = static_poses(n=20, seed=1)
    models = {
        "pseudo-inverse of the linear estimator": invert_linear_estimator(
            calibration.lengths, calibration.pose, calibration.forces
        ),
        "linear inverse model": fit_inverse(calibration.pose, calibration.forces, 1),
        "polynomial inverse model": fit_inverse(calibration.pose, calibration.forces, 2),
    }
    records = []
    for source in ("simulator", "estimator"):
        env = gym.make("sbx_fast/TendonNeck-v0", pose_source=source)
        for name, inverse in models.items():
            controller = FeedforwardController(inverse)
            success, true_success, position, orientation, seconds = [], [], [], [], []
            for episode in range(episodes):
                obs, _ = env.reset(seed=100 + episode)
                done, steps = False, 0
                while not done:
                    obs, _, terminated, truncated, info = env.step(controller(obs, env).astype(np.float32))
                    done, steps = terminated or truncated, steps + 1
                success.append(info["is_success"])
                true_success.append(info["true_is_success"])
                position.append(1000 * info["true_position_error"])
                orientation.append(np.rad2deg(info["true_orientation_error"]))
                seconds.append(steps / 30.0)
            records.append(
                dict(
                    part="feedforward",
                    pose_source=source,
                    inverse=name,
                    episodes=episodes,
                    success_rate=float(np.mean(success)),
                    true_success_rate=float(np.mean(true_success)),
                    final_position_mm=[float(np.mean(position)), float(np.std(position))],
                    final_orientation_deg=[float(np.mean(orientation)), float(np.std(orientation))],
                )
            )
            print(
                f"feedforward ({name}, pose from the {source}): success {np.mean(success):.2f} "
                f"(true {np.mean(true_success):.2f}), "
                f"final error {_pm(np.array(position))} mm {_pm(np.array(orientation))} deg",
                flush=True,
            )
    return records


def _header(*columns: str) -> list[str]:
    return ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]


def report(records: list[dict], command: str) -> str:
    """The markdown report (tables in the thesis' shape)."""
    acc = [r for r in records if r["part"] == "accuracy"]
    lines = [
        "# The neck's pose estimator in simulation (thesis 5.1, Tables 5.1 / 5.2, Fig. 5.7) and the feedforward alone",
        "",
        f"Command: `{command}`  ",
        f"Machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, "
        f"numpy {np.__version__}  ",
        "Errors: mean +/- standard deviation over the test poses of all seeds (position: Euclidean, mm; orientation: "
        "geodesic angle, degrees). Ridge: Tikhonov weight on the standardized features (the estimator's default 1e-2).",
        "",
        "## Tables 5.1 / 5.2: accuracy (20 fitting / 180 test static poses; dynamic: the trajectory, fitted on static poses)",
        "",
        *_header(
            "model",
            "ridge",
            "fit poses",
            "static position (mm)",
            "static orientation (deg)",
            "dynamic position (mm)",
            "dynamic orientation (deg)",
        ),
    ]
    for r in acc:
        cells = [
            f"{r[k][0]:.2f} +/- {r[k][1]:.2f}"
            for k in ("static_position_mm", "static_orientation_deg", "dynamic_position_mm", "dynamic_orientation_deg")
        ]
        lines.append(f"| {r['name']} | {r['ridge']:g} | {r['n_fit']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Thesis, real neck: linear 0.3 mm / 0.3 deg static, 1.7 / 0.8 dynamic; "
        "polynomial 0.2 / 0.1 static, 1.6 / 0.5 dynamic.",
        "",
    ]
    lines += ["## Runtime per estimate (the thesis: about 0.2 ms, 5000 Hz, for the polynomial)", ""]
    lines += [
        *_header(
            "model",
            "one reading",
            "batched (per reading)",
            "JAX jit, one",
            "JAX jit, batched",
            "fault-tolerant, one",
            "fault-tolerant, batched",
            "fault-tolerant, batched, 2 failures",
        ),
    ]
    for r in (r for r in records if r["part"] == "runtime"):
        us = lambda k, r=r: f"{r[k] * 1e6:.2f} us" if k in r else "n/a"  # noqa: E731
        lines.append(
            f"| {r['name']} | {us('single_s')} ({1 / r['single_s']:.0f} Hz) | {us('batched_s')} | {us('jax_single_s')} | "
            f"{us('jax_batched_s')} | {us('fault_tolerant_single_s')} | {us('fault_tolerant_batched_s')} | "
            f"{us('fault_tolerant_batched_two_failures_s')} |"
        )
    lines += ["", "## Error vs number of failed sensors (static test poses), with and without the fault handling", ""]
    lines += [
        *_header(
            "faults",
            "failed",
            "with handling: position (mm)",
            "orientation (deg)",
            "without: position (mm)",
            "orientation (deg)",
            "failed set found exactly",
        ),
    ]
    for r in (r for r in records if r["part"] == "failures"):
        h, ho, u, uo = (
            r["handled_position_mm"],
            r["handled_orientation_deg"],
            r["unhandled_position_mm"],
            r["unhandled_orientation_deg"],
        )
        lines.append(
            f"| {'+'.join(r['kinds'])} | {r['n_failed']} | {h[0]:.2f} (median {h[2]:.2f}) | "
            f"{ho[0]:.2f} (median {ho[2]:.2f}) | "
            f"{u[0]:.1f} (median {u[2]:.1f}) | {uo[0]:.1f} (median {uo[2]:.1f}) | {r['identified']:.2f} |"
        )
    traj = [r for r in records if r["part"] == "trajectory_failures"]
    if traj:
        lines += [
            "",
            "## Fig. 5.7: four failures along the trajectory (FaultTracker; errors per segment, mean over seeds)",
            "",
        ]
        onsets = ", ".join(f"sensor {f.sensor} {f.kind} at step {f.start}" for f in FIG_5_7)
        lines += [
            f"Failures: {onsets}. Detected at (per seed): " + "; ".join(str(r["detected_at"]) for r in traj) + ". "
            f"False alarms: {[r['false_alarms'] for r in traj]}.",
            "",
        ]
        lines += [
            "| steps | with handling: position (mm) | orientation (deg) | without: position (mm) | orientation (deg) |",
            "| --- | --- | --- | --- | --- |",
        ]
        for k, seg in enumerate(traj[0]["segments"]):
            mean = lambda key, k=k: np.mean([r["segments"][k][key] for r in traj])  # noqa: E731
            lines.append(
                f"| {seg['steps'][0]}-{seg['steps'][1]} | {mean('handled_position_mm'):.2f} | "
                f"{mean('handled_orientation_deg'):.2f} | "
                f"{mean('unhandled_position_mm'):.1f} | {mean('unhandled_orientation_deg'):.1f} |"
            )
    ff = [r for r in records if r["part"] == "feedforward"]
    if ff:
        lines += ["", "## The feedforward alone (thesis 5.2.2; inverse models from the estimator's 20 calibration poses)", ""]
        lines += [
            *_header(
                "inverse model",
                "pose from",
                "success (as measured)",
                "success (true pose)",
                "final position error (mm)",
                "final orientation error (deg)",
            ),
        ]
        for r in ff:
            lines.append(
                f"| {r['inverse']} | {r['pose_source']} | {r['success_rate']:.2f} | {r['true_success_rate']:.2f} | "
                f"{r['final_position_mm'][0]:.1f} +/- {r['final_position_mm'][1]:.1f} | "
                f"{r['final_orientation_deg'][0]:.1f} +/- {r['final_orientation_deg'][1]:.1f} |"
            )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10, help="random fitting / test splits (thesis: 10)")
    parser.add_argument(
        "--episodes", type=int, default=100, help="episodes of the feedforward alone, per model and pose source"
    )
    parser.add_argument("--quick", action="store_true", help="fewer timing repeats and episodes (a smoke run)")
    parser.add_argument("--out", default="bench/results/neck_estimator", help="output path without extension")
    args = parser.parse_args()
    command = "python " + " ".join(sys.argv)
    start = time.time()
    data = static_poses(n=200, seed=1)
    trajectory = dynamic_trajectory(n_waypoints=40, hold_steps=15)
    records = static_and_dynamic(data, trajectory, args.seeds)
    records += runtime(data, args.quick)
    records += failures(data, args.seeds)
    records += trajectory_with_failures(data, trajectory, min(args.seeds, 3))
    records += feedforward(10 if args.quick else args.episodes)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out + ".jsonl", "w") as f:
        for r in records:
            f.write(json.dumps({**r, "command": command}) + "\n")
    with open(args.out + ".md", "w") as f:
        f.write(report(records, command))
    print(f"wrote {args.out}.md and .jsonl in {time.time() - start:.0f} s")


if __name__ == "__main__":
    main()
