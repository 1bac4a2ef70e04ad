#!/usr/bin/env python
"""Where the time goes: one sbx_fast training run taken apart, a profiler trace summarized, the envs' own speed.

Three subcommands:

``steps``: train one sbx_fast model (``--algo``, ``--env``), warm it up (compiles, fills the buffer), then time
``--steps`` more env steps of ``learn()`` with the model's own methods wrapped (the env step, the action, storing,
the training call, logging: whichever of them the algorithm has), and print, per env step and per call (p50),
where the wall time went. ``--micro`` first times the round trips every per-step call pays before any math (a
jitted ``x + 1``: dispatch, ``block_until_ready``, a fetch, numpy inputs, ``device_put``). ``--cprofile`` runs the
same ``learn()`` again under ``cProfile`` (own time per function). ``--trace DIR`` writes a ``jax.profiler`` trace
of ``--trace-steps`` more env steps and summarizes it (as ``trace`` below).

``trace DIR``: a ``jax.profiler`` perfetto trace (``perfetto_trace.json.gz`` under DIR) per host thread and device
stream: events, their summed time, the time any of them ran (the union of their intervals, whose share of the
span says how busy the stream was) and the largest events of the busiest device stream.

``env``: control steps per second of the elastic robots: the batched MJX env (``AutoResetWrapper``, random
actions, one jitted ``lax.scan``) at each ``--batch-sizes`` against the CPU MuJoCo gymnasium env (one world, one
core); each MJX measurement in its own subprocess with a time limit, so one that hangs costs a cell, not the run.

    python bench/profiling.py steps --algo sac --env Pendulum-v1 --utd 1 --micro        # the host driver, CPU
    JAX_PLATFORMS=cuda python bench/profiling.py steps --algo sac --utd 20 --trace /tmp/trace
    python bench/profiling.py steps --algo ppo --env Pendulum-v1 --cprofile
    python bench/profiling.py steps --algo ppo --env mjx:quadruped --n-envs 512 --steps 65536 --trace /tmp/t
    python bench/profiling.py trace /tmp/trace --top 20
    python bench/profiling.py env --robots quadruped --batch-sizes 1 64 1024 4096

``--env`` takes a gymnasium id (host driver) or ``jax:pendulum``, ``mjx:quadruped``, ``mjx:neck`` (sbx_fast's JAX
envs: the device driver, the whole loop compiled; then only ``learn()`` as a whole is timed).
"""

from __future__ import annotations

import argparse
import collections
import cProfile
import gzip
import json
import os
import pathlib
import platform
import pstats
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

# Methods of the model (and its env) timed by ``steps`` where the algorithm has them; the first group runs inside
# train() / collect_rollouts() and is reported per call only (it is part of the enclosing phase's time).
PHASES = ("_sample_action", "_collect_actions", "_store_transition", "train", "_update_info_buffer", "_dump_logs")
NESTED = ("_jit_train", "_record_train_metrics", "predict")
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "off": dict(batch_size=256, policy_kwargs=dict(net_arch=[256, 256])),
    "on": dict(),
}


# ----------------------------------------------------------------------------- steps


def p50_us(fn: Callable[[], Any], n: int, warmup: int = 20) -> float:
    """Median wall time of ``fn()`` in microseconds over ``n`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def micro(n: int) -> dict[str, float]:
    """Round-trip costs of tiny compiled calls: what a per-step call pays before any math."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    add = jax.jit(lambda x: x + 1)
    add_many = jax.jit(lambda *xs: sum(x.astype(jnp.float32) for x in xs))
    x_dev, x_np = jnp.ones((1, 3), jnp.float32), np.ones((1, 3), np.float32)
    scalars, big = [np.int32(1)] * 6, np.ones((1, 64), np.float32)
    return {
        "jit call, device input, no fetch": p50_us(lambda: add(x_dev), n),
        "jit call + block_until_ready": p50_us(lambda: add(x_dev).block_until_ready(), n),
        "jit call + fetch (np.asarray)": p50_us(lambda: np.asarray(add(x_dev)), n),
        "jit call, numpy input, + fetch": p50_us(lambda: np.asarray(add(x_np)), n),
        "jit call, 6 numpy scalars, + fetch": p50_us(lambda: np.asarray(add_many(*scalars)), n),
        "device_put (1, 64) float32 + block": p50_us(lambda: jax.device_put(big).block_until_ready(), n),
    }


class PhaseTimer:
    """Wall time per named phase, by wrapping bound methods of an object (totals and every call)."""

    def __init__(self) -> None:
        self.calls: dict[str, list[float]] = collections.defaultdict(list)

    def wrap(self, obj: Any, name: str, label: str | None = None) -> bool:
        inner = getattr(obj, name, None)
        if not callable(inner):
            return False
        label = label or name

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.calls[label].append(time.perf_counter() - t0)

        setattr(obj, name, timed)
        return True

    def reset(self) -> None:
        self.calls.clear()


def make_model(args: argparse.Namespace) -> tuple[Any, bool]:
    """(model, device driver?) for ``--algo`` on ``--env``."""
    import sbx_fast

    cls = getattr(sbx_fast, {"sac": "SAC", "tqc": "TQC", "crossq": "CrossQ", "droq": "DroQ"}.get(args.algo, args.algo.upper()))
    on_policy = args.algo in ("ppo", "a2c")
    kwargs: dict[str, Any] = dict(ALGO_DEFAULTS["on" if on_policy else "off"], seed=0)
    if not on_policy:
        kwargs.update(learning_starts=args.learning_starts, gradient_steps=args.utd)
    if args.kwargs:
        kwargs.update(json.loads(args.kwargs))
    env: Any = args.env
    device_driver = args.env.startswith(("jax:", "mjx:"))
    if device_driver:
        kind, name = args.env.split(":", 1)
        if kind == "jax":
            from sbx_fast.envs.pendulum import Pendulum as Env
        elif name == "quadruped":
            from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX as Env
        else:
            from sbx_fast.envs.neck.mjx_env import TendonNeckMJX as Env
        env = Env()
        kwargs["n_envs"] = args.n_envs
    elif args.n_envs > 1:
        from sbx_fast.common.env_util import make_vec_env

        env = make_vec_env(args.env, n_envs=args.n_envs, seed=0)
    return cls("MlpPolicy", env, **kwargs), device_driver


def cmd_steps(args: argparse.Namespace) -> int:
    import jax

    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({jax.default_backend()}), jax {jax.__version__}; {platform.processor() or '?'}")
    if args.micro:
        print("\nround trips, p50 [us]:")
        for k, v in micro(args.micro_calls).items():
            print(f"  {k:40s} {v:9.1f}")
    model, device_driver = make_model(args)
    timer = PhaseTimer()
    wrapped = []
    if not device_driver:
        wrapped = [n for n in PHASES if timer.wrap(model, n)]
        wrapped += ["env.step"] if timer.wrap(model.env, "step", "env.step") else []
        nested = [n for n in NESTED if timer.wrap(model, n)]
    warm = args.warmup or (args.learning_starts + 100 if args.algo not in ("ppo", "a2c") else 2 * args.steps)
    t0 = time.perf_counter()
    model.learn(warm)  # compile and warm up (not timed)
    jax.block_until_ready(model.state)
    print(f"\nwarm-up: {warm} env steps in {time.perf_counter() - t0:.1f} s (compiles included)")
    timer.reset()
    t0 = time.perf_counter()
    model.learn(args.steps, reset_num_timesteps=False)
    jax.block_until_ready(model.state)
    wall = time.perf_counter() - t0
    print(f"{args.steps} env steps: {args.steps / wall:,.0f} env steps/s, {wall / args.steps * 1e6:,.1f} us per env step")
    if wrapped:
        print(f"\n{'phase':34s} {'us / env step':>14s} {'calls':>8s} {'p50 us / call':>14s}")
        accounted = 0.0
        for name in wrapped + nested:
            calls = timer.calls.get(name, [])
            if not calls:
                continue
            per_step = sum(calls) / args.steps * 1e6
            if name in wrapped:
                accounted += per_step
            label = name if name in wrapped else f"  (inside) {name}"
            print(f"{label:34s} {per_step:14.1f} {len(calls):8d} {statistics.median(calls) * 1e6:14.1f}")
        print(f"{'other (callbacks, loop)':34s} {wall / args.steps * 1e6 - accounted:14.1f}")
    if args.cprofile:
        profile = cProfile.Profile()
        profile.enable()
        model.learn(args.steps, reset_num_timesteps=False)
        profile.disable()
        print(f"\ncProfile of {args.steps} more env steps (own time):")
        pstats.Stats(profile).sort_stats("tottime").print_stats(args.top)
    if args.trace:
        with jax.profiler.trace(args.trace, create_perfetto_trace=True):
            t0 = time.perf_counter()
            model.learn(args.trace_steps, reset_num_timesteps=False)
            jax.block_until_ready(model.state)
            window = time.perf_counter() - t0
        print(f"\ntrace of {args.trace_steps} env steps ({window * 1e3:,.1f} ms) under {args.trace}:")
        print("\n".join(trace_lines(args.trace, args.top, window)))
    return 0


# ----------------------------------------------------------------------------- trace


def _union(intervals: list[tuple[float, float]]) -> float:
    """Total length covered by a set of (start, end) intervals."""
    total, end_seen = 0.0, float("-inf")
    for start, end in sorted(intervals):
        if end > end_seen:
            total += end - max(start, end_seen)
            end_seen = end
    return total


def summarize_trace(trace_dir: str, top: int) -> dict[str, Any]:
    """Per thread: events, summed and union time, span (ms); the largest events of the busiest device thread."""
    paths = sorted(pathlib.Path(trace_dir).rglob("perfetto_trace.json.gz"))
    if not paths:
        return {"error": f"no perfetto_trace.json.gz under {trace_dir}"}
    with gzip.open(paths[-1]) as f:
        data = json.load(f)
    events = data["traceEvents"] if isinstance(data, dict) else data
    threads = {(e.get("pid"), e.get("tid")): e["args"]["name"] for e in events if e.get("name") == "thread_name"}
    procs = {e.get("pid"): e["args"]["name"] for e in events if e.get("name") == "process_name"}
    per_thread: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
    per_op: dict[str, dict[str, list[float]]] = collections.defaultdict(lambda: collections.defaultdict(lambda: [0.0, 0]))
    for e in events:
        if e.get("ph") != "X" or e.get("name", "").startswith("$"):  # "$..." are Python frames
            continue
        pid = e.get("pid")
        thread = f"{procs.get(pid, pid)}/{threads.get((pid, e.get('tid')), e.get('tid'))}"
        start, dur = float(e.get("ts", 0.0)), float(e.get("dur", 0.0))
        per_thread[thread].append((start, start + dur))
        op = per_op[thread][e.get("name", "?")]
        op[0] += dur
        op[1] += 1
    rows = [
        dict(
            thread=thread,
            events=len(iv),
            sum_ms=sum(b - a for a, b in iv) / 1e3,
            union_ms=_union(iv) / 1e3,
            span_ms=(max(b for _, b in iv) - min(a for a, _ in iv)) / 1e3,
        )
        for thread, iv in per_thread.items()
    ]
    rows.sort(key=lambda r: -r["union_ms"])
    device_rows = [r for r in rows if "GPU" in r["thread"] or "device" in r["thread"].lower()]
    busiest = (device_rows or rows)[0]["thread"] if rows else None
    ops = sorted(per_op[busiest].items(), key=lambda kv: -kv[1][0])[:top] if busiest else []
    return dict(threads=rows[:top], busiest=busiest, ops=[dict(name=n[:90], ms=t / 1e3, count=int(c)) for n, (t, c) in ops])


def trace_lines(trace_dir: str, top: int, window_s: float | None = None) -> list[str]:
    s = summarize_trace(trace_dir, top)
    if "error" in s:
        return [s["error"]]
    lines = ["| thread | events | sum [ms] | union [ms] | span [ms] | busy |", "|---|---:|---:|---:|---:|---:|"]
    for t in s["threads"]:
        span = window_s * 1e3 if window_s else t["span_ms"]
        lines.append(
            f"| {t['thread'][:70]} | {t['events']:,} | {t['sum_ms']:,.2f} | {t['union_ms']:,.2f} | {t['span_ms']:,.2f} "
            f"| {t['union_ms'] / max(span, 1e-9):.0%} |"
        )
    lines += ["", "busy: the union over the traced window (or, without one, over the thread's span)."]
    lines += ["", f"largest events of `{s['busiest']}`:", "", "| event | ms | count |", "|---|---:|---:|"]
    lines += [f"| `{op['name']}` | {op['ms']:,.3f} | {op['count']:,} |" for op in s["ops"]]
    return lines


def cmd_trace(args: argparse.Namespace) -> int:
    print("\n".join(trace_lines(args.trace_dir, args.top)))
    return 0


# ----------------------------------------------------------------------------- env


def _mjx_env(robot: str, impl: str) -> Any:
    if robot == "quadruped":
        from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

        return ElasticQuadrupedMJX(impl=impl)
    from sbx_fast.envs.neck.mjx_env import TendonNeckMJX

    return TendonNeckMJX(impl=impl)


def _cpu_rate(robot: str, n_steps: int) -> float:
    if robot == "quadruped":
        from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv as Env
    else:
        from sbx_fast.envs.neck.gym_env import TendonNeckEnv as Env
    env = Env()
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def _mjx_rate(robot: str, batch: int, impl: str, budget: int) -> dict[str, float]:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from sbx_fast.envs.jax_env import AutoResetWrapper

    env = AutoResetWrapper(_mjx_env(robot, impl))
    n_steps = int(np.clip(budget // batch, 5, 200))

    @jax.jit
    def rollout(states: Any, key: jax.Array) -> Any:
        def body(carry: Any, _: Any) -> Any:
            states, key = carry
            key, k_action = jax.random.split(key)
            actions = jax.random.uniform(k_action, (batch, env.action_size), minval=-1.0, maxval=1.0)
            return (jax.vmap(env.step)(states, actions), key), None

        return jax.lax.scan(body, (states, key), None, length=n_steps)[0]

    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), batch))
    start = time.perf_counter()
    states, key = jax.block_until_ready(rollout(states, jax.random.key(1)))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    states, key = jax.block_until_ready(rollout(states, key))
    seconds = time.perf_counter() - start
    if not bool(jnp.all(jnp.isfinite(states.reward))):
        raise RuntimeError(f"{robot}: non-finite rewards in the MJX rollout at batch {batch}")
    return dict(rate=batch * n_steps / seconds, compile_s=compile_s, steps=n_steps)


def cmd_env(args: argparse.Namespace) -> int:
    if args.worker:
        robot, batch = args.worker
        print("@@ENV " + json.dumps(_mjx_rate(robot, int(batch), args.impl, args.budget)), flush=True)
        return 0
    import jax

    print(f"jax {jax.__version__}, devices {jax.devices()}; MJX implementation {args.impl}; {os.cpu_count()} CPUs")
    print("\n| robot | batch | MJX steps/s | CPU MuJoCo gymnasium steps/s (1 core) | MJX / CPU | compile [s] |")
    print("|---|---:|---:|---:|---:|---:|")
    for robot in args.robots:
        cpu = _cpu_rate(robot, args.cpu_steps)
        for batch in args.batch_sizes:
            cmd = [sys.executable, os.path.abspath(__file__), "env", "--worker", robot, str(batch)]
            cmd += ["--impl", args.impl, "--budget", str(args.budget)]
            try:
                out = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
                tagged = [json.loads(line[6:]) for line in out.stdout.splitlines() if line.startswith("@@ENV ")]
                cell = tagged[-1] if tagged else f"failed (exit {out.returncode})"
            except subprocess.TimeoutExpired:
                cell = f"no result in {args.timeout:.0f} s"
            if isinstance(cell, str):
                print(f"| {robot} | {batch} | {cell} | {cpu:,.0f} | | |", flush=True)
            else:
                print(
                    f"| {robot} | {batch} | {cell['rate']:,.0f} | {cpu:,.0f} | {cell['rate'] / cpu:.2f} "
                    f"| {cell['compile_s']:.0f} |",
                    flush=True,
                )
    return 0


# ----------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("steps", help="where one env step of learn() goes")
    s.add_argument("--algo", default="sac", help="sac, tqc, crossq, droq, ppo, ... (a class of sbx_fast)")
    s.add_argument("--env", default="Pendulum-v1", help="gymnasium id, or jax:pendulum, mjx:quadruped, mjx:neck")
    s.add_argument("--n-envs", type=int, default=1)
    s.add_argument("--utd", type=int, default=1, help="gradient steps per env step (off-policy)")
    s.add_argument("--learning-starts", type=int, default=200)
    s.add_argument("--kwargs", default="", help="more constructor arguments as JSON, e.g. '{\"n_steps\": 1024}'")
    s.add_argument("--steps", type=int, default=1000, help="timed env steps")
    s.add_argument("--warmup", type=int, default=0, help="untimed env steps first (default: learning_starts + 100)")
    s.add_argument("--micro", action="store_true", help="time the round trips of tiny jitted calls first")
    s.add_argument("--micro-calls", type=int, default=300)
    s.add_argument("--cprofile", action="store_true", help="then the same learn() under cProfile")
    s.add_argument("--trace", default=None, metavar="DIR", help="then a jax.profiler trace of --trace-steps env steps")
    s.add_argument("--trace-steps", type=int, default=30)
    s.add_argument("--top", type=int, default=20)
    t = sub.add_parser("trace", help="summarize a jax.profiler trace")
    t.add_argument("trace_dir")
    t.add_argument("--top", type=int, default=25)
    e = sub.add_parser("env", help="control steps/s of the MJX robots against CPU MuJoCo")
    e.add_argument("--robots", nargs="+", default=["quadruped", "neck"], choices=["quadruped", "neck"])
    e.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    e.add_argument("--impl", default="jax", choices=["jax", "warp"], help="MJX implementation")
    e.add_argument("--budget", type=int, default=20_000, help="world-steps per measured MJX call (about)")
    e.add_argument("--cpu-steps", type=int, default=3000)
    e.add_argument("--timeout", type=float, default=900, help="seconds per MJX measurement (compile included)")
    e.add_argument("--worker", nargs=2, metavar=("ROBOT", "BATCH"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    return {"steps": cmd_steps, "trace": cmd_trace, "env": cmd_env}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
