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
"""

from __future__ import annotations

import argparse
import platform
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    parser.add_argument("--impl", default="jax", choices=["jax", "warp"], help="MJX implementation")
    parser.add_argument("--budget", type=int, default=20_000, help="world-steps per measured MJX call (about)")
    parser.add_argument("--cpu-steps", type=int, default=3000, help="steps of the CPU gymnasium env to time")
    args = parser.parse_args()

    import jax
    import mujoco
    from mujoco import mjx  # noqa: F401

    from importlib.metadata import version

    print(f"jax {jax.__version__}, devices: {jax.devices()}")
    print(f"mujoco {mujoco.__version__}, mujoco-mjx {version('mujoco-mjx')}, MJX implementation: {args.impl}")
    print(f"host: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    rows = []
    for robot in args.robots:
        cpu_rate = time_cpu(robot, args.cpu_steps)
        for batch in args.batch_sizes:
            rate, compile_seconds, n_steps = time_mjx(robot, batch, args.impl, args.budget)
            rows.append((robot, batch, rate, cpu_rate, compile_seconds, n_steps))
            print(f"  {robot} B={batch}: MJX {rate:,.0f} steps/s (compile {compile_seconds:.0f} s), CPU {cpu_rate:,.0f}", flush=True)

    device = jax.devices()[0]
    print(f"\nDevice: {device.platform} ({getattr(device, 'device_kind', '?')}), MJX `{args.impl}`\n")
    print("| robot | batch | MJX steps/s | CPU MuJoCo gymnasium steps/s (1 core) | MJX / CPU | compile (s) | steps timed |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for robot, batch, rate, cpu_rate, compile_seconds, n_steps in rows:
        print(f"| {robot} | {batch} | {rate:,.0f} | {cpu_rate:,.0f} | {rate / cpu_rate:.2f} | {compile_seconds:.0f} | {n_steps} |")


if __name__ == "__main__":
    main()
