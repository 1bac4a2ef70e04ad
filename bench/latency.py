#!/usr/bin/env python
"""Per-call latency of one observation through a SAC actor: the exported policy (numpy runtime, onnxruntime)
against sbx_fast's ``predict()`` and SB3's ``predict()`` (torch), one thread, pinned to one core.

The robot's budget (issue 26): 30-60 Hz control, so well under a millisecond; the numpy runtime's target is <= 20 us
for a [256, 256] MLP. The actor is sbx_fast's SAC on the env's spaces (default: the elastic quadruped, 42 -> 8,
the thesis' robot), untrained (latency does not depend on the weights); SB3's SAC has the same network. The
observations are the env's own, from a random rollout. Each backend is timed in ``--rounds`` rounds of ``--calls``
single calls, the backends interleaved round by round (so that a change in the machine's load hits them alike),
after ``--warmup`` untimed calls; p50 / p99 over all timed calls. Before timing, the exported policies' actions are
checked against ``predict(deterministic=True)``.

    python bench/latency.py                                   # quadruped, [256, 256], all backends
    python bench/latency.py --env Pendulum-v1 --backends numpy,onnx,sbx_fast --calls 1000
    python bench/latency.py --record bench/results/latency_cpu   # append the record (.jsonl) and write the table (.md)

Needs the export extra (onnxruntime) for ``onnx`` and the bench extra (torch, stable-baselines3) for ``sb3``;
gymnasium[mujoco] for the robots.
"""

from __future__ import annotations

import os

# one thread everywhere, before numpy, torch or JAX load
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
).strip()

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

BACKENDS = ("numpy", "onnx", "onnx_session", "sbx_fast", "sb3", "torch_actor")
LABELS = {
    "numpy": "numpy runtime (`NumpyPolicy`)",
    "onnx": "onnxruntime (`OnnxPolicy`)",
    "onnx_session": "onnxruntime `session.run` alone",
    "sbx_fast": "sbx_fast `predict()` (JAX)",
    "sb3": "SB3 `predict()` (torch)",
    "torch_actor": "SB3 actor forward alone (torch, no_grad)",
}


def machine_info() -> dict[str, Any]:
    info: dict[str, Any] = {"platform": platform.platform(), "python": platform.python_version()}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "?")
    except OSError:
        info["cpu"] = platform.processor() or "?"
    info["logical_cores"] = os.cpu_count()
    info["load_average_1_5_15"] = list(os.getloadavg())
    return info


def versions() -> dict[str, str]:
    out = {}
    for name in ("numpy", "jax", "onnxruntime", "torch", "stable_baselines3", "sbx_fast"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = getattr(module, "__version__", "?")
    return out


def rollout_observations(env: Any, n: int, seed: int) -> np.ndarray:
    """``n`` observations of a random-action rollout (resetting at episode ends)."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(n):
        out.append(np.asarray(obs, np.float32))
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    return np.stack(out)


def build_backends(args: argparse.Namespace, observations: np.ndarray, tmp: pathlib.Path) -> dict[str, Callable]:
    import gymnasium as gym

    import sbx_fast  # noqa: F401 (registers the robots' env ids)
    from sbx_fast import SAC
    from sbx_fast.deploy import NumpyPolicy

    net = [int(n) for n in args.net.split(",")]
    model = SAC("MlpPolicy", gym.make(args.env), policy_kwargs=dict(net_arch=net), seed=0)
    expected = model.predict(observations[:64], deterministic=True)[0]
    calls: dict[str, Callable] = {}
    if "numpy" in args.backends:
        policy = NumpyPolicy.load(model.export(tmp / "policy", format="numpy"))
        np.testing.assert_allclose(np.stack([policy(o) for o in observations[:64]]), expected, atol=1e-5)
        calls["numpy"] = policy
    if "onnx" in args.backends or "onnx_session" in args.backends:
        from sbx_fast.deploy.onnx_policy import OnnxPolicy

        onnx_policy = OnnxPolicy(model.export(tmp / "policy", format="onnx"), threads=1)
        np.testing.assert_allclose(np.stack([onnx_policy(o) for o in observations[:64]]), expected, atol=1e-5)
        session = onnx_policy.session
        calls["onnx"] = onnx_policy
        calls["onnx_session"] = lambda o: session.run(["action"], {"obs": o[None]})[0]
    if "sbx_fast" in args.backends:
        calls["sbx_fast"] = lambda o: model.predict(o, deterministic=True)[0]
    if "sb3" in args.backends or "torch_actor" in args.backends:
        import stable_baselines3
        import torch

        torch.set_num_threads(1)
        sb3 = stable_baselines3.SAC("MlpPolicy", gym.make(args.env), policy_kwargs=dict(net_arch=net), device="cpu", seed=0)
        actor = sb3.actor

        def torch_forward(o: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return actor(torch.as_tensor(o[None])).numpy()

        calls["sb3"] = lambda o: sb3.predict(o, deterministic=True)[0]
        calls["torch_actor"] = torch_forward
    return {name: calls[name] for name in args.backends if name in calls}


def time_backends(calls: dict[str, Callable], observations: np.ndarray, args: argparse.Namespace) -> dict[str, Any]:
    timings: dict[str, list[int]] = {name: [] for name in calls}
    n_obs = len(observations)
    for call in calls.values():
        for i in range(args.warmup):
            call(observations[i % n_obs])
    clock = time.perf_counter_ns
    for r in range(args.rounds):
        order = list(calls)[r % len(calls) :] + list(calls)[: r % len(calls)]  # rotate who goes first
        for name in order:
            call, out = calls[name], timings[name]
            for i in range(args.calls):
                obs = observations[(r * args.calls + i) % n_obs]
                t = clock()
                call(obs)
                out.append(clock() - t)
    results = {}
    for name, ns in timings.items():
        us = np.asarray(ns, np.float64) / 1e3
        results[name] = {
            "p50_us": float(np.percentile(us, 50)),
            "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean()),
            "min_us": float(us.min()),
            "calls": len(us),
        }
    return results


def markdown(record: dict[str, Any]) -> str:
    a, m = record["args"], record["machine"]
    lines = [
        f"# predict latency, one observation, one thread ({record['date']})",
        "",
        f"`{record['command']}`",
        "",
        f"SAC actor {a['net']} on {a['env']} ({record['obs_dim']} -> {record['action_dim']}); {m['cpu']}, "
        f"{m['logical_cores']} logical cores, load average {m['load_average_1_5_15'][0]:.1f} at the start; pinned to "
        f"core {record['core']}; {a['rounds']} rounds x {a['calls']} calls per backend, interleaved, after "
        f"{a['warmup']} warm-up calls. Versions: {', '.join(f'{k} {v}' for k, v in record['versions'].items())}.",
        "",
        "| backend | p50 [us] | p99 [us] | mean [us] | min [us] |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for name, r in record["results"].items():
        lines.append(f"| {LABELS[name]} | {r['p50_us']:.1f} | {r['p99_us']:.1f} | {r['mean_us']:.1f} | {r['min_us']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="sbx_fast/ElasticQuadruped-v0", help="gymnasium id with Box spaces")
    p.add_argument("--net", default="256,256", help="the actor's hidden layers")
    p.add_argument("--backends", default=",".join(BACKENDS), help=f"comma-separated, of {BACKENDS}")
    p.add_argument("--calls", type=int, default=1000, help="timed calls per backend and round")
    p.add_argument("--rounds", type=int, default=5, help="rounds (backends interleaved)")
    p.add_argument("--warmup", type=int, default=300, help="untimed calls per backend first")
    p.add_argument("--core", type=int, default=-1, help="the core to pin to (-1: the last usable one; -2: no pinning)")
    p.add_argument("--record", default=None, help="path prefix: append the record to PREFIX.jsonl, write PREFIX.md")
    args = p.parse_args(argv)
    args.backends = [b for b in args.backends.split(",") if b]
    unknown = set(args.backends) - set(BACKENDS)
    if unknown:
        p.error(f"unknown backends {sorted(unknown)}; choose from {BACKENDS}")
    core = None
    if args.core != -2 and hasattr(os, "sched_setaffinity"):
        core = sorted(os.sched_getaffinity(0))[args.core] if args.core < 0 else args.core
        os.sched_setaffinity(0, {core})
    import gymnasium as gym

    import sbx_fast  # noqa: F401

    env = gym.make(args.env)
    observations = rollout_observations(env, 256, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        calls = build_backends(args, observations, pathlib.Path(tmp))
        machine = machine_info()
        results = time_backends(calls, observations, args)
    record = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "command": "python bench/latency.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "args": {k: v for k, v in vars(args).items() if k != "record"},
        "obs_dim": int(observations.shape[1]),
        "action_dim": int(np.prod(env.action_space.shape)),
        "core": core,
        "machine": machine,
        "versions": versions(),
        "results": results,
    }
    table = markdown(record)
    print(table)
    if args.record:
        prefix = pathlib.Path(args.record)
        prefix.parent.mkdir(parents=True, exist_ok=True)
        with open(prefix.with_suffix(".jsonl"), "a") as f:
            f.write(json.dumps(record) + "\n")
        prefix.with_suffix(".md").write_text(table)
    return record


if __name__ == "__main__":
    main()
