#!/usr/bin/env python
"""Where one single-env step of PPO's host driver goes: env steps/s of ``learn()`` after a warm-up, then the same
``learn()`` under ``cProfile`` (the functions with the most own time, and the cumulative time of the policy call and
the vec-env step per env step).

    python bench/ppo_step_profile.py                      # Pendulum-v1, n_steps 1024, 4096 timed env steps
    JAX_PLATFORMS=cuda python bench/ppo_step_profile.py   # the same with the policy on a GPU
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

from sbx_fast import PPO


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--n-steps", type=int, default=1024)
    p.add_argument("--steps", type=int, default=4096, help="timed env steps (and as many profiled)")
    p.add_argument("--top", type=int, default=18)
    args = p.parse_args()
    model = PPO("MlpPolicy", args.env, n_steps=args.n_steps, seed=0, verbose=0)
    model.learn(2 * args.n_steps)  # compiles
    start = time.perf_counter()
    model.learn(args.steps, reset_num_timesteps=False)
    seconds = time.perf_counter() - start
    print(f"{args.steps / seconds:,.0f} env steps/s, {seconds / args.steps * 1e6:.0f} us per env step (unprofiled)")
    profile = cProfile.Profile()
    profile.enable()
    model.learn(args.steps, reset_num_timesteps=False)
    profile.disable()
    stats = pstats.Stats(profile)
    per_step = {}
    for (_file, _line, name), (_cc, _nc, _tt, cumulative, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        if name in ("_collect_actions", "step_wait", "collect_rollouts", "train"):
            per_step[name] = max(per_step.get(name, 0.0), cumulative / args.steps * 1e6)
    print("cumulative us per env step under the profiler:", {k: round(v, 1) for k, v in sorted(per_step.items())})
    stats.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
