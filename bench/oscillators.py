#!/usr/bin/env python
"""Trials per second of the oscillators' CMA-ES: the host form (Optuna's CmaEsSampler, one gymnasium episode of
CPU MuJoCo per trial, as on the robot) against the batched form (a whole population in one compiled, vmapped MJX
rollout), and the share of CMA-ES's own ask/tell in a batched generation (why ``cmaes`` on the host is enough).

A trial is one 5 s episode (300 control steps of 8 physics steps) of ``sbx_fast/ElasticQuadruped-v0`` trotting
with the task-space oscillators. The thesis's budgets: 250 trials for trot, 160 for pronk (45 and 25 minutes on
the robot, about 10 s a trial with resets).

    python bench/oscillators.py --host-trials 10 --populations 8,32 --out bench/results/oscillators_cpu.jsonl
    python bench/oscillators.py --parts batched --populations 64,512,4096 --out /tmp/oscillators_gpu.jsonl  # a GPU

Each record (one JSON line) has the form, the population, the trials/s, the compile time, the device.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from typing import Any


def _record(out: str | None, **values: Any) -> None:
    line = json.dumps(values)
    print(line, flush=True)
    if out:
        os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
        with open(out, "a") as f:
            f.write(line + "\n")


def host(trials: int, out: str | None) -> None:
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.oscillators import TaskSpaceOscillator

    env = gym.make("sbx_fast/ElasticQuadruped-v0")
    oscillator = TaskSpaceOscillator()
    device = f"cpu ({platform.processor() or platform.machine()}, 1 process)"
    try:
        from sbx_fast.optimize.host import optimize_host

        result = optimize_host(env, oscillator, n_trials=trials, top_k=1, n_final_episodes=1)
        seconds, form = result.seconds, "host"
    except ImportError:  # no Optuna (a bare GPU image): the episodes alone, which are nearly all of a trial's time
        import numpy as np

        from sbx_fast.optimize.objective import run_episode
        from sbx_fast.optimize.result import denormalize
        from sbx_fast.oscillators import OscillatorPolicy

        rng = np.random.default_rng(0)
        start = time.perf_counter()
        for i in range(trials):
            params = denormalize(oscillator, rng.uniform(0.2, 0.8, oscillator.n_params))
            run_episode(env, OscillatorPolicy(oscillator, params), seed=i)
        seconds, form = time.perf_counter() - start, "host (episodes only, no Optuna)"
    _record(out, form=form, population=1, trials=trials, trials_per_second=trials / seconds, seconds=seconds, device=device)


def batched(populations: list[int], calls: int, out: str | None) -> None:
    import jax
    import numpy as np

    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX
    from sbx_fast.optimize.batched import make_batch_evaluator
    from sbx_fast.optimize.result import denormalize
    from sbx_fast.oscillators import TaskSpaceOscillator

    device = jax.devices()[0]
    oscillator = TaskSpaceOscillator()
    env = ElasticQuadrupedMJX()
    for size in populations:
        evaluate = make_batch_evaluator(env, oscillator)
        rng = np.random.default_rng(size)
        population = denormalize(oscillator, rng.uniform(0.2, 0.8, (size, oscillator.n_params)))
        start = time.perf_counter()
        jax.block_until_ready(evaluate(population, jax.random.key(0)))
        compile_s = time.perf_counter() - start
        times = []
        for i in range(calls):
            start = time.perf_counter()
            jax.block_until_ready(evaluate(population, jax.random.key(i + 1)))
            times.append(time.perf_counter() - start)
        call_s = statistics.median(times)
        cma_s = _cma_overhead(oscillator.n_params, size)
        name = f"{device.platform} ({device.device_kind})"
        _record(out, form="batched", population=size, trials_per_second=size / call_s, call_seconds=call_s,
                compile_seconds=compile_s, cmaes_ask_tell_seconds=cma_s, device=name)  # fmt: skip


def _cma_overhead(n_params: int, size: int) -> float | None:
    """Median seconds of one generation of ``cmaes``'s ask and tell (no evaluation)."""
    try:
        import numpy as np
        from cmaes import CMA
    except ImportError:
        return None
    cma = CMA(mean=np.full(n_params, 0.5), sigma=1 / 6, bounds=np.tile([0.0, 1.0], (n_params, 1)), population_size=size)
    rng = np.random.default_rng(0)
    times = []
    for _ in range(20):
        start = time.perf_counter()
        cma.tell([(cma.ask(), float(v)) for v in rng.standard_normal(size)])
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", default="host,batched", help="host, batched or both (default: %(default)s)")
    parser.add_argument("--host-trials", type=int, default=10, help="trials of the host form (default: %(default)s)")
    parser.add_argument("--populations", default="8,32", help="population sizes of the batched form (default: %(default)s)")
    parser.add_argument("--calls", type=int, default=3, help="timed calls per population (median; default: %(default)s)")
    parser.add_argument("--out", default=None, help="append the records to this .jsonl file")
    args = parser.parse_args()
    parts = args.parts.split(",")
    if "host" in parts:
        host(args.host_trials, args.out)
    if "batched" in parts:
        batched([int(p) for p in args.populations.split(",")], args.calls, args.out)


if __name__ == "__main__":
    main()
