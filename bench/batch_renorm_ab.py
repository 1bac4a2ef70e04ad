"""CrossQ with BatchRenorm as it was at an earlier commit against the current one, in one process (alternating).

The earlier ``sbx_fast/nets/batch_renorm.py`` is read with ``git show COMMIT:...`` and its ``BatchRenorm`` put in
place of the current one while the first model's programs are traced and compiled; both models (CrossQ, Pendulum-v1,
net_arch [256, 256] for actor and critic, learning_starts 1000, same seed) are then timed in alternating ``learn()``
chunks, so that only the BatchRenorm layer differs:

    python bench/batch_renorm_ab.py --base 329c72c                     # UTD 1, 7 chunks of 300 env steps each
    python bench/batch_renorm_ab.py --base 329c72c --gradient-steps 20 --chunk 40 --chunks 9
"""

from __future__ import annotations

import argparse
import functools
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ab_timing import alternating_rates, print_rates  # noqa: E402  (bench/ is not a package)
from ppo_device_ab import load_module_at  # noqa: E402

import sbx_fast.nets.batch_renorm as current  # noqa: E402
from sbx_fast import CrossQ  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", required=True, help="the commit whose batch_renorm.py is compared")
    p.add_argument("--gradient-steps", type=int, default=1)
    p.add_argument("--chunk", type=int, default=300, help="env steps per timed learn()")
    p.add_argument("--chunks", type=int, default=7)
    args = p.parse_args()

    base = load_module_at(args.base, "sbx_fast/nets/batch_renorm.py", "base_batch_renorm")
    layers = {f"base ({args.base})": base.BatchRenorm, "current": current.BatchRenorm}
    shipped = current.BatchRenorm
    models = {}
    for name, layer in layers.items():
        current.BatchRenorm = layer  # looked up when the critic and actor are traced (inside the first learn())
        try:
            model = CrossQ(
                "MlpPolicy",
                "Pendulum-v1",
                learning_starts=1000,
                gradient_steps=args.gradient_steps,
                policy_kwargs=dict(net_arch=[256, 256]),
                seed=0,
            )
            model.learn(1000 + 2 * args.chunk // args.gradient_steps + 50)  # fills the buffer, compiles
        finally:
            current.BatchRenorm = shipped
        models[name] = model
    runs = {name: functools.partial(model.learn, args.chunk, reset_num_timesteps=False) for name, model in models.items()}
    rates = alternating_rates(runs, args.chunks, work=args.chunk * args.gradient_steps)
    print_rates(rates, "gradient steps/s")


if __name__ == "__main__":
    main()
