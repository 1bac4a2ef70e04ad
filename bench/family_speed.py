#!/usr/bin/env python
"""Gradient steps/s of the SAC family at UTD 1, 5 and 20: sbx_fast against SBX (sbx-rl), measured side by side.

On a shared, noisy CPU the load changes from one minute to the next, so the libraries are not timed in
separate runs: one process per (algorithm, UTD) builds the sbx_fast model and the SBX model (same
hyperparameters), warms both up (learning_starts + 50 env steps: buffer filled, everything compiled), then
alternates timed ``learn()`` chunks of the same number of env steps between them, ``--chunks`` times each,
the order flipping every round. Reported: the median over chunks of env steps/s and gradient steps/s (a chunk
includes its env steps, action selection and logging), and the ratio sbx_fast / SBX of the medians.

Pendulum-v1, batch 256, learning_starts 1000, train_freq 1, seed 0, everything else at each algorithm's
defaults unless listed:

  sac     SAC, net_arch [256, 256]
  tqc     TQC, net_arch [256, 256] (25 quantiles, 2 critics, 2 dropped per net)
  crossq  CrossQ with net_arch [256, 256] for actor and critic (the issue's benchmark setting; CrossQ's
          default critic is [1024, 1024]), policy_delay 3, BatchRenorm
  droq    sbx_fast's DroQ (dropout 0.01, layer norm, policy_delay 20, actor loss on the ensemble mean) against
          SBX's DroQ configuration SAC(policy_kwargs=dict(dropout_rate=0.01, layer_norm=True), policy_delay=20)
          (min in the actor loss), net_arch [256, 256]; policy_delay stays 20 at every UTD

``--variants`` times sbx_fast configurations against each other the same way, to find where DroQ's time goes:
SAC, SAC with policy_delay 20, DroQ without dropout and layer norm, + layer norm, + dropout with hashed masks
(DroQ), + dropout with threefry masks.

    python bench/family_speed.py                              # all four, UTD 1, 5, 20
    python bench/family_speed.py --algos droq --utds 20 --chunks 9
    python bench/family_speed.py --variants --utds 20

The table's ratios are of the medians; below it, the median over rounds of the ratio of the two chunks each round
timed back to back (steadier when the machine's speed drifts during a run).

Needs the bench extra (sbx-rl, stable-baselines3, sb3-contrib) for the SBX and SB3 columns (SB3: its SAC, sb3-contrib's
TQC and CrossQ; no DroQ row, SB3's critics have no dropout). JAX_PLATFORMS chooses JAX's device (cpu unless set),
TORCH_DEVICE torch's (cpu unless set). ``--threads`` (default 1) bounds both libraries' CPU threads alike
(XLA's intra-op pool and Eigen, torch.set_num_threads, OMP/MKL).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any

TAG = "@@SPEED "
ENV_ID = "Pendulum-v1"
NET_ARCH = [256, 256]
LEARNING_STARTS = 1000
ALGOS = ("sac", "tqc", "crossq", "droq")
VARIANTS = ("sac", "sac_delay20", "droq_plain", "droq_ln", "droq_hash", "droq_threefry")


def _config(lib: str, algo: str) -> tuple[Any, dict[str, Any]]:
    """(class, constructor kwargs) of one configuration."""
    if lib == "sb3":  # PyTorch: SB3's SAC, sb3-contrib's TQC and CrossQ (no DroQ configuration exists there)
        import sb3_contrib
        import stable_baselines3

        if algo == "droq":
            raise ValueError("SB3 has no DroQ configuration (its critics have no dropout option)")
        cls = {"sac": stable_baselines3.SAC, "tqc": sb3_contrib.TQC, "crossq": sb3_contrib.CrossQ}[algo]
        net = dict(net_arch=NET_ARCH)
        return cls, dict(policy_kwargs=net, device=os.environ.get("TORCH_DEVICE", "cpu"))
    if lib == "sbx":
        import sbx

        if algo == "droq":
            droq_kwargs = dict(net_arch=NET_ARCH, dropout_rate=0.01, layer_norm=True)
            return sbx.SAC, dict(policy_delay=20, policy_kwargs=droq_kwargs)
        cls = getattr(sbx, {"sac": "SAC", "tqc": "TQC", "crossq": "CrossQ"}[algo])
        return cls, dict(policy_kwargs=dict(net_arch=NET_ARCH))
    import sbx_fast

    def droq(**policy_kwargs: Any) -> tuple[Any, dict[str, Any]]:
        return sbx_fast.DroQ, dict(policy_kwargs=dict(net_arch=NET_ARCH, **policy_kwargs))

    plain = dict(policy_kwargs=dict(net_arch=NET_ARCH))
    table: dict[str, tuple[Any, dict[str, Any]]] = {
        "sac": (sbx_fast.SAC, plain),
        "tqc": (sbx_fast.TQC, plain),
        "crossq": (sbx_fast.CrossQ, plain),
        "droq": droq(),
        # --variants: from SAC to DroQ one ingredient at a time (all at policy_delay 20 but the first)
        "sac_delay20": (sbx_fast.SAC, dict(plain, policy_delay=20)),
        "droq_plain": droq(dropout_rate=0.0, layer_norm=False),
        "droq_ln": droq(dropout_rate=0.0, layer_norm=True),
        "droq_hash": droq(dropout_rng="hash"),
        "droq_threefry": droq(dropout_rng="threefry"),
    }
    return table[algo]


def worker(entries: list[tuple[str, str]], utd: int, steps: int, chunks: int, seed: int) -> list[dict[str, Any]]:
    """Build every (lib, algo) model, warm them up, then time alternating chunks (runs in its own process)."""
    if any(lib == "sb3" for lib, _ in entries):
        import torch

        torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    models = []
    for lib, algo in entries:
        cls, kwargs = _config(lib, algo)
        model = cls(
            "MlpPolicy", ENV_ID, learning_starts=LEARNING_STARTS, gradient_steps=utd, train_freq=1, seed=seed, **kwargs
        )
        t0 = time.perf_counter()
        model.learn(total_timesteps=LEARNING_STARTS + 50)
        model.learn(total_timesteps=steps, reset_num_timesteps=False)  # a first chunk, untimed
        models.append((lib, algo, model, time.perf_counter() - t0))
    rates: list[list[float]] = [[] for _ in models]
    for round_ in range(chunks):
        order = list(range(len(models))) if round_ % 2 == 0 else list(range(len(models)))[::-1]
        for i in order:
            model = models[i][2]
            t = time.perf_counter()
            model.learn(total_timesteps=steps, reset_num_timesteps=False)
            rates[i].append(steps / (time.perf_counter() - t))
    out = []
    for (lib, algo, _, warmup_s), r in zip(models, rates, strict=True):
        env_rate = statistics.median(r)
        out.append(
            dict(
                lib=lib,
                algo=algo,
                utd=utd,
                steps=steps,
                chunks=chunks,
                warmup_s=warmup_s,
                env_steps_per_s=env_rate,
                grad_steps_per_s=env_rate * utd,
                all_env_steps_per_s=r,
            )
        )
    return out


def run_worker(entries: list[tuple[str, str]], utd: int, steps: int, chunks: int, seed: int) -> list[dict[str, Any]]:
    spec = ",".join(f"{lib}:{algo}" for lib, algo in entries)
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", spec, str(utd)]
    cmd += ["--steps", str(steps), "--chunks", str(chunks), "--seed", str(seed)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith(TAG):
            return json.loads(line[len(TAG) :])
    print(f"  {spec} utd{utd} failed:\n{proc.stderr[-3000:]}", file=sys.stderr)
    return []


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", default=",".join(ALGOS), help=f"subset of {','.join(ALGOS)}")
    p.add_argument("--utds", default="1,5,20", help="gradient steps per env step (default 1,5,20)")
    p.add_argument("--libs", default="sbx_fast,sbx,sb3", help="subset of sbx_fast,sbx,sb3 (SB3 / sb3-contrib, torch)")
    p.add_argument("--chunks", type=int, default=7, help="timed chunks per model (default 7)")
    p.add_argument("--steps", type=int, default=None, help="env steps per chunk (default 300 / UTD, at least 15)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variants", action="store_true", help="sbx_fast only: SAC -> DroQ one ingredient at a time")
    p.add_argument("--worker", nargs=2, metavar=("LIB:ALGO,...", "UTD"), help=argparse.SUPPRESS)
    p.add_argument("--out", default=None, help="also write the table (markdown) to this file")
    p.add_argument("--threads", type=int, default=1, help="CPU threads per library (default 1)")
    args = p.parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if not args.worker:  # the workers inherit these
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
            os.environ[var] = str(args.threads)
        eigen = "true" if args.threads > 1 else "false"
        threads = f"--xla_cpu_multi_thread_eigen={eigen} intra_op_parallelism_threads={args.threads}"
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + threads).strip()

    if args.worker:
        spec, utd = args.worker
        entries = [tuple(item.split(":")) for item in spec.split(",")]
        result = worker(entries, int(utd), args.steps or 15, args.chunks, args.seed)
        print(TAG + json.dumps(result), flush=True)
        return 0

    utds = [int(u) for u in args.utds.split(",")]
    results: list[dict[str, Any]] = []
    groups = (
        [[("sbx_fast", v) for v in VARIANTS]]
        if args.variants
        else [
            [(lib, algo) for lib in args.libs.split(",") if not (lib == "sb3" and algo == "droq")]
            for algo in args.algos.split(",")
        ]
    )
    for utd in utds:
        steps = args.steps or max(300 // utd, 15)
        for entries in groups:
            for r in run_worker(entries, utd, steps, args.chunks, args.seed):
                results.append(r)
                print(
                    f"{r['lib']:8s} {r['algo']:14s} utd {utd:2d}: {r['grad_steps_per_s']:8.1f} grad steps/s "
                    f"{r['env_steps_per_s']:8.1f} env steps/s (warm-up {r['warmup_s']:.1f} s)",
                    flush=True,
                )

    platform = os.environ.get("JAX_PLATFORMS", "cpu")
    lines = [f"# SAC family speed on {ENV_ID}: medians of {args.chunks} alternating chunks per model", ""]
    lines.append(
        f"JAX_PLATFORMS={platform}, TORCH_DEVICE={os.environ.get('TORCH_DEVICE', 'cpu')}, {os.cpu_count()} CPUs, "
        f"{args.threads} thread(s) per library, net_arch {NET_ARCH}, batch 256, train_freq 1"
    )
    lines.append(f"Command: `python bench/family_speed.py {' '.join(sys.argv[1:])}`")
    lines.append("")
    if args.variants:
        lines.append("| variant | UTD | env steps/s | grad steps/s |")
        lines.append("| --- | --- | --- | --- |")
        for r in results:
            lines.append(f"| {r['algo']} | {r['utd']} | {r['env_steps_per_s']:.0f} | {r['grad_steps_per_s']:.0f} |")
    else:
        lines.append(
            "| algo | UTD | sbx_fast env/s | sbx_fast grad/s | SBX env/s | SBX grad/s | SB3 env/s | "
            "sbx_fast / SBX | sbx_fast / SB3 |"
        )
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        by_key = {(r["lib"], r["algo"], r["utd"]): r for r in results}

        def cell(r: dict[str, Any] | None, key: str) -> str:
            return f"{r[key]:.0f}" if r else "-"

        def ratio(a: dict[str, Any] | None, b: dict[str, Any] | None) -> str:
            return f"{a['env_steps_per_s'] / b['env_steps_per_s']:.2f}x" if a and b else "-"

        for algo in args.algos.split(","):
            for utd in utds:
                ours, sbx, sb3 = (by_key.get((lib, algo, utd)) for lib in ("sbx_fast", "sbx", "sb3"))
                if ours is None and sbx is None and sb3 is None:
                    continue
                lines.append(
                    f"| {algo} | {utd} | {cell(ours, 'env_steps_per_s')} | {cell(ours, 'grad_steps_per_s')} | "
                    f"{cell(sbx, 'env_steps_per_s')} | {cell(sbx, 'grad_steps_per_s')} | {cell(sb3, 'env_steps_per_s')} | "
                    f"{ratio(ours, sbx)} | {ratio(ours, sb3)} |"
                )
        # Alternating chunks of one round ran back to back, under about the same load: the median of the per-round
        # ratios is steadier than the ratio of the medians when the machine's speed drifts during a run.
        paired = []
        for algo in args.algos.split(","):
            for utd in utds:
                ours, sbx = by_key.get(("sbx_fast", algo, utd)), by_key.get(("sbx", algo, utd))
                if ours and sbx:
                    per_round = [a / b for a, b in zip(ours["all_env_steps_per_s"], sbx["all_env_steps_per_s"], strict=True)]
                    paired.append(f"{algo} UTD {utd} {statistics.median(per_round):.2f}x")
        if paired:
            lines += ["", "Median of the per-round ratios sbx_fast / SBX: " + ", ".join(paired) + "."]
    table = "\n".join(lines)
    print("\n" + table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")
        with open(os.path.splitext(args.out)[0] + ".jsonl", "w") as f:
            for r in results:
                f.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
