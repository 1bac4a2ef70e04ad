#!/usr/bin/env python
"""What Hindsight Experience Replay costs per gradient step: sbx_fast's HerReplayBuffer against SB3's.

DQN on ``BitFlippingEnv(n_bits=10)`` with 2 envs (SB3's HER performance test), ``train_freq=1``,
``gradient_steps=2``, ``batch_size`` 256: for each library the same model with ``HerReplayBuffer`` (n_sampled_goal=4,
"future") and with the plain Dict replay buffer. All models are built and warmed up first (buffer filled,
everything compiled), then ``--chunks`` rounds of ``learn(--chunk-steps)`` alternate between them, the order
flipping every round, so a load change on a shared machine hits all alike. Reported: the median time per gradient
step (a gradient step here comes with one vec-env step of two envs: collection included), and HER's extra cost
per gradient step (HER's time minus the plain buffer's).

    python bench/her_cost.py                       # ~2 minutes on 2 cores
    python bench/her_cost.py --libs sbx_fast       # without torch / SB3
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

KWARGS = dict(
    learning_rate=2e-3,
    train_freq=1,
    gradient_steps=2,
    learning_starts=200,
    exploration_final_eps=0.02,
    target_update_interval=100,
    batch_size=256,
    buffer_size=100_000,
    seed=0,
)


def build(lib: str, her: bool) -> Any:
    """DQN of ``lib`` on two BitFlippingEnv(10), with or without HER."""
    if lib == "sbx_fast":
        from sbx_fast import DQN, HerReplayBuffer
        from sbx_fast.common.env_util import make_vec_env
        from sbx_fast.envs import BitFlippingEnv
    else:
        from stable_baselines3 import DQN, HerReplayBuffer
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.envs import BitFlippingEnv
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=10), 2)
    extra: dict[str, Any] = {}
    if her:
        extra = dict(replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4))
    return DQN("MultiInputPolicy", env, device="cpu", **KWARGS, **extra)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--libs", nargs="+", default=["sbx_fast", "sb3"], choices=["sbx_fast", "sb3"])
    parser.add_argument("--chunks", type=int, default=5, help="timed rounds")
    parser.add_argument("--chunk-steps", type=int, default=1000, help="env steps (of both envs) per timed learn()")
    args = parser.parse_args()
    if "sb3" in args.libs:
        import torch

        torch.set_num_threads(1)
    models = {(lib, her): build(lib, her) for lib in args.libs for her in (True, False)}
    for model in models.values():
        model.learn(1000)  # warm-up: past learning_starts, compiled
    times: dict[tuple[str, bool], list[float]] = {key: [] for key in models}
    order = list(models)
    for round_ in range(args.chunks):
        for key in order if round_ % 2 == 0 else order[::-1]:
            model = models[key]
            start = time.perf_counter()
            model.learn(args.chunk_steps, reset_num_timesteps=False)
            n_grad = args.chunk_steps // 2 * KWARGS["gradient_steps"]
            times[key].append((time.perf_counter() - start) / n_grad)
    print("| library | buffer | ms per gradient step (with its env step) | HER's extra cost per gradient step |")
    print("|---|---|---|---|")
    for lib in args.libs:
        her, plain = statistics.median(times[(lib, True)]), statistics.median(times[(lib, False)])
        print(f"| {lib} | HerReplayBuffer | {her * 1e3:.3f} | {(her - plain) * 1e6:.0f} us |")
        print(f"| {lib} | DictReplayBuffer | {plain * 1e3:.3f} | |")


if __name__ == "__main__":
    main()
