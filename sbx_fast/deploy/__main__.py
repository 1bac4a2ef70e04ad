"""``python -m sbx_fast.deploy``: look at an exported policy, time it on this machine, or turn it into ONNX.

    python -m sbx_fast.deploy info policy.npz           # what it computes: inputs, layers, head, action
    python -m sbx_fast.deploy latency policy.npz        # p50 / p99 of one call here (numpy, one thread)
    python -m sbx_fast.deploy to-onnx policy.npz        # policy.onnx beside it (needs the onnx package)

Needs numpy only (and onnx for ``to-onnx``): it runs on the robot.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
from typing import Any

import numpy as np

from sbx_fast.deploy.policy_file import read_policy_file
from sbx_fast.deploy.runtime import NumpyPolicy


def describe(spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> str:
    """A few lines saying what an exported policy computes.

    :param spec: its description.
    :param arrays: its arrays.
    :return: the text.
    """
    kind = "deterministic" if spec["deterministic"] else f"stochastic ({spec['noise']['distribution']} noise)"
    lines = [f"{spec['algorithm']} policy, {kind}"]
    for part in spec["observation"]:
        name = "observation" if part["key"] is None else f"observation[{part['key']!r}]"
        extra = " normalized (VecNormalize)" if part.get("normalize") else ""
        extra += " / 255" if part.get("scale") else ""
        lines.append(f"  {name}: {part['space']} {tuple(part.get('shape', []))}{extra}")
    for layer in spec["layers"]:
        if layer["op"] == "dense":
            lines.append(f"  dense {arrays[layer['weight']].shape[0]} -> {arrays[layer['weight']].shape[1]}")
        else:
            lines.append(f"  {layer.get('fn', layer['op'])}")
    head, action = spec["head"], spec["action"]
    lines.append(f"  head: {head['kind']} ({arrays[head['mean']['weight']].shape[1]} outputs)")
    lines.append(f"  action: {action['space']} {tuple(action.get('shape', []))} {action.get('dtype', '')}")
    n_params = sum(int(a.size) for a in arrays.values())
    lines.append(f"  {n_params} numbers in {len(arrays)} arrays")
    return "\n".join(lines)


def sample_observation(spec: dict[str, Any], rng: np.random.Generator) -> Any:
    """A random observation of the policy's input (standard normal Boxes, valid indices otherwise)."""
    values = {}
    for part in spec["observation"]:
        shape = tuple(part.get("shape", []))
        if part["space"] == "box":
            value: Any = rng.standard_normal(shape).astype(np.float32)
        elif part["space"] == "discrete":
            value = np.int64(part.get("start", 0) + rng.integers(part["n"]))
        elif part["space"] == "multi_discrete":
            value = np.array([rng.integers(n) for n in part["nvec"]], np.int64).reshape(shape)
        else:
            value = rng.integers(0, 2, shape).astype(np.int8)
        values[part["key"]] = value
    return values.get(None, values)  # the array itself unless the observation is a Dict


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sbx_fast.deploy", description=__doc__.split("\n")[0])
    parser.add_argument("command", choices=["info", "latency", "to-onnx"])
    parser.add_argument("path", help="the .npz written by model.export(path, format='numpy')")
    parser.add_argument("--calls", type=int, default=5000, help="latency: timed calls")
    parser.add_argument("--out", default=None, help="to-onnx: the .onnx to write (default: beside the .npz)")
    args = parser.parse_args(argv)
    spec, arrays = read_policy_file(args.path)
    if args.command == "info":
        print(describe(spec, arrays))
    elif args.command == "latency":
        policy = NumpyPolicy(spec, arrays, seed=0)
        obs = sample_observation(spec, np.random.default_rng(0))
        for _ in range(200):
            policy(obs)
        times = np.empty(args.calls)
        for i in range(args.calls):
            t = time.perf_counter_ns()
            policy(obs)
            times[i] = time.perf_counter_ns() - t
        us = times / 1e3
        print(f"{args.calls} calls: p50 {np.percentile(us, 50):.1f} us, p99 {np.percentile(us, 99):.1f} us")
    else:
        from sbx_fast.deploy.onnx_graph import write_onnx_file

        out = pathlib.Path(args.out) if args.out else pathlib.Path(args.path).with_suffix(".onnx")
        print(write_onnx_file(out, spec, arrays))
    return 0


if __name__ == "__main__":
    sys.exit(main())
