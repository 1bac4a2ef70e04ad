#!/usr/bin/env python
"""Sample efficiency of the SAC family: evaluation return against env steps (and against training wall time).

Configurations (batch 256, net_arch [256, 256] for actor and critic, learning_starts 1000, train_freq 1,
everything else at each algorithm's defaults):

  sac_utd1     SAC, gradient_steps 1
  sac_utd20    SAC, gradient_steps 20
  droq_utd20   DroQ (its defaults: gradient_steps 20, policy_delay 20, dropout 0.01, layer norm, mean actor loss)
  crossq_utd1  CrossQ (policy_delay 3, BatchRenorm, no target network), critic net_arch [256, 256] instead of
               its default [1024, 1024] so that it costs what the others cost on a small machine
  tqc_utd1     TQC (25 quantiles, 2 critics, 2 dropped per net)

Each run is its own process (one thread, pinned when ``--jobs`` > 1) that trains with ``learn()`` and, every
``--eval-freq`` env steps, evaluates the deterministic policy on a separately seeded env (``--eval-episodes``
episodes). Evaluation time is left out of the wall time. Runs go to a JSON-lines file, one line per run; the
parent then writes a markdown table (final return, mean and spread over seeds; env steps each configuration
needed to reach SAC (UTD 1)'s final mean return; training wall time) and, if matplotlib is installed, a PNG
per env with the mean and min-max band over seeds against env steps and against wall time.

    python bench/sample_efficiency.py --envs Pendulum-v1 --steps 5000 --seeds 0,1,2 --jobs 2
    python bench/sample_efficiency.py --envs HalfCheetah-v5 --steps 20000 --eval-freq 2000
    python bench/sample_efficiency.py --report bench/results/sample_efficiency_pendulum.jsonl   # table + plot only

Runs that reuse results: ``--append`` keeps the lines already in ``--out`` and runs only the missing
(config, env, seed) triples. JAX_PLATFORMS chooses the device (cpu unless set). Needs only sbx_fast
(+ matplotlib for the plot, + gymnasium[mujoco] for the MuJoCo envs).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

TAG = "@@RUN "
NET_ARCH = [256, 256]
LEARNING_STARTS = 1000
CONFIGS = ("sac_utd1", "sac_utd20", "droq_utd20", "crossq_utd1", "tqc_utd1")
REFERENCE = "sac_utd1"


def make_model(config: str, env: Any, seed: int) -> Any:
    """The model of one configuration (see the module docstring)."""
    import sbx_fast

    common = dict(learning_starts=LEARNING_STARTS, batch_size=256, train_freq=1, seed=seed, verbose=0)
    net = dict(net_arch=NET_ARCH)
    table: dict[str, tuple[Any, dict[str, Any]]] = {
        "sac_utd1": (sbx_fast.SAC, dict(gradient_steps=1, policy_kwargs=net)),
        "sac_utd20": (sbx_fast.SAC, dict(gradient_steps=20, policy_kwargs=net)),
        "droq_utd20": (sbx_fast.DroQ, dict(policy_kwargs=net)),
        "crossq_utd1": (sbx_fast.CrossQ, dict(gradient_steps=1, policy_kwargs=net)),
        "tqc_utd1": (sbx_fast.TQC, dict(gradient_steps=1, policy_kwargs=net)),
    }
    cls, kwargs = table[config]
    return cls("MlpPolicy", env, **common, **kwargs)


def worker(config: str, env_id: str, seed: int, steps: int, eval_freq: int, eval_episodes: int) -> dict[str, Any]:
    """Train one run, evaluating every ``eval_freq`` env steps; returns its learning curve."""
    import gymnasium as gym

    from sbx_fast.common.callbacks import BaseCallback
    from sbx_fast.common.evaluation import evaluate_policy

    eval_env = gym.make(env_id)
    eval_env.reset(seed=10_000 + seed)
    curve: list[dict[str, float]] = []

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.train_s = 0.0
            self.t_last = time.perf_counter()

        def _on_training_start(self) -> None:
            self.t_last = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_freq == 0:
                self.train_s += time.perf_counter() - self.t_last
                mean, std = evaluate_policy(self.model, eval_env, n_eval_episodes=eval_episodes, deterministic=True)
                curve.append(dict(steps=self.num_timesteps, ret=float(mean), ret_std=float(std), train_s=self.train_s))
                self.t_last = time.perf_counter()
            return True

    model = make_model(config, gym.make(env_id), seed)
    model.learn(total_timesteps=steps, callback=Evaluate())
    return dict(config=config, env=env_id, seed=seed, steps=steps, curve=curve)


def run_one(config: str, env_id: str, seed: int, args: argparse.Namespace, cores: queue.Queue | None) -> dict[str, Any] | None:
    """One run in its own process, pinned to a core taken from ``cores`` (given back when it ends)."""
    core = cores.get() if cores is not None else None
    try:
        return _run_one(config, env_id, seed, args, core)
    finally:
        if cores is not None:
            cores.put(core)


def _run_one(config: str, env_id: str, seed: int, args: argparse.Namespace, core: int | None) -> dict[str, Any] | None:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", config, env_id, str(seed)]
    cmd += ["--steps", str(args.steps), "--eval-freq", str(args.eval_freq), "--eval-episodes", str(args.eval_episodes)]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.setdefault("JAX_PLATFORMS", "cpu")
    if env["JAX_PLATFORMS"] == "cpu":
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    else:
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # several runs share one GPU
    pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, preexec_fn=pin)
    for line in proc.stdout.splitlines():
        if line.startswith(TAG):
            record = json.loads(line[len(TAG) :])
            record["process_s"] = time.perf_counter() - t0
            record["platform"] = env["JAX_PLATFORMS"]
            print(
                f"  {config:12s} {env_id:16s} seed {seed}: final {record['curve'][-1]['ret']:8.1f} "
                f"({record['curve'][-1]['train_s']:.0f} s training)",
                flush=True,
            )
            return record
    print(f"  {config} {env_id} seed {seed} failed:\n{proc.stderr[-3000:]}", file=sys.stderr, flush=True)
    return None


def steps_to_reach(curve: list[dict[str, float]], target: float) -> int | None:
    """First evaluated env step count whose return is at least ``target``."""
    return next((int(p["steps"]) for p in curve if p["ret"] >= target), None)


def report(runs: list[dict[str, Any]], header: str) -> str:
    """Markdown table: per env and configuration, final return over seeds, steps to SAC (UTD 1)'s final return."""
    lines = [header, ""]
    lines.append(
        "| env | config | seeds | final return (mean ± std) | min .. max | env steps to reach "
        "SAC UTD 1's final mean (median over seeds) | training wall time [s] (mean) |"
    )
    lines.append("| --- | --- | --- | --- | --- | --- | --- |")
    for env_id in sorted({r["env"] for r in runs}):
        by_config = {c: [r for r in runs if r["env"] == env_id and r["config"] == c] for c in CONFIGS}
        ref = by_config.get(REFERENCE) or []
        target = statistics.mean(r["curve"][-1]["ret"] for r in ref) if ref else None
        for config, rs in by_config.items():
            if not rs:
                continue
            finals = [r["curve"][-1]["ret"] for r in rs]
            spread = statistics.stdev(finals) if len(finals) > 1 else 0.0
            reach = [steps_to_reach(r["curve"], target) for r in rs] if target is not None else []
            reached = sorted(s for s in reach if s is not None)
            if not reach:
                reach_cell = "-"
            elif len(reached) * 2 > len(reach):  # a median exists among the seeds that reached it
                reach_cell = f"{statistics.median(reach if len(reached) == len(reach) else reached):.0f}"
                reach_cell += f" ({len(reached)}/{len(reach)} seeds reached it)"
            else:
                reach_cell = f"not reached by most seeds ({len(reached)}/{len(reach)})"
            wall = statistics.mean(r["curve"][-1]["train_s"] for r in rs)
            lines.append(
                f"| {env_id} | {config} | {len(rs)} | {statistics.mean(finals):.1f} ± {spread:.1f} | "
                f"{min(finals):.1f} .. {max(finals):.1f} | {reach_cell} | {wall:.0f} |"
            )
    if any(REFERENCE not in {r["config"] for r in runs if r["env"] == e} for e in {r["env"] for r in runs}):
        lines.append("\n(no SAC UTD 1 runs for some env: its steps-to-reach column is empty)")
    return "\n".join(lines)


def plot(runs: list[dict[str, Any]], path_prefix: str) -> list[str]:
    """One PNG per env (``<prefix>.png`` if there is one env): mean and min-max band over seeds against env steps
    and against training wall time."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError:
        print("matplotlib is not installed: no plot", file=sys.stderr)
        return []
    written = []
    for env_id in sorted({r["env"] for r in runs}):
        fig, (ax_steps, ax_wall) = plt.subplots(1, 2, figsize=(12, 4.5))
        for config in CONFIGS:
            rs = [r for r in runs if r["env"] == env_id and r["config"] == config]
            if not rs:
                continue
            n = min(len(r["curve"]) for r in rs)
            steps = np.array([p["steps"] for p in rs[0]["curve"][:n]])
            rets = np.array([[p["ret"] for p in r["curve"][:n]] for r in rs])
            walls = np.array([[p["train_s"] for p in r["curve"][:n]] for r in rs]).mean(axis=0)
            label = f"{config} ({len(rs)} seeds)"
            (line,) = ax_steps.plot(steps, rets.mean(axis=0), label=label)
            ax_steps.fill_between(steps, rets.min(axis=0), rets.max(axis=0), alpha=0.2, color=line.get_color())
            ax_wall.plot(walls, rets.mean(axis=0), label=label, color=line.get_color())
            ax_wall.fill_between(walls, rets.min(axis=0), rets.max(axis=0), alpha=0.2, color=line.get_color())
        ax_steps.set_xlabel("env steps")
        ax_wall.set_xlabel("training wall time [s] (mean over seeds)")
        for ax in (ax_steps, ax_wall):
            ax.set_ylabel("evaluation return (deterministic)")
            ax.grid(alpha=0.3)
        ax_steps.legend(fontsize=8)
        fig.suptitle(f"sbx_fast SAC family on {env_id}: mean and min-max over seeds")
        fig.tight_layout()
        n_envs = len({r["env"] for r in runs})
        path = f"{path_prefix}.png" if n_envs == 1 else f"{path_prefix}_{env_id.split('-')[0].lower()}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def machine_header(args: argparse.Namespace) -> str:
    import platform
    from importlib.metadata import version

    cmd = " ".join([os.path.basename(sys.executable), "bench/sample_efficiency.py", *sys.argv[1:]])
    versions = ", ".join(f"{n} {version(n)}" for n in ("jax", "flax", "optax", "gymnasium"))
    return (
        f"# Sample efficiency of the SAC family\n\nCommand: `{cmd}`  \n"
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"JAX_PLATFORMS={os.environ.get('JAX_PLATFORMS', 'cpu')}, {args.jobs} runs at a time (one thread each); "
        f"{versions}.  \nEvaluation: {args.eval_episodes} deterministic episodes every {args.eval_freq} env steps; "
        f"net_arch {NET_ARCH}, batch 256, learning_starts {LEARNING_STARTS}, train_freq 1."
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--configs", default=",".join(CONFIGS), help=f"subset of {','.join(CONFIGS)}")
    p.add_argument("--envs", default="Pendulum-v1", help="comma-separated gymnasium ids (default Pendulum-v1)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    p.add_argument("--steps", type=int, default=5000, help="env steps per run (default 5000)")
    p.add_argument("--eval-freq", type=int, default=500, help="env steps between evaluations (default 500)")
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each pinned to its own core (default 1)")
    p.add_argument("--out", default="bench/results/sample_efficiency.jsonl", help="JSON lines of the runs")
    p.add_argument("--append", action="store_true", help="keep the runs already in --out; run only missing ones")
    p.add_argument("--report", metavar="JSONL", help="only write the table and plot of these runs")
    p.add_argument("--worker", nargs=3, metavar=("CONFIG", "ENV", "SEED"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        config, env_id, seed = args.worker
        result = worker(config, env_id, int(seed), args.steps, args.eval_freq, args.eval_episodes)
        print(TAG + json.dumps(result), flush=True)
        return 0

    if args.report:
        with open(args.report) as f:
            runs = [json.loads(line) for line in f if line.strip()]
        out_prefix = os.path.splitext(args.report)[0]
        headers = [r["header"] for r in runs if "header" in r]  # the header of the command that made the runs
        header = headers[-1] if headers else f"# Sample efficiency of the SAC family (runs of `{args.report}`)"
    else:
        runs = []
        if args.append and os.path.exists(args.out):
            with open(args.out) as f:
                runs = [json.loads(line) for line in f if line.strip()]
        done = {(r["config"], r["env"], r["seed"]) for r in runs}
        todo = [
            (c, e, int(s))
            for e in args.envs.split(",")
            for s in args.seeds.split(",")
            for c in args.configs.split(",")
            if (c, e, int(s)) not in done
        ]
        usable = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        cores: queue.Queue | None = None
        if args.jobs > 1 and len(usable) >= args.jobs:
            cores = queue.Queue()
            for core in usable[: args.jobs]:
                cores.put(core)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with ThreadPoolExecutor(max_workers=args.jobs) as pool, open(args.out, "a" if args.append else "w") as f:
            futures = [pool.submit(run_one, c, e, s, args, cores) for c, e, s in todo]
            header = machine_header(args)
            for fut in futures:
                record = fut.result()
                if record is not None:
                    record["header"] = header
                    runs.append(record)
                    f.write(json.dumps(record) + "\n")
                    f.flush()
        out_prefix = os.path.splitext(args.out)[0]
    table = report(runs, header)
    print("\n" + table)
    with open(out_prefix + ".md", "w") as f:
        f.write(table + "\n")
    for path in plot(runs, out_prefix):
        print("plot:", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
