"""PPO's update with target_kl None (no early stop compiled) against the update with the early stop compiled in.

Before commit 363eb20 every PPO program had the early stop: a test of approx_kl, a select of the parameters and
optimizer state in every minibatch, and a branch (CPU) or a second select (accelerators) around it; target_kl None
ran it with an infinite limit. A target_kl far above any approx_kl (1e9) builds that program again, so both
variants run the same math in one process, timed in alternation after a compiling warm-up (device driver, JAX
Pendulum, one PPO iteration per call):

    python bench/ppo_early_stop_ab.py                            # 64 worlds x 16 steps, 60 iterations per run
    python bench/ppo_early_stop_ab.py --n-envs 512 --iterations 20
"""

from __future__ import annotations

import argparse
import functools
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ab_timing import alternating_rates, print_rates  # noqa: E402  (bench/ is not a package)

from sbx_fast import PPO  # noqa: E402
from sbx_fast.agents.device_ppo import learn_on_policy  # noqa: E402
from sbx_fast.envs.pendulum import Pendulum  # noqa: E402

NEVER = 1e9  # a target_kl no approx_kl reaches: the early stop is compiled in and never triggers


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-envs", type=int, default=64)
    p.add_argument("--n-steps", type=int, default=16)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--net", default="128,128", help="hidden sizes of the policy and value networks")
    p.add_argument("--iterations", type=int, default=60, help="PPO iterations per timed learn()")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()

    per_iteration = args.n_envs * args.n_steps
    net = [int(n) for n in args.net.split(",")]
    models = {}
    for name, target_kl in ((f"early stop compiled in (target_kl {NEVER:g})", NEVER), ("target_kl None", None)):
        model = PPO(
            "MlpPolicy", Pendulum(), n_envs=args.n_envs, n_steps=args.n_steps, batch_size=per_iteration // 4,
            n_epochs=args.epochs, target_kl=target_kl, seed=0, policy_kwargs=dict(net_arch=net),
        )  # fmt: skip
        assert model._fns.config.early_stop == (target_kl is not None)
        learn_on_policy(model, 2 * per_iteration)  # compiles
        models[name] = model
    work = per_iteration * args.iterations
    runs = {name: functools.partial(learn_on_policy, model, work) for name, model in models.items()}
    rates = alternating_rates(runs, args.repeats, work=work)
    print(f"PPO device driver, JAX Pendulum, {args.n_envs} worlds x {args.n_steps} steps, {args.epochs} epochs, net {net}, "
          f"{args.iterations} iterations per run, {args.repeats} runs each (alternating)")  # fmt: skip
    print_rates(rates, "env steps/s")


if __name__ == "__main__":
    main()
