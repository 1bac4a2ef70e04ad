#!/usr/bin/env python
"""PPO env steps/s on CartPole-v1 with 8 envs and SB3's defaults otherwise: sbx_fast against SB3 and SBX.

Every library gets ``PPO("MlpPolicy", make_vec_env("CartPole-v1", n_envs=8), seed=...)`` and nothing else
(n_steps 2048, batch_size 64, n_epochs 10: one rollout is 16384 env steps, one update 2560 minibatch steps).
Each run is a fresh process, one thread (OMP/MKL/OPENBLAS_NUM_THREADS=1, XLA's single-thread CPU flags,
torch.set_num_threads(1), pinned to one core), the libraries alternated run by run. A run first learns
``--warmup`` steps (untimed for the rate: compilation, first allocations; reported as "first learn"), then
``--steps`` more (``reset_num_timesteps=False``): the steady env steps/s is those steps over that learn()'s
wall time. A callback timestamps each rollout's start and end, splitting the steady time into collection
(env steps + policy calls) and update (GAE + epochs).

    python bench/ppo_speed.py                                   # all libraries, 2 repeats, 16384 + 32768 steps
    python bench/ppo_speed.py --repeats 3 --steps 49152 --out bench/results/ppo_speed_cpu.md
    python bench/ppo_speed.py --lib sbx_fast --steps 16384      # one worker (prints one @@PPO JSON line)

The parent uses the worker's interpreter (``sys.executable``): run it from a venv that has all three
libraries (``/work/bench-venv``); a library that does not import is reported as missing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

import sac_pendulum as sp  # noqa: E402  (thread flags and pinning, shared with the other benchmarks)

TAG = "@@PPO "
LIBS = ("sbx_fast", "sb3", "sbx")
LABEL = {"sbx_fast": "sbx_fast", "sb3": "SB3", "sbx": "SBX"}
ENV_ID = "CartPole-v1"
N_ENVS = 8


def worker(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    if args.lib == "sb3":
        import torch

        torch.set_num_threads(1)
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
    elif args.lib == "sbx":
        from sbx import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
    else:
        from sbx_fast import PPO
        from sbx_fast.common.callbacks import BaseCallback
        from sbx_fast.common.env_util import make_vec_env

    def sync(model) -> None:
        """Wait for JAX's asynchronous dispatch: an update returns before it has run."""
        if args.lib == "sbx_fast":
            import jax

            jax.block_until_ready(model.state)
        elif args.lib == "sbx":
            import jax

            jax.block_until_ready(
                [getattr(model.policy, n).params for n in ("actor_state", "vf_state") if hasattr(model.policy, n)]
            )

    class RolloutTimer(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.starts: list[float] = []
            self.ends: list[float] = []

        def _on_rollout_start(self) -> None:
            sync(self.model)  # the previous update's time stays out of this collection
            self.starts.append(time.perf_counter())

        def _on_rollout_end(self) -> None:
            self.ends.append(time.perf_counter())

        def _on_step(self) -> bool:
            return True

    kwargs = {"device": "cpu"} if args.lib == "sb3" else {}
    model = PPO("MlpPolicy", make_vec_env(ENV_ID, n_envs=N_ENVS, seed=args.seed), seed=args.seed, **kwargs)
    t_built = time.perf_counter()
    model.learn(total_timesteps=args.warmup)
    sync(model)
    t_warm = time.perf_counter()
    timer = RolloutTimer()
    n0 = model.num_timesteps
    model.learn(total_timesteps=args.steps, callback=timer, reset_num_timesteps=False)
    sync(model)
    t_end = time.perf_counter()
    steps = model.num_timesteps - n0
    collect = sum(e - s for s, e in zip(timer.starts, timer.ends, strict=False))
    n_rollouts = len(timer.ends)
    record = dict(
        lib=args.lib,
        seed=args.seed,
        import_and_build_s=t_built - t0,
        first_learn_s=t_warm - t_built,
        steady_env_steps_per_s=steps / (t_end - t_warm),
        steady_steps=steps,
        collect_s_per_rollout=collect / max(n_rollouts, 1),
        update_s_per_rollout=((t_end - t_warm) - collect) / max(n_rollouts, 1),
        collect_us_per_vec_step=1e6 * collect / max(steps // N_ENVS, 1),
    )
    print(TAG + json.dumps(record), flush=True)
    return 0


def spawn(args: argparse.Namespace, lib: str, seed: int) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--lib", lib, "--seed", str(seed)]
    cmd += ["--steps", str(args.steps), "--warmup", str(args.warmup)]
    env = dict(os.environ)
    for var in sp.THREAD_VARS:
        env[var] = "1"
    env["XLA_FLAGS"] = sp.xla_flags(1, env.get("XLA_FLAGS", ""))
    env["JAX_PLATFORMS"] = "cpu"
    env.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    cores = sp.pinned_cores(1, not args.no_pin)
    preexec = (lambda: os.sched_setaffinity(0, cores)) if cores else None
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, preexec_fn=preexec, timeout=args.timeout)
    for line in proc.stdout.splitlines():
        if line.startswith(TAG):
            return json.loads(line[len(TAG) :])
    return dict(lib=lib, seed=seed, error=(proc.stderr or proc.stdout)[-2000:])


def table(args: argparse.Namespace, results: list[dict]) -> str:
    ok = [r for r in results if "error" not in r]
    libs = [lib for lib in LIBS if any(r["lib"] == lib for r in ok)]

    def med(lib: str, key: str) -> float:
        return statistics.median(r[key] for r in ok if r["lib"] == lib)

    rows = [
        ("steady env steps/s", "steady_env_steps_per_s", "{:.0f}"),
        ("collection per rollout [s]", "collect_s_per_rollout", "{:.2f}"),
        ("collection per vec-env step [us]", "collect_us_per_vec_step", "{:.0f}"),
        ("update per rollout [s] (GAE + 10 epochs x 256 minibatches)", "update_s_per_rollout", "{:.2f}"),
        ("first learn() [s] (incl. compile)", "first_learn_s", "{:.2f}"),
        ("import + build [s]", "import_and_build_s", "{:.2f}"),
    ]
    head = "| median over runs | " + " | ".join(LABEL[lib] for lib in libs)
    sep = "|---|" + "---:|" * len(libs)
    if "sb3" in libs:
        head += " | sbx_fast / SB3" if "sbx_fast" in libs else ""
        sep += "---:|" if "sbx_fast" in libs else ""
    lines = [head + " |", sep]
    for label, key, fmt in rows:
        cells = [fmt.format(med(lib, key)) for lib in libs]
        if "sb3" in libs and "sbx_fast" in libs:
            ratio = med("sbx_fast", key) / med("sb3", key)
            cells.append(f"{ratio:.2f}x")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    per_run = [
        "",
        "Per run (steady env steps/s): " + "; ".join(f"{LABEL[r['lib']]} {r['steady_env_steps_per_s']:.0f}" for r in ok),
    ]
    failed = [
        f"- {LABEL.get(r['lib'], r['lib'])} seed {r['seed']}: {r['error'].strip().splitlines()[-1]}"
        for r in results
        if "error" in r
    ]
    if failed:
        per_run += ["", "Failed runs:", *failed]
    return "\n".join(lines + per_run)


def parent(args: argparse.Namespace) -> int:
    libs = args.libs.split(",")
    results = []
    load_before = os.getloadavg()
    for repeat in range(args.repeats):
        for lib in libs if repeat % 2 == 0 else reversed(libs):  # alternate the order too
            r = spawn(args, lib, args.seed + repeat)
            results.append(r)
            print(json.dumps(r), flush=True)
    load_after = os.getloadavg()
    command = "python bench/ppo_speed.py " + " ".join(sys.argv[1:])
    text = "\n".join(
        [
            f"# PPO on {ENV_ID}, {N_ENVS} envs, SB3's defaults otherwise: env steps/s",
            "",
            f"Command: `{command}` ({platform.processor() or platform.machine()}, {os.cpu_count()} cores,"
            f" Python {platform.python_version()}; load average {load_before[0]:.1f} before, {load_after[0]:.1f} after;"
            f" one thread per process; {args.repeats} runs per library,"
            f" {args.warmup} warm-up + {args.steps} timed steps each)",
            "",
            table(args, results),
            "",
        ]
    )
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    return 0 if all("error" not in r for r in results) else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--lib", choices=LIBS, help="run one worker (what the parent spawns)")
    p.add_argument("--libs", default=",".join(LIBS), help="comma-separated libraries (parent)")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--steps", type=int, default=32768, help="timed env steps per run (2 rollouts)")
    p.add_argument("--warmup", type=int, default=16384, help="untimed env steps first (1 rollout + its update)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per worker")
    p.add_argument("--no-pin", action="store_true", help="do not pin workers to one core")
    p.add_argument("--out", help="write the markdown report here")
    args = p.parse_args(argv)
    return worker(args) if args.lib else parent(args)


if __name__ == "__main__":
    sys.exit(main())
