"""Device driver vs host driver: SAC's env steps/s and gradient steps/s on Pendulum.

Device driver: ``SAC("MlpPolicy", sbx_fast.envs.pendulum.Pendulum(), n_envs=N)`` (the whole loop compiled),
for N in --n-envs and, with several seeds, ``sbx_fast.train_seeds`` (one program vmapped over the seeds).
Host driver: ``SAC("MlpPolicy", "Pendulum-v1")`` on gymnasium. Same hyperparameters everywhere (SB3's
defaults unless given: train_freq 1, gradient_steps 1, batch 256, [256, 256]); note that with N worlds and
gradient_steps 1 the update-to-data ratio is 1/N (the UTD column): pass --utd-matched to give every
configuration one gradient step per transition (gradient_steps = N).

Compilation is excluded: a single model runs a warm-up learn() first (same chunk length, so the timed run
reuses the program); for several seeds the first chunk (which compiles) is left out of the timing.

    python bench/device_driver.py                       # the full table (for the GPU: JAX_PLATFORMS=cuda)
    python bench/device_driver.py --quick               # a short CPU run (small network, few steps)
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax

from sbx_fast import SAC, train_seeds
from sbx_fast.envs.pendulum import Pendulum


def device_single(n_envs: int, vec_steps: int, chunk: int, kwargs: dict) -> tuple[float, float]:
    model = SAC("MlpPolicy", Pendulum(), n_envs=n_envs, seed=0, **kwargs)
    model.device_chunk_steps = chunk
    model.learn(chunk * n_envs)  # compiles; covers learning_starts
    updates = model._n_updates
    start = time.perf_counter()
    model.learn(vec_steps * n_envs, reset_num_timesteps=False)
    jax.block_until_ready(model.state)
    elapsed = time.perf_counter() - start
    return vec_steps * n_envs / elapsed, (model._n_updates - updates) / elapsed


def device_seeds(n_envs: int, n_seeds: int, vec_steps: int, chunk: int, kwargs: dict) -> tuple[float, float]:
    n_chunks = 1 + -(-vec_steps // chunk)  # the first one compiles and is not timed
    result = train_seeds(SAC, Pendulum(), seeds=range(n_seeds), total_timesteps=n_chunks * chunk * n_envs, n_envs=n_envs,
                         chunk_steps=chunk, **kwargs)  # fmt: skip
    elapsed = sum(result.chunk_seconds[1:])
    steps = sum(result.chunk_steps[1:])
    gradient_steps = kwargs["gradient_steps"]
    # Training phases after the first chunk (all of them: learning_starts falls in the first chunk).
    updates = steps // int(kwargs.get("train_freq", 1)) * gradient_steps
    # Over all seeds: each seed's env steps and updates count.
    return n_seeds * steps * n_envs / elapsed, n_seeds * updates / elapsed


def host(vec_steps: int, kwargs: dict) -> tuple[float, float]:
    model = SAC("MlpPolicy", "Pendulum-v1", seed=0, **kwargs)
    model.learn(max(kwargs.get("learning_starts", 100) + 50, 200))
    updates = model._n_updates
    start = time.perf_counter()
    model.learn(vec_steps, reset_num_timesteps=False)
    jax.block_until_ready(model.state)
    elapsed = time.perf_counter() - start
    return vec_steps / elapsed, (model._n_updates - updates) / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1, 16, 256])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--vec-steps", type=int, default=2000, help="timed vec-env steps per configuration")
    parser.add_argument("--chunk", type=int, default=500, help="vec-env steps per compiled chunk")
    parser.add_argument("--host-steps", type=int, default=2000, help="timed env steps of the host driver")
    parser.add_argument("--net", default="256,256", help="hidden layers of actor and critics")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--learning-starts", type=int, default=100)
    parser.add_argument("--utd-matched", action="store_true", help="gradient_steps = n_envs (UTD 1 everywhere)")
    parser.add_argument("--quick", action="store_true", help="short CPU run: net 64,64, 200 steps, chunk 100")
    args = parser.parse_args()
    if args.quick:
        args.net, args.vec_steps, args.chunk, args.host_steps = "64,64", 200, 100, 200
    net = [int(x) for x in args.net.split(",")]
    base = dict(batch_size=args.batch_size, learning_starts=args.learning_starts, policy_kwargs=dict(net_arch=net))
    device = jax.devices()[0]
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"
    print(f"# SAC on Pendulum ({device.platform}: {device.device_kind} x{jax.device_count()}; {machine})")
    print(f"# jax {jax.__version__}")
    utd_note = ", UTD matched" if args.utd_matched else ""
    print(f"# net {net}, batch {args.batch_size}, learning_starts {args.learning_starts}, chunk {args.chunk} vec-env steps,")
    print(f"# {args.vec_steps} timed vec-env steps per configuration{utd_note}\n")
    print("| driver | n_envs | seeds | UTD | env steps/s | gradient steps/s |")
    print("|---|---|---|---|---|---|")
    env_rate, grad_rate = host(args.host_steps, base)
    print(f"| host (gymnasium Pendulum-v1) | 1 | 1 | 1 | {env_rate:,.0f} | {grad_rate:,.0f} |", flush=True)
    for n_envs in args.n_envs:
        gradient_steps = n_envs if args.utd_matched else 1
        kwargs = dict(base, gradient_steps=gradient_steps)
        for n_seeds in args.seeds:
            if n_seeds == 1:
                env_rate, grad_rate = device_single(n_envs, args.vec_steps, args.chunk, kwargs)
            else:
                env_rate, grad_rate = device_seeds(n_envs, n_seeds, args.vec_steps, args.chunk, kwargs)
            utd = gradient_steps / n_envs
            row = f"| device (JAX Pendulum) | {n_envs} | {n_seeds} | {utd:.3g} | {env_rate:,.0f} | {grad_rate:,.0f} |"
            print(row, flush=True)


if __name__ == "__main__":
    main()
