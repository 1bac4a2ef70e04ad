#!/usr/bin/env python
"""Gradient steps/s of the SAC family at UTD 1, 5 and 20: sbx_fast against SBX (sbx-rl), same machine, one run.

Each measurement is a fresh subprocess on Pendulum-v1 (batch 256, learning_starts 1000, train_freq 1, fixed
seed, everything else at the algorithm's defaults unless listed below): a first ``learn()`` to
learning_starts + 50 steps compiles and fills the buffer, then a second ``learn()`` of ``--steps`` env steps
(``--steps-per-utd`` divides them by the UTD ratio) is timed. Reported: env steps/s and gradient steps/s of
that second call (it includes the env steps and the logging). Runs alternate between the libraries, the
order flipping every repeat, so that a shared, noisy CPU hits both alike; the table gives the median
over repeats and the ratio sbx_fast / SBX of the medians.

Configurations (same for both libraries where they both exist):

  sac     SAC, net_arch [256, 256]
  tqc     TQC, net_arch [256, 256], 25 quantiles, 2 critics, 2 dropped per net
  crossq  CrossQ, net_arch [256, 256] for actor and critic (the issue's benchmark setting; the default
          critic is [1024, 1024]), policy_delay 3, BatchRenorm
  droq    sbx_fast's DroQ (dropout 0.01, layer norm, policy_delay 20, actor loss on the ensemble mean) against
          SBX's DroQ configuration SAC(policy_kwargs=dict(dropout_rate=0.01, layer_norm=True), policy_delay=20)
          (min in the actor loss); net_arch [256, 256]. policy_delay stays 20 at every UTD.

``--variants`` instead times sbx_fast alone at one UTD to find where DroQ's time goes:
SAC, SAC with policy_delay 20, + layer norm, + dropout (hash masks), + dropout (threefry masks).

    python bench/family_speed.py                                    # all algos, UTD 1 5 20, 3 repeats
    python bench/family_speed.py --algos droq --utds 20 --repeats 5
    python bench/family_speed.py --variants --utds 20
    python bench/family_speed.py --worker sbx_fast droq 20 --steps 100   # one measurement, prints JSON

Needs the bench extra (sbx-rl) for the SBX rows; set JAX_PLATFORMS to choose the device (cpu by default).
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
VARIANTS = ("sac", "sac_delay20", "sac_delay20_ln", "droq_hash", "droq_threefry")


def _config(lib: str, algo: str) -> tuple[Any, dict[str, Any]]:
    """(class, constructor kwargs) of one configuration."""
    if lib == "sbx":
        import sbx

        if algo == "droq":
            droq_kwargs = dict(net_arch=NET_ARCH, dropout_rate=0.01, layer_norm=True)
            return sbx.SAC, dict(policy_delay=20, policy_kwargs=droq_kwargs)
        cls = getattr(sbx, {"sac": "SAC", "tqc": "TQC", "crossq": "CrossQ"}[algo])
        return cls, dict(policy_kwargs=dict(net_arch=NET_ARCH))
    import sbx_fast

    plain = dict(policy_kwargs=dict(net_arch=NET_ARCH))
    table: dict[str, tuple[Any, dict[str, Any]]] = {
        "sac": (sbx_fast.SAC, plain),
        "tqc": (sbx_fast.TQC, plain),
        "crossq": (sbx_fast.CrossQ, plain),
        "droq": (sbx_fast.DroQ, plain),
        # --variants: from SAC to DroQ one ingredient at a time
        "sac_delay20": (sbx_fast.SAC, dict(plain, policy_delay=20)),
        "sac_delay20_ln": (sbx_fast.DroQ, dict(policy_kwargs=dict(net_arch=NET_ARCH, dropout_rate=0.0, layer_norm=True))),
        "droq_hash": (sbx_fast.DroQ, dict(policy_kwargs=dict(net_arch=NET_ARCH, dropout_rng="hash"))),
        "droq_threefry": (sbx_fast.DroQ, dict(policy_kwargs=dict(net_arch=NET_ARCH, dropout_rng="threefry"))),
    }
    return table[algo]


def worker(lib: str, algo: str, utd: int, steps: int, seed: int) -> dict[str, Any]:
    """One measurement (runs in its own process)."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    cls, kwargs = _config(lib, algo)
    model = cls(
        "MlpPolicy", ENV_ID, learning_starts=LEARNING_STARTS, gradient_steps=utd, train_freq=1, seed=seed, verbose=0, **kwargs
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=LEARNING_STARTS + 50)
    warmup_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - t1
    return dict(
        lib=lib,
        algo=algo,
        utd=utd,
        steps=steps,
        warmup_s=warmup_s,
        elapsed_s=elapsed,
        env_steps_per_s=steps / elapsed,
        grad_steps_per_s=steps * utd / elapsed,
    )


def run_worker(lib: str, algo: str, utd: int, steps: int, seed: int) -> dict[str, Any] | None:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", lib, algo, str(utd)]
    cmd += ["--steps", str(steps), "--seed", str(seed)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith(TAG):
            return json.loads(line[len(TAG) :])
    print(f"  {lib} {algo} utd{utd} failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", default=",".join(ALGOS), help=f"subset of {','.join(ALGOS)}")
    p.add_argument("--utds", default="1,5,20", help="gradient steps per env step to measure (default 1,5,20)")
    p.add_argument("--libs", default="sbx_fast,sbx", help="sbx_fast and/or sbx")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steps", type=int, default=None, help="timed env steps (default 2400 / UTD, at least 120)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variants", action="store_true", help="sbx_fast only: SAC -> DroQ one ingredient at a time")
    p.add_argument("--worker", nargs=3, metavar=("LIB", "ALGO", "UTD"), help=argparse.SUPPRESS)
    p.add_argument("--out", default=None, help="also write the table (markdown) to this file")
    args = p.parse_args(argv)

    if args.worker:
        lib, algo, utd = args.worker
        print(TAG + json.dumps(worker(lib, algo, int(utd), args.steps or 120, args.seed)), flush=True)
        return 0

    utds = [int(u) for u in args.utds.split(",")]
    algos = list(VARIANTS) if args.variants else args.algos.split(",")
    libs = ["sbx_fast"] if args.variants else args.libs.split(",")
    results: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    for rep in range(args.repeats):
        for utd in utds:
            steps = args.steps or max(2400 // utd, 120)
            for algo in algos:
                order = libs if rep % 2 == 0 else libs[::-1]
                if args.variants and rep % 2 == 1:
                    order = libs
                for lib in order:
                    if lib == "sbx" and algo not in ALGOS:
                        continue
                    r = run_worker(lib, algo, utd, steps, args.seed)
                    if r is not None:
                        results.setdefault((lib, algo, utd), []).append(r)
                        print(
                            f"rep {rep} {lib:8s} {algo:15s} utd {utd:2d}: {r['grad_steps_per_s']:8.1f} grad steps/s "
                            f"{r['env_steps_per_s']:8.1f} env steps/s (warm-up {r['warmup_s']:.1f} s)",
                            flush=True,
                        )
            if args.variants:
                algos = algos[::-1]  # alternate the order of the variants too

    lines = [f"# SAC family speed on {ENV_ID} (median of {args.repeats}; env steps/s and gradient steps/s)", ""]
    platform = os.environ.get("JAX_PLATFORMS", "cpu")
    lines.append(f"JAX_PLATFORMS={platform}, {os.cpu_count()} CPUs, net_arch {NET_ARCH}, batch 256")
    lines.append("")
    lines.append("| algo | UTD | sbx_fast env/s | sbx_fast grad/s | SBX env/s | SBX grad/s | ratio |")
    lines.append("| --- | --- | --- | --- | --- | --- | --- |")
    for algo in VARIANTS if args.variants else algos:
        for utd in utds:
            ours = results.get(("sbx_fast", algo, utd), [])
            theirs = results.get(("sbx", algo, utd), [])
            if not ours and not theirs:
                continue

            def med(rs: list[dict[str, Any]], key: str) -> float | None:
                return statistics.median(r[key] for r in rs) if rs else None

            o_env, o_grad, t_env, t_grad = (
                med(ours, "env_steps_per_s"),
                med(ours, "grad_steps_per_s"),
                med(theirs, "env_steps_per_s"),
                med(theirs, "grad_steps_per_s"),
            )
            ratio = f"{o_grad / t_grad:.2f}x" if o_grad and t_grad else "-"

            def fmt(x: float | None) -> str:
                return f"{x:.0f}" if x is not None else "-"

            lines.append(f"| {algo} | {utd} | {fmt(o_env)} | {fmt(o_grad)} | {fmt(t_env)} | {fmt(t_grad)} | {ratio} |")
    table = "\n".join(lines)
    print("\n" + table)
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
