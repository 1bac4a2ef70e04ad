#!/usr/bin/env python
"""The tendon-driven neck in simulation (thesis chapters 4 and 5), one subcommand each:

    estimator   the fault-tolerant pose estimator (thesis 5.1, Tables 5.1 / 5.2, Fig. 5.7) and the feedforward
                controller alone (5.2.2): static and dynamic accuracy, runtime per estimate, error against failed
                sensors with and without the handling (``results/neck_estimator.*``)
    experiment  the neck as the thesis learned it (Fig. 5.8, Table 4.2): success rate against env steps and wall
                time for SAC from scratch, SAC + HER and feedforward + residual SAC, the estimator in the loop
                (``--backend mjx``: the MJX neck on the device driver); gSDE against the 2 Hz low-pass filter
                (``results/neck_experiment.*``)

    python bench/neck.py estimator                       # ~2 min on one core
    python bench/neck.py estimator --seeds 3 --quick     # a smoke run
    python bench/neck.py experiment --budget 30000 --seeds 5
    python bench/neck.py experiment --budget 600 --seeds 2 --eval-every 300 --eval-episodes 3 --smooth-budget 300 \\
        --out /tmp/neck_tiny                             # a smoke run

``estimator`` (bench/neck_estimator.py before) writes ``--out`` (default ``bench/results/neck_estimator``) ``.md``
(the tables, the command, the machine) and ``.jsonl`` (one raw record per measured row). Protocol as the thesis:
200 static poses (random admissible tension sets, settled), 20 fitting / 180 test poses per seed, 10 seeds; a dynamic
trajectory (40 tension sets, 0.5 s each, rate-limited at 5 N per 30 Hz step) with the estimator fitted on static
poses only; runtime of one estimate and of a batch (JAX on the CPU unless ``JAX_PLATFORMS`` says otherwise); error
against the number of failed sensors with and without the fault handling; four failures along the trajectory
(Fig. 5.7).

``experiment`` (bench/neck_experiment.py before, issue 22). Part 1, the learning curves: success rate against env
steps (and wall time) of three ways to learn the neck's reaching task, each for ``--seeds`` seeds, the policy seeing
the pose the fault-tolerant estimator computes from the 8 sensors (``pose_source="estimator"``), as on the robot:

- ``scratch``: SAC on ``sbx_fast/TendonNeck-v0``;
- ``her``: SAC + ``HerReplayBuffer`` (future, 4 sampled goals, the continuity cost kept in the relabelled rewards)
  on its goal-conditioned form;
- ``residual``: SAC learning a delta on top of the feedforward controller (``ResidualAction`` over
  ``FeedforwardController``, the inverse model fitted on the estimator's 20 calibration poses).

Every ``--eval-every`` env steps the deterministic policy runs ``--eval-episodes`` episodes on held-out targets; a
success is the estimated pose within tolerance at the end (the env's ``is_success``, what the robot knows) and,
reported beside it, the true pose within tolerance. ``--backend mjx`` trains ``scratch`` and ``her`` on the MJX neck
with the device driver (``--n-envs`` worlds; the MJX neck observes its true pose: no estimator there) and evaluates
on the CPU env with the true pose, which observes the same layout.

Part 2, gSDE against the 2 Hz low-pass filter (thesis Table 4.2): SAC with gSDE, and SAC whose actions go through a
2 Hz second-order Butterworth filter (``LowPassAction``), trained ``--smooth-budget`` steps each; along an
evaluation trajectory (the same held-out targets, one after the other) the position and orientation error of the
true pose at each episode's end and the continuity cost (``sbx_fast.common.continuity``) of the actions the env
received.

Writes ``<out>.jsonl`` (one record per run, with its curve), ``<out>.md`` (the tables) and ``<out>.png`` (the plot).
Runs on the CPU as it is; on the GPU machine (bench/README.md "On the GPU machine": the mujoco and mujoco-mjx wheels
in ``.whl/``) with ``--backend mjx``. The thesis on the robot: feedforward + RL 90% success in about 15 minutes, 8x
faster than from scratch (about 2 h); HER about half of scratch.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# numpy only: neither imports JAX, so that ``estimator`` can default JAX to the CPU before anything does
from sbx_fast.envs.neck.estimator import FaultTracker, estimate, fit_fault_tolerant, fit_regressors  # noqa: E402
from sbx_fast.envs.neck.estimator_data import (  # noqa: E402
    SensorFault,
    dynamic_trajectory,
    inject_faults,
    pose_errors,
    random_faults,
    static_poses,
)

# ==================================================================================================
# estimator: the fault-tolerant pose estimator and the feedforward alone
# ==================================================================================================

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


def estimator_report(records: list[dict], command: str) -> str:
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


# ==================================================================================================
# experiment: learning the neck (Fig. 5.8, Table 4.2)
# ==================================================================================================

ARMS = ("scratch", "her", "residual")
SMOOTHING = ("gsde", "lowpass")
EVAL_SEED = 10_000  # held-out targets: the eval episodes' reset seeds


# --------------------------------------------------------------------------------------------------
# Envs and models
# --------------------------------------------------------------------------------------------------


def make_env(arm: str, pose_source: str = "estimator", lowpass: bool = False) -> Any:
    """One neck env for ``arm`` (a gymnasium env, with its Monitor)."""
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401 (registers the ids)
    from sbx_fast.common.monitor import Monitor

    env = gym.make("sbx_fast/TendonNeck-v0", pose_source=pose_source, goal_conditioned=arm == "her")
    if arm == "residual":
        from sbx_fast.envs.neck.estimator_data import static_poses
        from sbx_fast.envs.neck.feedforward import FeedforwardController, fit_inverse
        from sbx_fast.envs.residual import ResidualAction

        data = static_poses(n=20, seed=1)  # the estimator's own calibration poses, never the targets' table
        env = ResidualAction(env, FeedforwardController(fit_inverse(data.pose, data.forces)))
    if lowpass:
        from sbx_fast.envs.lowpass import LowPassAction

        env = LowPassAction(env, cutoff_hz=2.0)
    return Monitor(env)


def make_model(arm: str, seed: int, backend: str, n_envs: int, use_sde: bool = False, lowpass: bool = False) -> Any:
    """SAC for ``arm`` on its env (the host driver on CPU MuJoCo, the device driver on MJX)."""
    from sbx_fast import SAC, HerReplayBuffer

    kwargs: dict[str, Any] = {"seed": seed, "verbose": 0, "use_sde": use_sde}
    if arm == "her":
        kwargs["replay_buffer_class"] = HerReplayBuffer
        kwargs["replay_buffer_kwargs"] = {"n_sampled_goal": 4, "goal_selection_strategy": "future", "copy_info_dict": True}
        kwargs["learning_starts"] = 300  # past the first episodes' ends (150 steps at most)
    policy = "MultiInputPolicy" if arm == "her" else "MlpPolicy"
    if backend == "mjx":
        from sbx_fast.envs.neck.mjx_env import TendonNeckMJX

        env = TendonNeckMJX(goal_conditioned=arm == "her")
        if arm == "her":  # every world past its first episode's end (150 steps at most)
            kwargs["learning_starts"] = 160 * n_envs
        # One update per env step, as on the CPU: the curves compare per env step.
        model = SAC(policy, env, n_envs=n_envs, gradient_steps=n_envs, **kwargs)
        model.device_chunk_steps = 250
        return model
    return SAC(policy, make_env(arm, lowpass=lowpass), **kwargs)


# --------------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------------


def run_episodes(model: Any, env: Any, n: int) -> dict[str, Any]:
    """``n`` deterministic episodes on held-out targets: success (estimated and true), final true errors, and the
    actions the neck received (for the continuity cost)."""
    estimated, true, position, orientation, actions, starts = [], [], [], [], [], []
    for episode in range(n):
        obs, _ = env.reset(seed=EVAL_SEED + episode)
        done, first = False, True
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            actions.append(np.asarray(info.get("filtered_action", info.get("env_action", action)), np.float64).reshape(-1))
            starts.append(first)
            first, done = False, terminated or truncated
        estimated.append(bool(info["is_success"]))
        true.append(bool(info.get("true_is_success", info["is_success"])))
        position.append(1000.0 * float(info.get("true_position_error", info.get("position_error", np.nan))))
        orientation.append(np.rad2deg(float(info.get("true_orientation_error", info.get("orientation_error", np.nan)))))
    return {
        "success": float(np.mean(estimated)),
        "true_success": float(np.mean(true)),
        "position_mm": float(np.mean(position)),
        "orientation_deg": float(np.mean(orientation)),
        "actions": np.asarray(actions),
        "starts": np.asarray(starts),
    }


def learning_curve(arm: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train one seed of ``arm`` for ``args.budget`` env steps, evaluating every ``args.eval_every``."""
    from sbx_fast.common.callbacks import BaseCallback

    model = make_model(arm, seed, args.backend, args.n_envs)
    eval_env = make_env(arm, pose_source="estimator" if args.backend == "cpu" else "simulator")
    curve: list[dict[str, float]] = []
    clock = {"eval": 0.0, "start": time.perf_counter(), "next": args.eval_every}

    def evaluate(steps: int) -> None:
        began = time.perf_counter()
        result = run_episodes(model, eval_env, args.eval_episodes)
        train_seconds = began - clock["start"] - clock["eval"]
        clock["eval"] += time.perf_counter() - began
        keys = ("success", "true_success", "position_mm", "orientation_deg")
        curve.append({"timesteps": steps, "seconds": train_seconds, **{k: result[k] for k in keys}})

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= clock["next"]:
                clock["next"] += args.eval_every
                evaluate(self.num_timesteps)
            return True

    evaluate(0)
    model.learn(args.budget, callback=Evaluate())
    if curve[-1]["timesteps"] < model.num_timesteps:
        evaluate(model.num_timesteps)
    return {"part": "curve", "arm": arm, "seed": seed, "backend": args.backend, "curve": curve}


def smoothness(kind: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """gSDE or the 2 Hz low-pass filter: train, then the errors and continuity cost along the eval trajectory."""
    from sbx_fast.common.continuity import continuity_cost

    lowpass = kind == "lowpass"
    model = make_model("scratch", seed, "cpu", 1, use_sde=not lowpass, lowpass=lowpass)
    began = time.perf_counter()
    model.learn(args.smooth_budget)
    seconds = time.perf_counter() - began
    result = run_episodes(model, make_env("scratch", lowpass=lowpass), args.eval_episodes)
    actions, starts = result.pop("actions"), result.pop("starts")
    cost = continuity_cost(actions, episode_starts=starts)
    # The thesis' Table 4.2 form: the mean absolute change of the (normalized) action between steps of an episode.
    pairs = ~starts[1:]
    mean_abs = float(np.abs(np.diff(actions, axis=0))[pairs].mean()) if pairs.any() else float("nan")
    return {
        "part": "smoothness",
        "kind": kind,
        "seed": seed,
        "seconds": seconds,
        "continuity_cost": cost,
        "mean_abs_action_change": mean_abs,
        **result,
    }


# --------------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------------


def mean_ci(values: Any) -> tuple[float, float]:
    """Mean and the half-width of its 95% t-interval over seeds (0 for one seed)."""
    from scipy import stats

    values = np.asarray(values, np.float64)
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return float("nan"), float("nan")
    if len(values) < 2:
        return float(values.mean()), 0.0
    return float(values.mean()), float(stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values)))


def steps_to(curve: list[dict[str, float]], level: float, key: str = "success") -> tuple[float, float]:
    """(env steps, training seconds) of the first evaluation at or above ``level``; nan if never."""
    for point in curve:
        if point[key] >= level:
            return point["timesteps"], point["seconds"]
    return float("nan"), float("nan")


def experiment_report(records: list[dict[str, Any]], out: Path, args: argparse.Namespace) -> str:
    """The markdown tables (and the plot next to them)."""
    lines = [
        f"# The neck experiment (`python bench/neck.py experiment {' '.join(args.argv)}`)",
        "",
        f"backend {args.backend}, budget {args.budget} env steps, {args.eval_episodes} eval episodes every "
        f"{args.eval_every} steps; means over seeds with 95% t-intervals; 'never' counts the seeds that did not "
        "reach 90%.",
        "",
        "| arm | seeds | final success | final true success | steps to 90% | seconds to 90% | never |",
        "|---|---|---|---|---|---|---|",
    ]
    for arm in ARMS:
        runs = [r for r in records if r["part"] == "curve" and r["arm"] == arm]
        if not runs:
            continue
        final = mean_ci([r["curve"][-1]["success"] for r in runs])
        final_true = mean_ci([r["curve"][-1]["true_success"] for r in runs])
        reach = [steps_to(r["curve"], 0.9) for r in runs]
        steps, seconds = mean_ci([s for s, _ in reach]), mean_ci([t for _, t in reach])
        never = sum(not np.isfinite(s) for s, _ in reach)
        lines.append(
            f"| {arm} | {len(runs)} | {final[0]:.2f} ± {final[1]:.2f} | {final_true[0]:.2f} ± {final_true[1]:.2f} | "
            f"{steps[0]:.0f} ± {steps[1]:.0f} | {seconds[0]:.0f} ± {seconds[1]:.0f} | {never} |"
        )
    smooth = [r for r in records if r["part"] == "smoothness"]
    if smooth:
        lines += [
            "",
            f"gSDE vs the 2 Hz low-pass filter ({args.smooth_budget} env steps each; thesis Table 4.2: similar accuracy, "
            "continuity cost 0.20 gSDE vs 0.38 low-pass; C is sbx_fast.common.continuity's, 100 x the mean squared "
            "normalized change):",
            "",
            "| smoothing | seeds | position error (mm) | orientation error (deg) | continuity cost C | mean abs action "
            "change | success |",
            "|---|---|---|---|---|---|---|",
        ]
        for kind in SMOOTHING:
            runs = [r for r in smooth if r["kind"] == kind]
            if runs:
                keys = ("position_mm", "orientation_deg", "continuity_cost", "mean_abs_action_change")
                cells = [mean_ci([r[k] for r in runs]) for k in keys]
                success = mean_ci([r["true_success"] for r in runs])
                text = " | ".join(f"{m:.3g} ± {h:.2g}" for m, h in cells)
                lines.append(f"| {kind} | {len(runs)} | {text} | {success[0]:.2f} ± {success[1]:.2f} |")
    plot(records, out.with_suffix(".png"))
    lines += ["", f"![success rate against env steps and wall time]({out.with_suffix('.png').name})", ""]
    return "\n".join(lines)


def plot(records: list[dict[str, Any]], path: Path) -> None:
    """Success rate against env steps and against training seconds: mean over seeds and its 95% band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for arm in ARMS:
        runs = [r["curve"] for r in records if r["part"] == "curve" and r["arm"] == arm]
        if not runs:
            continue
        n = min(len(c) for c in runs)
        success = np.array([[p["success"] for p in c[:n]] for c in runs])
        band = np.array([mean_ci(success[:, i]) for i in range(n)])
        for ax, key in zip(axes, ("timesteps", "seconds"), strict=True):
            x = np.mean([[p[key] for p in c[:n]] for c in runs], axis=0)
            ax.plot(x, band[:, 0], label=f"{arm} ({len(runs)} seeds)")
            ax.fill_between(x, np.clip(band[:, 0] - band[:, 1], 0, 1), np.clip(band[:, 0] + band[:, 1], 0, 1), alpha=0.2)
    for ax, label in zip(axes, ("env steps", "training seconds"), strict=True):
        ax.axhline(0.9, color="gray", lw=0.5, ls="--")
        ax.set_xlabel(label)
        ax.set_ylabel("success rate (estimated pose)")
        ax.set_ylim(-0.02, 1.02)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ==================================================================================================
# the command line
# ==================================================================================================


def run_estimator(args: argparse.Namespace) -> None:
    """``estimator``: every table, then the records and the report under ``--out``."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")  # the runtime table's JAX column: jit on the CPU, as before
    command = args.command_line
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
        f.write(estimator_report(records, command))
    print(f"wrote {args.out}.md and .jsonl in {time.time() - start:.0f} s")


def run_experiment(args: argparse.Namespace) -> None:
    """``experiment``: the learning curves and the smoothing runs, one record each as it ends, then the report."""
    if args.backend == "mjx" and "residual" in args.arms:
        print("residual: the feedforward wrapper is a gymnasium wrapper, trained on the CPU env", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    records: list[dict[str, Any]] = []
    jobs = [("curve", arm, seed) for seed in range(args.seeds) for arm in args.arms]
    if args.smooth_budget > 0:
        jobs += [("smoothness", kind, seed) for seed in range(args.smooth_seeds) for kind in SMOOTHING]
    with open(out.with_suffix(".jsonl"), "w") as log:
        for part, name, seed in jobs:
            began = time.perf_counter()
            if part == "curve":
                backend = "cpu" if name == "residual" else args.backend
                record = learning_curve(name, seed, argparse.Namespace(**{**vars(args), "backend": backend}))
                last = record["curve"][-1]
                summary = f"success {last['success']:.2f} (true {last['true_success']:.2f})"
            else:
                record = smoothness(name, seed, args)
                summary = f"{record['position_mm']:.1f} mm, {record['orientation_deg']:.1f} deg"
                summary += f", continuity cost {record['continuity_cost']:.3f}"
            print(f"{part} {name} seed {seed}: {summary} [{time.perf_counter() - began:.0f} s]", flush=True)
            records.append(record)
            log.write(json.dumps(record) + "\n")
            log.flush()
    text = experiment_report(records, out, args)
    out.with_suffix(".md").write_text(text)
    print(text)


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = commands.add_parser(
        "estimator", help="the pose estimator's accuracy, runtime and fault handling; the feedforward alone"
    )
    p.add_argument("--seeds", type=int, default=10, help="random fitting / test splits (thesis: 10)")
    p.add_argument("--episodes", type=int, default=100, help="episodes of the feedforward alone, per model and pose source")
    p.add_argument("--quick", action="store_true", help="fewer timing repeats and episodes (a smoke run)")
    p.add_argument("--out", default="bench/results/neck_estimator", help="output path without extension")
    p.set_defaults(func=run_estimator)

    p = commands.add_parser("experiment", help="learning the neck: scratch, HER, residual; gSDE against the low-pass")
    p.add_argument("--budget", type=int, default=30_000, help="env steps per learning-curve run")
    p.add_argument("--seeds", type=int, default=5, help="seeds per arm (0, 1, ...)")
    p.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS, help="which ways to learn")
    p.add_argument("--eval-every", type=int, default=2_000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation (held-out targets)")
    p.add_argument("--smooth-budget", type=int, default=20_000, help="env steps of each gSDE / low-pass run (0: skip)")
    p.add_argument("--smooth-seeds", type=int, default=3, help="seeds of the gSDE / low-pass runs")
    p.add_argument("--backend", choices=("cpu", "mjx"), default="cpu", help="cpu: MuJoCo + estimator; mjx: device")
    p.add_argument("--n-envs", type=int, default=16, help="MJX worlds per run (--backend mjx)")
    p.add_argument("--out", default="bench/results/neck_experiment", help="output path without suffix")
    p.set_defaults(func=run_experiment)

    args = parser.parse_args(argv)
    args.argv = argv[1:]  # the subcommand's own options, for the experiment's report
    args.command_line = "python bench/neck.py " + " ".join(argv)
    args.func(args)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "disable")
    main()
