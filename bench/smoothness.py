#!/usr/bin/env python
"""Smooth exploration, the thesis's Table 4.1 in miniature: SAC's return and the continuity cost of its training actions.

Configurations (SAC, net_arch [256, 256], batch 256, train_freq (1, "episode") and gradient_steps -1 as the RL
Zoo's gSDE configurations: one training phase at the end of each episode, as many updates as steps collected; so
the gSDE matrices are resampled at the start of each episode and every sde_sample_freq steps, not at every step):

  unstructured  use_sde=False: fresh Gaussian noise at every step (SAC's squashed Gaussian)
  gsde8         use_sde=True, sde_sample_freq=8 (log_std_init -3, SB3's default for the SAC family)
  gsde64        use_sde=True, sde_sample_freq=64
  none          no exploration noise: the training actions are the deterministic policy's (tanh of the mean), through
                a bench-local subclass that overrides ``_sample_action`` (and drops the training call's prefetched
                action, a sample); SAC still learns its entropy-regularized policy, it just never acts on its noise

Every configuration takes ``--learning-starts`` uniform random actions first; the training continuity cost
``C = 100 * mean(((a_{t+1} - a_t) / (high - low))^2)`` (sbx_fast's ``rollout/continuity_cost``, per env, not across
episode ends) is measured on the actions sent to the env after that warm-up. At the end: the deterministic policy's
return over ``--eval-episodes`` episodes (separately seeded env) and its continuity cost. The table gives mean and
standard error over seeds. Each run is its own process (one thread, pinned to a core when ``--jobs`` > 1).

    python bench/smoothness.py --steps 3000 --seeds 0 --configs gsde8,unstructured --learning-starts 1000   # a smoke run
    python bench/smoothness.py --steps 100000 --seeds 0,1,2 --jobs 2          # the real one (see bench/RESULTS.md)
    python bench/smoothness.py --report bench/results/smoothness.jsonl        # the table of runs already made

Needs gymnasium[mujoco] for HalfCheetah-v5 (``--env`` picks another Box env).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

TAG = "@@SMOOTH "
CONFIGS = ("unstructured", "gsde8", "gsde64", "none")
LABEL = {
    "unstructured": "unstructured Gaussian",
    "gsde8": "gSDE-8",
    "gsde64": "gSDE-64",
    "none": "no noise (deterministic)",
}


def make_model(config: str, env: Any, seed: int, learning_starts: int, net_arch: list[int]) -> Any:
    from sbx_fast import SAC

    class DeterministicSAC(SAC):
        """SAC whose training actions are the deterministic policy's (after the uniform warm-up)."""

        def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1):
            self._prefetched_action = None  # the training call's prefetched action is a sample: not used
            if self.num_timesteps < learning_starts:
                return super()._sample_action(learning_starts, action_noise, n_envs)
            unscaled, _ = self.predict(self._last_obs, deterministic=True)
            scaled = self.policy.scale_action(unscaled)
            return self.policy.unscale_action(scaled), scaled

    common = dict(
        learning_starts=learning_starts,
        batch_size=256,
        train_freq=(1, "episode"),
        gradient_steps=-1,
        seed=seed,
        verbose=0,
        policy_kwargs=dict(net_arch=net_arch),
    )
    if config == "unstructured":
        return SAC("MlpPolicy", env, use_sde=False, **common)
    if config in ("gsde8", "gsde64"):
        return SAC("MlpPolicy", env, use_sde=True, sde_sample_freq=int(config[4:]), **common)
    if config == "none":
        return DeterministicSAC("MlpPolicy", env, use_sde=False, **common)
    raise ValueError(f"unknown configuration {config!r}; choose from {', '.join(CONFIGS)}")


def worker(args: argparse.Namespace, config: str, seed: int) -> dict[str, Any]:
    import gymnasium as gym

    from sbx_fast.common.evaluation import evaluate_policy
    from sbx_fast.common.monitor import Monitor

    t0 = time.perf_counter()
    net_arch = [int(x) for x in args.net_arch.split(",")]
    model = make_model(config, gym.make(args.env), seed, args.learning_starts, net_arch)
    model.learn(total_timesteps=args.learning_starts)  # the uniform warm-up (its actions are not counted)
    model._continuity.reset()
    model.learn(total_timesteps=args.steps - args.learning_starts, reset_num_timesteps=False)
    train_cost = model._continuity.mean()
    train_s = time.perf_counter() - t0
    eval_env = Monitor(gym.make(args.env))
    eval_env.reset(seed=10_000 + seed)
    mean, std, eval_cost = evaluate_policy(
        model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True, return_continuity_cost=True
    )
    return dict(
        config=config,
        env=args.env,
        seed=seed,
        steps=args.steps,
        learning_starts=args.learning_starts,
        final_return=float(mean),
        final_return_std=float(std),
        train_continuity_cost=float(train_cost),
        eval_continuity_cost=float(eval_cost),
        train_s=train_s,
    )


def run_one(args: argparse.Namespace, config: str, seed: int, cores: queue.Queue | None) -> dict[str, Any] | None:
    """One run in its own process, pinned to a core taken from ``cores`` (given back when it ends)."""
    core = cores.get() if cores is not None else None
    try:
        cmd = [sys.executable, os.path.abspath(__file__), "--worker", config, str(seed), "--env", args.env]
        cmd += ["--steps", str(args.steps), "--learning-starts", str(args.learning_starts)]
        cmd += ["--eval-episodes", str(args.eval_episodes), "--net-arch", args.net_arch]
        env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        env.setdefault("JAX_PLATFORMS", "cpu")
        if env["JAX_PLATFORMS"] == "cpu":
            env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, preexec_fn=pin)
        for line in proc.stdout.splitlines():
            if line.startswith(TAG):
                record = json.loads(line[len(TAG) :])
                print(
                    f"  {config:12s} seed {seed}: return {record['final_return']:8.1f}, training C "
                    f"{record['train_continuity_cost']:.3f}, eval C {record['eval_continuity_cost']:.3f} "
                    f"({record['train_s']:.0f} s)",
                    flush=True,
                )
                return record
        print(f"  {config} seed {seed} failed:\n{proc.stderr[-3000:]}", file=sys.stderr, flush=True)
        return None
    finally:
        if cores is not None:
            cores.put(core)


def mean_se(values: list[float]) -> str:
    if not values:
        return "-"
    m = statistics.fmean(values)
    if len(values) < 2:
        return f"{m:.3g}"
    se = statistics.stdev(values) / math.sqrt(len(values))
    return f"{m:.3g} ± {se:.2g}"


def report(runs: list[dict[str, Any]], header: str) -> str:
    lines = [
        header,
        "",
        "| exploration | seeds | final return | training continuity cost C | evaluation C | training time [s] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for config in CONFIGS:
        rs = [r for r in runs if r["config"] == config]
        if not rs:
            continue
        lines.append(
            f"| {LABEL[config]} | {len(rs)} | {mean_se([r['final_return'] for r in rs])} "
            f"| {mean_se([r['train_continuity_cost'] for r in rs])} | {mean_se([r['eval_continuity_cost'] for r in rs])} "
            f"| {statistics.fmean(r['train_s'] for r in rs):.0f} |"
        )
    lines += ["", "Mean ± standard error over seeds; C = 100 * mean(((a_{t+1} - a_t) / (high - low))^2) within episodes."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="HalfCheetah-v5")
    p.add_argument("--configs", default=",".join(CONFIGS), help=f"subset of {','.join(CONFIGS)}")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", type=int, default=100_000, help="env steps per run, warm-up included")
    p.add_argument("--learning-starts", type=int, default=10_000, help="uniform random steps first (RL Zoo's value)")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--net-arch", default="256,256")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each pinned to its own core")
    p.add_argument("--out", default="bench/results/smoothness.jsonl", help="JSON lines of the runs (+ .md table)")
    p.add_argument("--report", metavar="JSONL", help="only write the table of these runs")
    p.add_argument("--worker", nargs=2, metavar=("CONFIG", "SEED"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        print(TAG + json.dumps(worker(args, args.worker[0], int(args.worker[1]))), flush=True)
        return 0
    if args.report:
        with open(args.report) as f:
            runs = [json.loads(line) for line in f if line.strip()]
        out_prefix = os.path.splitext(args.report)[0]
        header = next((r["header"] for r in reversed(runs) if "header" in r), "# Smoothness of SAC's exploration")
    else:
        if args.learning_starts >= args.steps:
            p.error("--learning-starts must be below --steps")
        usable = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        cores: queue.Queue | None = None
        if args.jobs > 1 and len(usable) >= args.jobs:
            cores = queue.Queue()
            for core in usable[: args.jobs]:
                cores.put(core)
        command = "python bench/smoothness.py " + " ".join(sys.argv[1:] if argv is None else argv)
        header = (
            f"# Smoothness of SAC's exploration on {args.env}\n\nCommand: `{command}` ({os.cpu_count()} cores, "
            f"{args.jobs} runs at a time, one thread each; {args.steps} env steps per run, {args.learning_starts} "
            f"of them uniform warm-up; train_freq (1, episode), gradient_steps -1; net_arch [{args.net_arch}])"
        )
        todo = [(c, int(s)) for s in args.seeds.split(",") for c in args.configs.split(",")]
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        runs = []
        with ThreadPoolExecutor(max_workers=args.jobs) as pool, open(args.out, "w") as f:
            futures = [pool.submit(run_one, args, c, s, cores) for c, s in todo]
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
    return 0 if runs else 1


if __name__ == "__main__":
    sys.exit(main())
