#!/usr/bin/env python
"""SAC on Pendulum-v1: sbx_fast against Stable-Baselines3 (PyTorch) and SBX (sbx-rl).

Same hyperparameters for every library (batch_size=256, net_arch=[256, 256],
learning_starts=1000, buffer_size=1_000_000, train_freq=1, fixed seed, everything
else at its default), each run in a fresh subprocess, libraries alternated run by run,
the same thread count for all. Measured:

  utd1   learn() at train_freq=1, gradient_steps=1: wall time including compilation,
         time to the first update, steady-state env steps/s after learning_starts;
         then predict() latency for one observation (deterministic, after warm-up).
  utd20  learn() at train_freq=1, gradient_steps=20: steady-state gradient steps/s.

Timing goes through a callback that timestamps ``num_timesteps`` at every env step, the
same code for all three libraries (SB3's BaseCallback for SB3/SBX, sbx_fast's own for
sbx_fast), so nothing library-specific is patched.

Usage (parent; orchestrates workers and prints the table):
    python bench/sac_pendulum.py                        # all libraries, both modes
    python bench/sac_pendulum.py --libs sb3,sbx --steps 2000 --steps-utd20 1100 --repeats 1
    python bench/sac_pendulum.py --device cuda --out results.md

Worker (what the parent runs; prints one JSON line tagged ``@@BENCH``):
    python bench/sac_pendulum.py --lib sb3 --mode utd1 --steps 6000

Threads: the parent sets OMP_NUM_THREADS / MKL_NUM_THREADS / OPENBLAS_NUM_THREADS=T,
XLA_FLAGS="--xla_cpu_multi_thread_eigen=<T>1> intra_op_parallelism_threads=T" (the
XLA CPU backend's knobs; they do not strictly bound XLA's pools), and, in the worker,
torch.set_num_threads(T); and it pins every worker to the same T cores with
sched_setaffinity (when T is below the usable core count), which is what really bounds
XLA's and torch's thread pools. JAX's platform is JAX_PLATFORMS if set, else derived
from --device (cpu -> cpu, cuda -> cuda).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from typing import Any

_T_PROCESS_START = time.perf_counter()

LIBS = ("sbx_fast", "sb3", "sbx")
LABEL = {"sbx_fast": "sbx_fast", "sb3": "SB3", "sbx": "SBX"}
MODES = ("utd1", "utd20")
GRADIENT_STEPS = {"utd1": 1, "utd20": 20}
TAG = "@@BENCH "
ENV_ID = "Pendulum-v1"
NET_ARCH = [256, 256]
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


# ----------------------------------------------------------------------------- threads


def usable_cores() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def default_threads() -> int:
    return min(len(usable_cores()), 8)


def xla_flags(threads: int, existing: str = "", thread_flags: bool = True) -> str:
    """XLA_FLAGS with the CPU thread knobs for ``threads`` replacing any given ones (none if not ``thread_flags``)."""
    keep = [f for f in existing.split() if "xla_cpu_multi_thread_eigen" not in f and "intra_op_parallelism_threads" not in f]
    if not thread_flags:
        return " ".join(keep)
    eigen = "true" if threads > 1 else "false"
    # intra_op_parallelism_threads has no leading "--": that is the form XLA's flag parser
    # accepts (with "--" it aborts on an unknown flag).
    return " ".join(keep + [f"--xla_cpu_multi_thread_eigen={eigen}", f"intra_op_parallelism_threads={threads}"])


def worker_env(args: argparse.Namespace) -> dict[str, str]:
    env = dict(os.environ)
    for var in THREAD_VARS:
        env[var] = str(args.threads)
    env["XLA_FLAGS"] = xla_flags(args.threads, env.get("XLA_FLAGS", ""), not args.no_xla_thread_flags)
    env["JAX_PLATFORMS"] = jax_platform(args)
    if args.jax_matmul_precision != "default":
        env["JAX_DEFAULT_MATMUL_PRECISION"] = args.jax_matmul_precision
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    return env


def jax_platform(args: argparse.Namespace) -> str:
    if os.environ.get("JAX_PLATFORMS"):
        return os.environ["JAX_PLATFORMS"]
    return "cuda" if args.device.startswith("cuda") else "cpu"


def pinned_cores(threads: int, pin: bool) -> list[int] | None:
    cores = usable_cores()
    if not pin or threads >= len(cores):
        return None
    return cores[:threads]


# ----------------------------------------------------------------------------- worker


def emit(record: dict[str, Any]) -> None:
    print(TAG + json.dumps(record), flush=True)


def import_lib(lib: str):
    """(SAC class, BaseCallback class, {package: version}) for ``lib``; raises ImportError."""
    from importlib.metadata import PackageNotFoundError, version

    def versions(*names: str) -> dict[str, str]:
        out = {}
        for name in names:
            with contextlib.suppress(PackageNotFoundError):
                out[name] = version(name)
        return out

    if lib == "sb3":
        from stable_baselines3 import SAC
        from stable_baselines3.common.callbacks import BaseCallback

        return SAC, BaseCallback, versions("stable_baselines3", "torch", "gymnasium", "numpy")
    if lib == "sbx":
        from sbx import SAC
        from stable_baselines3.common.callbacks import BaseCallback

        return SAC, BaseCallback, versions("sbx-rl", "jax", "jaxlib", "flax", "optax", "stable_baselines3", "gymnasium")
    if lib == "sbx_fast":
        import sbx_fast
        from sbx_fast import SAC
        from sbx_fast.common.callbacks import BaseCallback

        vers = versions("jax", "jaxlib", "flax", "optax", "gymnasium", "numpy")
        vers["sbx_fast"] = getattr(sbx_fast, "__version__", "?")
        return SAC, BaseCallback, vers
    raise ValueError(f"unknown library {lib!r}; choose from {', '.join(LIBS)}")


def backend_info(lib: str, device: str) -> dict[str, Any]:
    """Which device really ran it, and the float32 matmul precision in force."""
    info: dict[str, Any] = {}
    if lib in ("sbx", "sbx_fast"):
        import jax

        info["jax_devices"] = [str(d) for d in jax.devices()]
        info["jax_device_kind"] = jax.devices()[0].device_kind
        info["jax_backend"] = jax.default_backend()
        info["jax_default_matmul_precision"] = str(jax.config.jax_default_matmul_precision)
    if lib == "sb3":
        import torch

        info["torch_device"] = device
        info["torch_num_threads"] = torch.get_num_threads()
        info["torch_num_interop_threads"] = torch.get_num_interop_threads()
        info["torch_float32_matmul_precision"] = torch.get_float32_matmul_precision()
        info["torch_cuda_matmul_allow_tf32"] = bool(torch.backends.cuda.matmul.allow_tf32)
        if device.startswith("cuda") and torch.cuda.is_available():
            info["torch_cuda_device"] = torch.cuda.get_device_name()
    return info


def make_timer(base_callback):
    class StepTimer(base_callback):
        """Timestamps ``num_timesteps`` at every env step; touches nothing else."""

        def __init__(self):
            super().__init__(verbose=0)
            self.times: list[float] = []
            self.steps: list[int] = []

        def _on_step(self) -> bool:
            self.times.append(time.perf_counter())
            self.steps.append(int(self.num_timesteps))
            return True

    return StepTimer()


def step_metrics(
    times: list[float], steps: list[int], t_start: float, learning_starts: int, gradient_steps: int, skip: int
) -> dict[str, float]:
    """Rates from the callback's (time, num_timesteps) trace.

    SB3's loop (which SBX inherits and sbx_fast copies) calls train() right after the
    callback of step n once n > learning_starts, so the interval between the callbacks of
    steps learning_starts+1 and learning_starts+2 holds the first update (and its compile).
    Steady state starts ``skip`` steps later, so a second compile or a slow first few
    updates stay out of it.
    """
    out: dict[str, float] = {}
    if len(times) < 2:
        return out

    def index_at_least(n: int) -> int | None:
        return next((i for i, s in enumerate(steps) if s >= n), None)

    first_learn = index_at_least(learning_starts + 1)
    if first_learn is not None and first_learn > 0:
        out["random_env_steps_per_s"] = (steps[first_learn - 1] - steps[0]) / max(times[first_learn - 1] - times[0], 1e-9)
    if first_learn is None or first_learn + 1 >= len(times):
        return out
    out["time_to_first_update_s"] = times[first_learn + 1] - t_start
    out["first_update_step_s"] = times[first_learn + 1] - times[first_learn]

    steady = index_at_least(learning_starts + 1 + skip)
    if steady is None or steps[-1] - steps[steady] < 1:
        return out
    rate = (steps[-1] - steps[steady]) / max(times[-1] - times[steady], 1e-9)
    out["steady_env_steps_per_s"] = rate
    out["steady_grad_steps_per_s"] = rate * gradient_steps
    out["steady_window_env_steps"] = steps[-1] - steps[steady]
    # Robust to load spikes from other processes (shared machines): the median step time.
    intervals = sorted(b - a for a, b in zip(times[steady:-1], times[steady + 1 :], strict=True))
    if intervals:
        out["median_step_env_steps_per_s"] = 1.0 / max(intervals[len(intervals) // 2], 1e-9)
    # Time the first `skip` learning steps took beyond what they'd take at steady state:
    # compilation (all of it, even a second one) and other warm-up.
    out["warmup_overhead_s"] = (times[steady] - times[first_learn]) - (steps[steady] - steps[first_learn]) / rate
    return out


def predict_latency(model, calls: int, warmup: int, seed: int) -> dict[str, float]:
    import gymnasium as gym
    import numpy as np

    env = gym.make(ENV_ID)
    env.observation_space.seed(seed)
    observations = [np.asarray(env.observation_space.sample(), dtype=np.float32) for _ in range(64)]
    for i in range(warmup):
        model.predict(observations[i % 64], deterministic=True)
    lat_ns = []
    for i in range(calls):
        obs = observations[i % 64]
        t = time.perf_counter_ns()
        model.predict(obs, deterministic=True)
        lat_ns.append(time.perf_counter_ns() - t)
    lat_us = np.asarray(lat_ns, dtype=np.float64) / 1e3
    return {
        "predict_p50_us": float(np.percentile(lat_us, 50)),
        "predict_p99_us": float(np.percentile(lat_us, 99)),
        "predict_mean_us": float(lat_us.mean()),
        "predict_calls": calls,
    }


def run_worker(args: argparse.Namespace) -> int:
    for var in THREAD_VARS:  # direct invocation without the parent
        os.environ.setdefault(var, str(args.threads))
    os.environ.setdefault("XLA_FLAGS", xla_flags(args.threads, "", not args.no_xla_thread_flags))
    os.environ.setdefault("JAX_PLATFORMS", jax_platform(args))
    cores = pinned_cores(args.threads, not args.no_pin)
    if cores is not None:
        os.sched_setaffinity(0, cores)
    record: dict[str, Any] = {"lib": args.lib, "mode": args.mode, "seed": args.seed, "threads": args.threads}
    record["pinned_cores"] = cores
    record["loadavg_start"] = os.getloadavg()[0]  # other processes on the machine skew the timings
    record["xla_flags"] = os.environ.get("XLA_FLAGS", "")

    try:
        SAC, BaseCallback, versions = import_lib(args.lib)
    except ImportError as exc:
        emit({**record, "status": "skipped", "reason": f"{type(exc).__name__}: {exc}"})
        return 0
    except Exception as exc:  # a library that is there but broken: say so, don't crash the parent
        emit({**record, "status": "skipped", "reason": f"import failed: {type(exc).__name__}: {exc}"})
        return 0
    record["versions"] = versions
    record["import_s"] = time.perf_counter() - _T_PROCESS_START

    try:
        import torch  # SB3 and SBX import it anyway; sbx_fast must not need it

        torch.set_num_threads(args.threads)
    except ImportError:
        pass
    record["backend"] = backend_info(args.lib, args.device)

    if args.mode == "probe":
        emit({**record, "status": "ok"})
        return 0

    gradient_steps = GRADIENT_STEPS[args.mode]
    kwargs: dict[str, Any] = dict(
        batch_size=256,
        learning_starts=args.learning_starts,
        buffer_size=1_000_000,
        train_freq=1,
        gradient_steps=gradient_steps,
        policy_kwargs=dict(net_arch=list(NET_ARCH)),
        seed=args.seed,
        verbose=0,
    )
    if args.lib == "sb3":
        kwargs["device"] = args.device  # JAX libraries follow JAX_PLATFORMS
    record["hyperparameters"] = json.loads(json.dumps({k: v for k, v in kwargs.items() if k != "verbose"}))

    t0 = time.perf_counter()
    model = SAC("MlpPolicy", ENV_ID, **kwargs)
    record["construct_s"] = time.perf_counter() - t0

    timer = make_timer(BaseCallback)
    t_start = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=timer)
    t_end = time.perf_counter()
    metrics: dict[str, float] = {"learn_wall_s": t_end - t_start, "total_steps": args.steps}
    metrics["overall_env_steps_per_s"] = args.steps / (t_end - t_start)
    metrics.update(step_metrics(timer.times, timer.steps, t_start, args.learning_starts, gradient_steps, args.skip))
    if args.mode == "utd1" and args.predict_calls > 0:
        metrics.update(predict_latency(model, args.predict_calls, args.predict_warmup, args.seed))
    record["metrics"] = metrics
    record["loadavg_end"] = os.getloadavg()[0]
    emit({**record, "status": "ok"})
    return 0


# ----------------------------------------------------------------------------- parent


def machine_info() -> dict[str, Any]:
    info: dict[str, Any] = {"platform": platform.platform(), "python": platform.python_version()}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "?")
    except OSError:
        info["cpu"] = platform.processor() or "?"
    info["logical_cores"] = os.cpu_count()
    info["usable_cores"] = len(usable_cores())
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=30,
        )
        if out.returncode == 0 and out.stdout.strip():
            info["gpus"] = [line.strip() for line in out.stdout.strip().splitlines()]
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def worker_command(args: argparse.Namespace, lib: str, mode: str) -> list[str]:
    steps = args.steps if mode in ("utd1", "probe") else args.steps_utd20
    skip = args.skip if mode != "utd20" else args.skip_utd20
    cmd = [sys.executable, os.path.abspath(__file__), "--lib", lib, "--mode", mode]
    cmd += ["--steps", str(steps), "--seed", str(args.seed), "--threads", str(args.threads)]
    cmd += ["--device", args.device, "--learning-starts", str(args.learning_starts), "--skip", str(skip)]
    cmd += ["--predict-calls", str(args.predict_calls), "--predict-warmup", str(args.predict_warmup)]
    cmd += ["--jax-matmul-precision", args.jax_matmul_precision]
    if args.no_pin:
        cmd.append("--no-pin")
    if args.no_xla_thread_flags:
        cmd.append("--no-xla-thread-flags")
    return cmd


def spawn(args: argparse.Namespace, lib: str, mode: str) -> dict[str, Any]:
    cmd = worker_command(args, lib, mode)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=worker_env(args), capture_output=True, text=True, timeout=args.worker_timeout)
    except subprocess.TimeoutExpired:
        return {"lib": lib, "mode": mode, "status": "failed", "reason": f"timed out after {args.worker_timeout} s"}
    records = [json.loads(line[len(TAG) :]) for line in proc.stdout.splitlines() if line.startswith(TAG)]
    if proc.returncode != 0 or not records:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-15:])
        return {"lib": lib, "mode": mode, "status": "failed", "reason": f"exit code {proc.returncode}", "stderr_tail": tail}
    record = records[-1]
    record["process_wall_s"] = time.perf_counter() - t0
    return record


# (mode, metric, label, which is better)
ROWS = [
    ("utd1", "learn_wall_s", "learn() wall time, {steps1} steps, incl. compile [s]", "lower"),
    ("utd1", "construct_s", "model construction [s]", "lower"),
    ("utd1", "time_to_first_update_s", "learn() start to first update done [s]", "lower"),
    ("utd1", "first_update_step_s", "first update step (compile + 1 update) [s]", "lower"),
    ("utd1", "warmup_overhead_s", "warm-up overhead over steady state [s]", "lower"),
    ("utd1", "random_env_steps_per_s", "env steps/s before learning_starts", "higher"),
    ("utd1", "steady_env_steps_per_s", "UTD 1: steady env steps/s after learning_starts", "higher"),
    ("utd1", "overall_env_steps_per_s", "UTD 1: env steps/s over all of learn()", "higher"),
    ("utd20", "steady_grad_steps_per_s", "UTD 20: steady gradient steps/s", "higher"),
    ("utd20", "steady_env_steps_per_s", "UTD 20: steady env steps/s", "higher"),
    ("utd20", "first_update_step_s", "UTD 20: first update step (compile + 20 updates) [s]", "lower"),
    ("utd20", "learn_wall_s", "UTD 20: learn() wall time, {steps20} steps [s]", "lower"),
    ("utd1", "predict_p50_us", "predict() latency p50 [us]", "lower"),
    ("utd1", "predict_p99_us", "predict() latency p99 [us]", "lower"),
]


def fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if abs(x) >= 100:
        return f"{x:,.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    if abs(x) >= 1:
        return f"{x:.2f}"
    return f"{x:.3f}"


def aggregate(results: list[dict[str, Any]]) -> dict[tuple[str, str, str], list[float]]:
    values: dict[tuple[str, str, str], list[float]] = {}
    for r in results:
        if r.get("status") != "ok" or "metrics" not in r:
            continue
        for key, val in r["metrics"].items():
            values.setdefault((r["lib"], r["mode"], key), []).append(val)
        if "construct_s" in r:
            values.setdefault((r["lib"], r["mode"], "construct_s"), []).append(r["construct_s"])
    return values


def results_table(args: argparse.Namespace, libs: list[str], results: list[dict[str, Any]]) -> str:
    values = aggregate(results)
    show_range = args.repeats > 1
    head = ["metric"] + [LABEL[lib] for lib in libs]
    others = [lib for lib in ("sb3", "sbx") if lib in libs and "sbx_fast" in libs]
    head += [f"sbx_fast/{LABEL[o]}" for o in others] + ["better"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 2) + ["---"]) + "|"]
    for mode, key, label, better in ROWS:
        if mode not in args.modes:
            continue
        label = label.format(steps1=args.steps, steps20=args.steps_utd20)
        med = {}
        cells = [label]
        for lib in libs:
            vals = values.get((lib, mode, key))
            if not vals:
                cells.append("-")
                continue
            med[lib] = statistics.median(vals)
            cell = fmt(med[lib])
            if show_range and len(vals) > 1:
                cell += f" ({fmt(min(vals))}-{fmt(max(vals))})"
            cells.append(cell)
        for o in others:
            # A ratio of a noise-level (negative) warm-up overhead would mean nothing.
            ok = "sbx_fast" in med and o in med and med[o] > 0 and med["sbx_fast"] > 0
            cells.append(f"{med['sbx_fast'] / med[o]:.2f}x" if ok else "-")
        cells.append(better)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def header(
    args: argparse.Namespace,
    machine: dict[str, Any],
    probes: dict[str, dict[str, Any]],
    command: str,
    results: list[dict[str, Any]],
) -> str:
    lines = ["# SAC on Pendulum-v1: sbx_fast vs SB3 (PyTorch) vs SBX (sbx-rl)", ""]
    lines.append(f"- date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    lines.append(f"- command: `{command}`")
    lines.append(
        f"- machine: {machine['cpu']}, {machine['logical_cores']} logical cores ({machine['usable_cores']} usable); "
        f"{platform.system()} {platform.release()}; Python {machine['python']}"
    )
    gpus = machine.get("gpus")
    jax_kinds = sorted(
        {p["backend"].get("jax_device_kind") for p in probes.values() if "backend" in p and "jax_device_kind" in p["backend"]}
    )
    lines.append(
        f"- GPU: {'; '.join(gpus) if gpus else 'none found by nvidia-smi'}; JAX device kind: {', '.join(jax_kinds) or '-'}"
    )
    pinned = pinned_cores(args.threads, not args.no_pin)
    lines.append(
        f"- threads: {args.threads} for every library: {'/'.join(THREAD_VARS)}={args.threads}, "
        f"torch.set_num_threads({args.threads}), XLA_FLAGS=`{worker_env(args)['XLA_FLAGS']}`, "
        + (f"each worker pinned to cores {pinned} (sched_setaffinity)" if pinned else "no pinning (all usable cores)")
    )
    loads = [r[k] for r in results for k in ("loadavg_start", "loadavg_end") if k in r]
    if loads:
        lines.append(
            f"- 1-minute load average seen by the workers: {min(loads):.2f} to {max(loads):.2f} "
            f"on {machine['usable_cores']} cores (above the thread count means other processes competed)"
        )
    lines.append(f"- torch device: `{args.device}`; JAX_PLATFORMS=`{jax_platform(args)}`")
    for lib, p in probes.items():
        b = p.get("backend", {})
        if "jax_devices" in b:
            lines.append(f"  - {LABEL[lib]} ran on JAX devices {b['jax_devices']} (backend {b.get('jax_backend')})")
        if lib == "sb3" and b:
            lines.append(
                f"  - SB3: torch threads {b.get('torch_num_threads')} (interop {b.get('torch_num_interop_threads')})"
                + (f", CUDA device {b['torch_cuda_device']}" if "torch_cuda_device" in b else "")
            )
    precisions = sorted(
        {
            p["backend"]["jax_default_matmul_precision"]
            for p in probes.values()
            if "jax_default_matmul_precision" in p.get("backend", {})
        }
    )
    sb3_backend = probes.get("sb3", {}).get("backend", {})
    lines.append(
        f"- matmul precision: JAX `jax_default_matmul_precision` = {', '.join(precisions) or '-'} "
        f"(None = XLA default); torch float32_matmul_precision = {sb3_backend.get('torch_float32_matmul_precision', '-')}, "
        f"torch.backends.cuda.matmul.allow_tf32 = {sb3_backend.get('torch_cuda_matmul_allow_tf32', '-')}. "
        "On a GPU, JAX's default precision computes float32 matmuls in TF32-class reduced precision on "
        "Ampere/Hopper (H100/H200) tensor cores, while torch's default does full FP32; on CPU both are FP32. "
        "`--jax-matmul-precision highest` makes JAX match torch."
    )
    lines.append("- versions:")
    for lib, p in probes.items():
        if p.get("status") == "ok":
            vers = ", ".join(f"{k} {v}" for k, v in p.get("versions", {}).items())
            lines.append(f"  - {LABEL[lib]}: {vers}")
        else:
            lines.append(f"  - {LABEL[lib]}: skipped ({p.get('reason', '?')})")
    lines.append(
        f"- hyperparameters (all libraries): SAC('MlpPolicy', '{ENV_ID}', batch_size=256, "
        f"policy_kwargs=dict(net_arch={NET_ARCH}), learning_starts={args.learning_starts}, buffer_size=1_000_000, "
        f"train_freq=1, gradient_steps=1 or 20, seed={args.seed}), everything else at the library's default"
    )
    lines.append(
        f"- {args.repeats} repeat(s) per cell, each a fresh process, libraries alternated run by run; a cell is the "
        "median (min-max when repeated). Steady state starts "
        f"{args.skip} (UTD 1) / {args.skip_utd20} (UTD 20) env steps after learning_starts. "
        f"predict(): {args.predict_calls} single-observation deterministic calls after {args.predict_warmup} warm-up calls, "
        "on the model trained at UTD 1. Ratios are sbx_fast's value over the other's: "
        "above 1 is better where `better` says higher, below 1 where it says lower."
    )
    return "\n".join(lines)


def failures_text(results: list[dict[str, Any]]) -> str:
    lines = []
    for r in results:
        if r.get("status") == "failed":
            lines.append(f"- {LABEL.get(r['lib'], r['lib'])} {r['mode']}: {r.get('reason')}")
            if r.get("stderr_tail"):
                lines.append("```\n" + r["stderr_tail"] + "\n```")
    return "\n".join(lines)


def write_report(path: str, text: str, results: list[dict[str, Any]]) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        f.write(text + "\n")
    raw = os.path.splitext(path)[0] + ".jsonl"
    with open(raw, "w") as f:
        for r in results:
            f.write(json.dumps(r) + "\n")


def report_text(args, machine, probes, command, results, available) -> str:
    text = header(args, machine, probes, command, results) + "\n\n" + results_table(args, available, results)
    fails = failures_text(results)
    if fails:
        text += "\n\nFailed runs:\n" + fails
    return text


def run_parent(args: argparse.Namespace) -> int:
    command = " ".join(["python"] + [shlex.quote(a) for a in sys.argv])
    libs = [lib.strip() for lib in args.libs.split(",") if lib.strip()]
    for lib in libs:
        if lib not in LIBS:
            sys.exit(f"unknown library {lib!r} in --libs; choose from {', '.join(LIBS)}")
    t_begin = time.perf_counter()
    machine = machine_info()
    print(f"machine: {machine['cpu']}, {machine['logical_cores']} cores, GPUs: {machine.get('gpus', 'none')}", flush=True)
    print(
        f"threads: {args.threads}, XLA_FLAGS: {worker_env(args)['XLA_FLAGS']}",
        flush=True,
    )

    probes: dict[str, dict[str, Any]] = {}
    available = []
    for lib in libs:
        p = spawn(args, lib, "probe")
        if "Unknown flag in XLA_FLAGS" in p.get("stderr_tail", "") and not args.no_xla_thread_flags:
            # An XLA build without these CPU knobs aborts at start: rely on the pinning alone.
            print("  this XLA rejects the CPU thread flags: dropping them (pinning still bounds the threads)", flush=True)
            args.no_xla_thread_flags = True
            p = spawn(args, lib, "probe")
        probes[lib] = p
        if p.get("status") == "ok":
            available.append(lib)
            print(f"  {LABEL[lib]}: ok {p.get('versions', {})} {p.get('backend', {})}", flush=True)
        else:
            print(f"  {LABEL[lib]}: {p.get('status')} - {p.get('reason')}", flush=True)
            if p.get("stderr_tail"):
                print("    " + p["stderr_tail"].replace("\n", "\n    "), flush=True)

    results: list[dict[str, Any]] = []
    text = ""
    for rep in range(args.repeats):
        t_rep = time.perf_counter()
        for mode in args.modes:
            shift = rep % max(len(available), 1)
            for lib in available[shift:] + available[:shift]:  # alternate which library goes first
                r = spawn(args, lib, mode)
                r["repeat"] = rep
                results.append(r)
                m = r.get("metrics", {})
                if r.get("status") == "ok":
                    summary = (
                        f"steady {fmt(m.get('steady_env_steps_per_s'))} env steps/s, "
                        f"{fmt(m.get('steady_grad_steps_per_s'))} grad steps/s, learn() {fmt(m.get('learn_wall_s'))} s"
                    )
                    if "predict_p50_us" in m:
                        summary += f", predict p50 {fmt(m['predict_p50_us'])} us"
                else:
                    summary = f"{r.get('status')}: {r.get('reason')}\n{r.get('stderr_tail', '')}"
                print(f"[rep {rep + 1}/{args.repeats}] {LABEL[lib]:8s} {mode:5s} {summary}", flush=True)
                text = report_text(args, machine, probes, command, results, available)
                if args.out:  # after every run, so a run cut short still leaves its results
                    write_report(args.out, text, results)
        elapsed = time.perf_counter() - t_begin
        rep_s = time.perf_counter() - t_rep
        if args.budget_s and rep + 1 < args.repeats and elapsed + 1.2 * rep_s > args.budget_s:
            print(f"stopping after {rep + 1} repeat(s): another would pass --budget-s {args.budget_s}", flush=True)
            break
    if not available:
        text = header(args, machine, probes, command, results) + "\n\nNo library could be imported."
        if args.out:
            write_report(args.out, text, results)
    print("\n" + text, flush=True)
    return 0


# ----------------------------------------------------------------------------- main


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--libs", default=",".join(LIBS), help="comma-separated subset of sbx_fast,sb3,sbx (default all)")
    p.add_argument("--modes", default=",".join(MODES), help="comma-separated subset of utd1,utd20 (default both)")
    p.add_argument("--repeats", type=int, default=3, help="runs per library and mode (default 3)")
    p.add_argument("--steps", type=int, default=6000, help="total env steps of the UTD 1 run (default 6000)")
    p.add_argument(
        "--steps-utd20",
        type=int,
        default=2200,
        help="total env steps of the UTD 20 run (default 2200: 1200 past learning_starts)",
    )
    p.add_argument("--learning-starts", type=int, default=1000, help="SAC learning_starts (default 1000)")
    p.add_argument("--skip", type=int, default=100, help="learning steps left out of the UTD 1 steady state (default 100)")
    p.add_argument(
        "--skip-utd20", type=int, default=50, help="learning steps left out of the UTD 20 steady state (default 50)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed passed to every SAC (default 0)")
    p.add_argument(
        "--threads",
        type=int,
        default=default_threads(),
        help="CPU threads for every library (default: usable cores, at most 8)",
    )
    p.add_argument("--no-pin", action="store_true", help="don't pin workers to --threads cores")
    p.add_argument(
        "--no-xla-thread-flags",
        action="store_true",
        help="leave the XLA CPU thread flags out (used automatically if XLA rejects them)",
    )
    p.add_argument(
        "--device", default="cpu", help="torch device for SB3: cpu or cuda (JAX: JAX_PLATFORMS, else derived from this)"
    )
    p.add_argument(
        "--jax-matmul-precision",
        default="default",
        choices=["default", "highest", "high", "float32", "tensorfloat32", "bfloat16"],
        help="sets JAX_DEFAULT_MATMUL_PRECISION in the JAX workers (default: leave JAX's default)",
    )
    p.add_argument("--predict-calls", type=int, default=2000, help="timed predict() calls (default 2000; 0 skips)")
    p.add_argument("--predict-warmup", type=int, default=200, help="untimed predict() calls first (default 200)")
    p.add_argument("--out", default=None, help="write the markdown report here (and the raw runs beside it as .jsonl)")
    p.add_argument(
        "--budget-s", type=float, default=0, help="start no repeat that would end past this many seconds (0: no limit)"
    )
    p.add_argument("--worker-timeout", type=float, default=3600, help="seconds before a worker is killed (default 3600)")
    # worker side
    p.add_argument("--lib", choices=LIBS, help=argparse.SUPPRESS)
    p.add_argument("--mode", choices=MODES + ("probe",), default="utd1", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    for m in args.modes:
        if m not in MODES:
            p.error(f"unknown mode {m!r} in --modes; choose from {', '.join(MODES)}")
    if args.threads < 1:
        p.error("--threads must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.lib:
        return run_worker(args)
    return run_parent(args)


if __name__ == "__main__":
    sys.exit(main())
