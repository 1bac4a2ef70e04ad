"""Train SAC to trot the elastic quadruped forward, then compare its speed with a random policy's.

Needs the mujoco extra (``pip install -e ".[mujoco]"``). On a 2-core CPU, 100k steps take about an
hour; ``--timesteps 20000`` gives a first look in a few minutes.

    python examples/train_quadruped.py --timesteps 100000
    python examples/train_quadruped.py --task pronk

The same script runs on Stable-Baselines3 with ``from stable_baselines3 import SAC``.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sbx_fast.envs  # noqa: F401  (registers sbx_fast/ElasticQuadruped-v0)
from sbx_fast import SAC
from sbx_fast.envs.metrics import evaluate_quadruped

ENV_IDS = {"trot": "sbx_fast/ElasticQuadruped-v0", "pronk": "sbx_fast/ElasticQuadrupedPronk-v0"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="trot", choices=sorted(ENV_IDS))
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save", default="sac_quadruped")
    args = parser.parse_args()

    env = gym.make(ENV_IDS[args.task])
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=300_000,
        learning_starts=5_000,
        batch_size=256,
        gamma=0.995,  # a long horizon: a lunge forward that ends in a fall must lose to 5 s of trotting
        policy_kwargs=dict(net_arch=[256, 256]),
        verbose=1,
        seed=args.seed,
    )
    model.learn(total_timesteps=args.timesteps, log_interval=10)
    model.save(args.save)

    eval_env = gym.make(ENV_IDS[args.task])
    rng = np.random.default_rng(0)
    for name, policy in [
        ("random policy", lambda obs: rng.uniform(-1, 1, 8)),
        (f"SAC ({args.timesteps} steps)", lambda obs: model.predict(obs, deterministic=True)[0]),
    ]:
        result = evaluate_quadruped(eval_env, policy, n_episodes=5)
        print(
            f"{name}: mean forward speed {result.mean_speed:+.3f} m/s, return {result.mean_return:.1f}, "
            f"falls {result.fall_fraction:.0%}"
        )


if __name__ == "__main__":
    main()
