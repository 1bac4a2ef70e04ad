"""Control steps per second of the elastic robots: batched MJX (JAX) envs against the CPU MuJoCo gymnasium env.

For each robot and batch size B, the MJX env (wrapped in ``AutoResetWrapper``, as a training loop runs
it) steps B worlds with uniform random actions inside one jitted ``lax.scan``; the rate is
``B * steps / seconds`` after a warm-up call that compiles. The CPU gymnasium env steps one world at a
time in Python (random actions, reset when an episode ends); B worlds on one core cost B times as much,
so its rate is the same at every batch size (a ``SubprocVecEnv`` would multiply it by at most the number
of cores).

Usage::

    python bench/env_throughput.py                            # both robots, B = 1, 64, 1024, 4096
    python bench/env_throughput.py --robots neck --batch-sizes 1 64 --impl jax

It prints the JAX devices and the MJX implementation (``jax`` or ``warp``) used, then a markdown table.
Each MJX measurement runs in its own subprocess with a time limit (``--timeout``), so that one that hangs
or crashes leaves a note in its cell instead of stopping the run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

ROBOTS = ("quadruped", "neck")


def mjx_env(robot: str, impl: str):
    if robot == "quadruped":
        from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

        return ElasticQuadrupedMJX(impl=impl)
    from sbx_fast.envs.neck.mjx_env import TendonNeckMJX

    return TendonNeckMJX(impl=impl)


def cpu_env(robot: str):
    if robot == "quadruped":
        from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv

        return ElasticQuadrupedEnv()
    from sbx_fast.envs.neck.gym_env import TendonNeckEnv

    return TendonNeckEnv()


def steps_for(batch: int, budget: int) -> int:
    """Control steps per measured call: about ``budget`` world-steps, at least 5 and at most 200."""
    return int(np.clip(budget // batch, 5, 200))


def time_mjx(robot: str, batch: int, impl: str, budget: int) -> tuple[float, float, int]:
    """
    :return: control steps per second (all worlds together), compile seconds, steps per call
    """
    import jax
    import jax.numpy as jnp

    from sbx_fast.envs.jax_env import AutoResetWrapper

    env = AutoResetWrapper(mjx_env(robot, impl))
    n_steps = steps_for(batch, budget)

    @jax.jit
    def rollout(states, key):
        def body(carry, _):
            states, key = carry
            key, k_action = jax.random.split(key)
            actions = jax.random.uniform(k_action, (batch, env.action_size), minval=-1.0, maxval=1.0)
            return (jax.vmap(env.step)(states, actions), key), None

        (states, key), _ = jax.lax.scan(body, (states, key), None, length=n_steps)
        return states, key

    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), batch))
    key = jax.random.key(1)
    start = time.perf_counter()
    states, key = jax.block_until_ready(rollout(states, key))
    compile_seconds = time.perf_counter() - start
    start = time.perf_counter()
    states, key = jax.block_until_ready(rollout(states, key))
    seconds = time.perf_counter() - start
    if not bool(jnp.all(jnp.isfinite(states.reward))):
        raise RuntimeError(f"{robot}: non-finite rewards in the MJX rollout at batch {batch}")
    return batch * n_steps / seconds, compile_seconds, n_steps


def time_cpu(robot: str, n_steps: int) -> float:
    env = cpu_env(robot)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def worker(robot: str, batch: int, impl: str, budget: int) -> None:
    """Measure one (robot, batch) in this process and print the result as one JSON line."""
    rate, compile_seconds, n_steps = time_mjx(robot, batch, impl, budget)
    print("RESULT " + json.dumps({"rate": rate, "compile": compile_seconds, "steps": n_steps}), flush=True)


def measure(robot: str, batch: int, impl: str, budget: int, timeout: float) -> tuple[float, float, int] | str:
    """
    Run one measurement in a subprocess, so that a hung or crashed XLA run costs a table cell, not the run.

    :return: (rate, compile seconds, steps) or the reason there is none
    """
    command = [sys.executable, __file__, "--worker", robot, str(batch), "--impl", impl, "--budget", str(budget)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"no result in {timeout:.0f} s"
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            result = json.loads(line[len("RESULT ") :])
            return result["rate"], result["compile"], result["steps"]
    return f"failed (exit {done.returncode}): {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ''}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    parser.add_argument("--impl", default="jax", choices=["jax", "warp"], help="MJX implementation")
    parser.add_argument("--budget", type=int, default=20_000, help="world-steps per measured MJX call (about)")
    parser.add_argument("--cpu-steps", type=int, default=3000, help="steps of the CPU gymnasium env to time")
    parser.add_argument("--timeout", type=float, default=900, help="seconds allowed to one measurement (compile included)")
    parser.add_argument("--worker", nargs=2, metavar=("ROBOT", "BATCH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker[0], int(args.worker[1]), args.impl, args.budget)
        return

    from importlib.metadata import version

    import jax
    import mujoco

    print(f"jax {jax.__version__}, devices: {jax.devices()}")
    print(f"mujoco {mujoco.__version__}, mujoco-mjx {version('mujoco-mjx')}, MJX implementation: {args.impl}")
    print(f"host: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, python {platform.python_version()}")
    print(f"load average before: {os.getloadavg()[0]:.2f} (other processes share the CPU when this exceeds 0)")
    rows = []
    for robot in args.robots:
        cpu_rate = time_cpu(robot, args.cpu_steps)
        for batch in args.batch_sizes:
            result = measure(robot, batch, args.impl, args.budget, args.timeout)
            rows.append((robot, batch, result, cpu_rate))
            shown = result if isinstance(result, str) else f"MJX {result[0]:,.0f} steps/s (compile {result[1]:.0f} s)"
            print(f"  {robot} B={batch}: {shown}; CPU {cpu_rate:,.0f}", flush=True)

    print(f"load average after: {os.getloadavg()[0]:.2f}")
    device = jax.devices()[0]
    print(f"\nDevice: {device.platform} ({getattr(device, 'device_kind', '?')}), MJX `{args.impl}`\n")
    print("| robot | batch | MJX steps/s | CPU MuJoCo gymnasium steps/s (1 core) | MJX / CPU | compile (s) | steps timed |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for robot, batch, result, cpu_rate in rows:
        if isinstance(result, str):
            print(f"| {robot} | {batch} | {result} | {cpu_rate:,.0f} | | | |")
            continue
        rate, compile_seconds, n_steps = result
        ratio = rate / cpu_rate
        print(f"| {robot} | {batch} | {rate:,.0f} | {cpu_rate:,.0f} | {ratio:.2f} | {compile_seconds:.0f} | {n_steps} |")


if __name__ == "__main__":
    main()
