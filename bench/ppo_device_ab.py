"""PPO's device driver against its version at an earlier commit, in one process (alternating, same programs).

The earlier ``sbx_fast/agents/device_ppo.py`` is read with ``git show COMMIT:...`` and imported beside the
current one; both drive their own PPO model on the JAX Pendulum (same seed and hyperparameters), timed in
alternation after a compiling warm-up, so that only the driver loop differs:

    python bench/ppo_device_ab.py --base 74b155e                 # 64 worlds x 16 steps, 60 iterations per run
    python bench/ppo_device_ab.py --base 74b155e --n-envs 512 --iterations 20
    python bench/ppo_device_ab.py --base HEAD --chunk-iterations 15   # the current driver, 15 iterations per call
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ab_timing import alternating_rates, print_rates  # noqa: E402  (bench/ is not a package)

import sbx_fast.agents.device_ppo as current  # noqa: E402
from sbx_fast import PPO  # noqa: E402
from sbx_fast.envs.pendulum import Pendulum  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def load_module_at(commit: str, path: str, name: str):
    """Import ``path`` as it was at ``commit`` under the module name ``name``."""
    source = subprocess.run(["git", "show", f"{commit}:{path}"], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    file = Path(tempfile.mkdtemp()) / f"{name}.py"
    file.write_text(source)
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # flax dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--base", required=True, help="the commit whose device_ppo.py is compared")
    p.add_argument("--n-envs", type=int, default=64)
    p.add_argument("--n-steps", type=int, default=16)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--iterations", type=int, default=60, help="PPO iterations per timed learn()")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument(
        "--chunk-iterations", type=int, default=None, help="the current driver's device_chunk_iterations (default: 1)"
    )
    args = p.parse_args()

    base = load_module_at(args.base, "sbx_fast/agents/device_ppo.py", "base_device_ppo")
    drivers = {f"base ({args.base})": base, "current": current}
    per_iteration = args.n_envs * args.n_steps
    models = {}
    for name, module in drivers.items():
        model = PPO(
            "MlpPolicy", Pendulum(), n_envs=args.n_envs, n_steps=args.n_steps, batch_size=per_iteration // 4,
            n_epochs=args.epochs, seed=0,
        )  # fmt: skip
        if name == "current" and args.chunk_iterations:
            model.device_chunk_iterations = args.chunk_iterations
        module.learn_on_policy(model, max(2, args.chunk_iterations or 1) * per_iteration)  # compiles
        models[name] = (model, module)
    work = per_iteration * args.iterations
    runs = {name: functools.partial(module.learn_on_policy, model, work) for name, (model, module) in models.items()}
    rates = alternating_rates(runs, args.repeats, work=work)
    print(f"PPO device driver, JAX Pendulum, {args.n_envs} worlds x {args.n_steps} steps, {args.epochs} epochs, "
          f"{args.iterations} iterations per run, {args.repeats} runs each (alternating)")  # fmt: skip
    print_rates(rates, "env steps/s")


if __name__ == "__main__":
    main()
