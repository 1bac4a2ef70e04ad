"""The neck as the thesis learned it (Fig. 5.8 and Table 4.2), in simulation, in one command (issue 22).

Part 1, the learning curves: success rate against env steps (and wall time) of three ways to learn the neck's
reaching task, each for ``--seeds`` seeds, the policy seeing the pose the fault-tolerant estimator computes from
the 8 sensors (``pose_source="estimator"``), as on the robot:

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

    python bench/neck_experiment.py --budget 30000 --seeds 5
    python bench/neck_experiment.py --budget 600 --seeds 2 --eval-every 300 --eval-episodes 3 --smooth-budget 300 \\
        --out /tmp/neck_tiny        # a smoke run
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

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


def report(records: list[dict[str, Any]], out: Path, args: argparse.Namespace) -> str:
    """The markdown tables (and the plot next to them)."""
    lines = [
        f"# The neck experiment (`python bench/neck_experiment.py {' '.join(args.argv)}`)",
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=int, default=30_000, help="env steps per learning-curve run")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per arm (0, 1, ...)")
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS, help="which ways to learn")
    parser.add_argument("--eval-every", type=int, default=2_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation (held-out targets)")
    parser.add_argument("--smooth-budget", type=int, default=20_000, help="env steps of each gSDE / low-pass run (0: skip)")
    parser.add_argument("--smooth-seeds", type=int, default=3, help="seeds of the gSDE / low-pass runs")
    parser.add_argument("--backend", choices=("cpu", "mjx"), default="cpu", help="cpu: MuJoCo + estimator; mjx: device")
    parser.add_argument("--n-envs", type=int, default=16, help="MJX worlds per run (--backend mjx)")
    parser.add_argument("--out", default="bench/results/neck_experiment", help="output path without suffix")
    args = parser.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else argv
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
    text = report(records, out, args)
    out.with_suffix(".md").write_text(text)
    print(text)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "disable")
    main()
