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


def success_rate(env: gym.Env, policy, n_episodes: int = 50, seed: int = 100) -> tuple[float, float, float]:
    """
    :return: fraction of episodes that reached the target, mean seconds to reach it (successes only),
        mean continuity cost ``100 * mean(((a_t+1 - a_t) / 2)^2)``
    """
    successes, times, continuity = 0, [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        done, steps, previous, costs = False, 0, None, []
        while not done:
            action = policy(obs)
            if previous is not None:
                costs.append(np.mean(((action - previous) / 2.0) ** 2))
            previous = action
            obs, _, terminated, truncated, info = env.step(action)
            steps, done = steps + 1, terminated or truncated
        if info["is_success"]:
            successes += 1
            times.append(steps / env.unwrapped.task.config.control_frequency)
        continuity.append(100 * np.mean(costs) if costs else 0.0)
    return successes / n_episodes, float(np.mean(times)) if times else float("nan"), float(np.mean(continuity))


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
    rate, seconds, cost = success_rate(eval_env, lambda obs: rng.uniform(-1, 1, 4))
    print(f"random policy: success {rate:.0%}, {seconds:.2f} s to the target, continuity cost {cost:.1f}")
    rate, seconds, cost = success_rate(eval_env, lambda obs: model.predict(obs, deterministic=True)[0])
    print(f"SAC ({args.timesteps} steps): success {rate:.0%}, {seconds:.2f} s to the target, continuity cost {cost:.1f}")


if __name__ == "__main__":
    main()
