"""Train SAC to reach target poses with the tendon-driven neck; report its success rate next to a random policy's.

Needs the mujoco extra (``pip install -e ".[mujoco]"``).

    python examples/train_neck.py --timesteps 30000

Success: the platform within 10 mm and 5 degrees of the target (the episode then ends).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sbx_fast.envs  # noqa: F401  (registers sbx_fast/TendonNeck-v0)
from sbx_fast import SAC
from sbx_fast.envs.metrics import evaluate_neck


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--timesteps", type=int, default=30_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save", default="sac_neck")
    args = parser.parse_args()

    env = gym.make("sbx_fast/TendonNeck-v0")
    model = SAC("MlpPolicy", env, learning_rate=1e-3, learning_starts=1_000, gamma=0.95, verbose=1, seed=args.seed)
    model.learn(total_timesteps=args.timesteps, log_interval=20)
    model.save(args.save)

    eval_env = gym.make("sbx_fast/TendonNeck-v0")
    rng = np.random.default_rng(0)
    for name, policy in [
        ("random policy", lambda obs: rng.uniform(-1, 1, 4)),
        (f"SAC ({args.timesteps} steps)", lambda obs: model.predict(obs, deterministic=True)[0]),
    ]:
        result = evaluate_neck(eval_env, policy, n_episodes=50)
        print(
            f"{name}: success {result.success_rate:.0%}, {result.mean_time_to_target:.2f} s to the target, "
            f"continuity cost {result.continuity_cost:.1f}"
        )


if __name__ == "__main__":
    main()
