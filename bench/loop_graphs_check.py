#!/usr/bin/env python
"""Do sbx_fast's loop command buffers (sbx_fast/common/loop_graphs.py) change what training computes, and what
do they save?

For each configuration below, trains one model with the GPU compile option (the default) and one with
``SBX_FAST_GPU_LOOP_GRAPHS=0`` (JAX's default command buffers: loops launched from the host), same seed, same
steps, in this process, then compares every entry of the two models' ``get_parameters()`` (parameters,
optimizer states, targets, counters) and prints the largest absolute difference, and the wall time of each
``learn()`` after a first, compiling call. The option changes only how the compiled program is launched, not its
kernels, so the parameters should agree bit for bit.

    JAX_PLATFORMS=cuda python bench/loop_graphs_check.py           # on the GPU machine (bench/gpu_loops.sh)
    python bench/loop_graphs_check.py --steps 400                  # on the CPU both runs are the same program

Configurations: SAC (host driver, gymnasium Pendulum-v1, UTD 1), DroQ (host driver, UTD 20), SAC with the device
driver on sbx_fast's JAX Pendulum (4 envs), PPO (host driver, 4 envs) and PPO with the device driver (16 envs).
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from sbx_fast import PPO, SAC, DroQ
from sbx_fast.common import loop_graphs
from sbx_fast.common.vec_env import make_vec_env
from sbx_fast.envs.pendulum import Pendulum


def configs(steps: int) -> dict[str, tuple[Callable[[], Any], int]]:
    """name -> (a function building the model, timesteps per learn() call)."""
    small = dict(net_arch=[64, 64])
    return {
        "sac_host_utd1": (lambda: SAC("MlpPolicy", "Pendulum-v1", learning_starts=100, seed=0), steps),
        "droq_host_utd20": (lambda: DroQ("MlpPolicy", "Pendulum-v1", learning_starts=100, seed=0), max(steps // 5, 100)),
        "sac_device_4envs": (
            lambda: SAC("MlpPolicy", Pendulum(), n_envs=4, learning_starts=100, seed=0, policy_kwargs=small),
            steps * 4,
        ),
        "ppo_host_4envs": (
            lambda: PPO("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=4, seed=0), n_steps=256, seed=0),
            steps * 4,
        ),
        "ppo_device_16envs": (lambda: PPO("MlpPolicy", Pendulum(), n_envs=16, n_steps=64, seed=0), steps * 16),
    }


def train(build: Callable[[], Any], timesteps: int, loop_graphs_on: bool) -> tuple[dict[str, Any], float]:
    """(get_parameters() after two learn() calls, wall time of the second) with the option on or off."""
    os.environ[loop_graphs.SWITCH_ENV] = "1" if loop_graphs_on else "0"
    model = build()
    model.learn(timesteps)  # compiles
    t0 = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    return model.get_parameters(), time.perf_counter() - t0


def max_difference(a: Any, b: Any) -> float:
    """The largest absolute difference over all leaves of two nested dicts of arrays (inf if shapes differ)."""
    leaves_a, leaves_b = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    if len(leaves_a) != len(leaves_b):
        return float("inf")
    worst = 0.0
    for x, y in zip(leaves_a, leaves_b, strict=True):
        x, y = np.asarray(x), np.asarray(y)
        if x.shape != y.shape:
            return float("inf")
        if x.size:
            worst = max(worst, float(np.max(np.abs(x.astype(np.float64) - y.astype(np.float64)))))
    return worst


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=1000, help="env steps per learn() call and env (default 1000)")
    p.add_argument("--only", default=None, help="comma-separated subset of the configurations")
    args = p.parse_args()
    device = jax.devices()[0]
    print(f"# loop command buffers: on vs off ({device.platform}: {device.device_kind}; jax {jax.__version__})")
    print(f"option when on: {loop_graphs.loop_compiler_options(device.platform)}")
    print("| run | timesteps | learn() on [s] | learn() off [s] | off / on | max abs parameter difference |")
    print("|---|---:|---:|---:|---:|---:|")
    chosen = set(args.only.split(",")) if args.only else None
    for name, (build, timesteps) in configs(args.steps).items():
        if chosen is not None and name not in chosen:
            continue
        params_on, t_on = train(build, timesteps, True)
        params_off, t_off = train(build, timesteps, False)
        diff = max_difference(params_on, params_off)
        print(f"| {name} | {timesteps} | {t_on:.2f} | {t_off:.2f} | {t_off / t_on:.2f}x | {diff:.3g} |", flush=True)
    os.environ.pop(loop_graphs.SWITCH_ENV, None)


if __name__ == "__main__":
    main()
