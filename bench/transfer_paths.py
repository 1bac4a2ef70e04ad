"""Ways to move a small array between host and device, timed: which one a per-step driver should use.

On the GPU hosts we benchmark on, fetching a (1, 1) result with ``np.asarray`` costs about 0.45 ms more than
waiting for it (bench/results/gpu_*/step_overhead_*.jsonl), about four times the update's own kernel time at
UTD 1. This script times the alternatives on a tiny compiled function (a matmul chain of about 0.3 ms on a GPU,
so that "async" can be told apart from "blocking"):

- fetch: ``np.asarray`` of a device array; after ``copy_to_host_async``; after ``block_until_ready``;
  ``jax.device_get``; the result placed in pinned host memory by the compiled function itself (a ``device_put``
  to a ``pinned_host`` sharding inside ``jit``), then read; a host callback (``io_callback``) that hands the
  value to Python from inside the program;
- send: a numpy argument to the compiled call; ``device_put`` first; ``device_put`` to pinned host memory and
  the move to the device inside the program.

Each row is the p50 in microseconds over ``--calls`` calls after a warm-up; a variant the backend rejects
reports its error instead. Run: ``JAX_PLATFORMS=cuda python bench/transfer_paths.py`` (CPU works too).
"""

from __future__ import annotations

import argparse
import json
import threading
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from step_overhead import p50_us  # bench/ is on sys.path when this script runs


def work(x: jax.Array, w: jax.Array, depth: int) -> jax.Array:
    """A chain of small matmuls (sequential kernels, like an update) reduced to one (1, 1) value."""
    h = jnp.broadcast_to(x[:, :1], (256, 256)) * 0.0 + 1.0
    for _ in range(depth):
        h = jnp.tanh(h @ w)
    return h[:1, :1]


def measure(calls: int, depth: int) -> dict[str, Any]:
    dev = jax.devices()[0]
    w = jax.device_put(jnp.eye(256, dtype=jnp.float32) * 0.5)
    x_dev = jax.device_put(np.ones((1, 64), np.float32))
    x_np = np.ones((1, 64), np.float32)
    out: dict[str, Any] = {}

    def row(name: str, fn: Callable[[], Any]) -> None:
        try:
            out[name] = round(p50_us(fn, calls), 1)
        except Exception as exc:  # a memory kind or callback the backend does not support
            out[name] = f"error: {type(exc).__name__}: {str(exc).splitlines()[0][:160]}"

    f = jax.jit(lambda x, w: work(x, w, depth))
    row("compute, dispatch only", lambda: f(x_dev, w))
    row("compute + block_until_ready", lambda: f(x_dev, w).block_until_ready())
    row("compute + np.asarray", lambda: np.asarray(f(x_dev, w)))

    def async_then_fetch() -> np.ndarray:
        y = f(x_dev, w)
        y.copy_to_host_async()
        return np.asarray(y)

    row("compute + copy_to_host_async + np.asarray", async_then_fetch)

    def dispatch_async_only() -> jax.Array:
        y = f(x_dev, w)
        y.copy_to_host_async()
        return y

    row("compute dispatch + copy_to_host_async (no wait)", dispatch_async_only)

    def block_then_fetch() -> np.ndarray:
        y = f(x_dev, w)
        y.block_until_ready()
        return np.asarray(y)

    row("compute + block + np.asarray", block_then_fetch)
    row("compute + jax.device_get", lambda: jax.device_get(f(x_dev, w)))
    ready = f(x_dev, w)
    ready.block_until_ready()
    row("np.asarray of a fresh copy of a ready array", lambda: np.asarray(ready + 0))

    for kind in ("pinned_host", "unpinned_host"):
        try:
            host = jax.sharding.SingleDeviceSharding(dev, memory_kind=kind)
            g = jax.jit(lambda x, w, host=host: jax.device_put(work(x, w, depth), host))
            row(f"compute, result to {kind} inside jit, + np.asarray", lambda g=g: np.asarray(g(x_dev, w)))

            def block_host(g=g) -> np.ndarray:
                y = g(x_dev, w)
                y.block_until_ready()
                return np.asarray(y)

            row(f"compute, result to {kind} inside jit, + block + np.asarray", block_host)
        except Exception as exc:
            out[f"result to {kind}"] = f"error: {type(exc).__name__}: {str(exc).splitlines()[0][:160]}"

    # A host callback from inside the program: the value arrives on a runtime thread.
    from jax.experimental import io_callback

    slot: dict[str, Any] = {}
    arrived = threading.Event()

    def receive(v: np.ndarray) -> None:
        slot["v"] = np.array(v)
        arrived.set()

    def with_callback(x: jax.Array, w: jax.Array) -> None:
        io_callback(receive, None, work(x, w, depth), ordered=False)

    try:
        h = jax.jit(with_callback)

        def callback_fetch() -> np.ndarray:
            arrived.clear()
            h(x_dev, w)
            if not arrived.wait(2.0):
                raise TimeoutError("the callback did not arrive within 2 s")
            return slot["v"]

        row("compute, result sent by io_callback, + wait", callback_fetch)
    except Exception as exc:
        out["io_callback"] = f"error: {type(exc).__name__}: {str(exc)[:160]}"

    # Sending: the numpy input's copy to the device.
    row("numpy argument + block", lambda: f(x_np, w).block_until_ready())
    row("device_put + compute + block", lambda: f(jax.device_put(x_np), w).block_until_ready())
    row("device_put alone + block", lambda: jax.device_put(x_np).block_until_ready())
    try:
        pinned = jax.sharding.SingleDeviceSharding(dev, memory_kind="pinned_host")
        on_dev = jax.sharding.SingleDeviceSharding(dev, memory_kind="device")
        k = jax.jit(lambda x, w: work(jax.device_put(x, on_dev), w, depth))
        row("device_put to pinned_host alone + block", lambda: jax.device_put(x_np, pinned).block_until_ready())
        row(
            "device_put to pinned_host, moved inside jit, + block",
            lambda: k(jax.device_put(x_np, pinned), w).block_until_ready(),
        )
    except Exception as exc:
        out["pinned input"] = f"error: {type(exc).__name__}: {str(exc).splitlines()[0][:160]}"
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=300)
    p.add_argument("--depth", type=int, default=60, help="matmuls in the compiled function (its run time)")
    p.add_argument("--out", default=None, help="also write the result as one JSON line here")
    args = p.parse_args()
    dev = jax.devices()[0]
    row = {"device": f"{dev.device_kind} ({jax.default_backend()})", "jax": jax.__version__, "depth": args.depth}
    row["us_p50"] = measure(args.calls, args.depth)
    print(json.dumps(row, indent=1), flush=True)
    if args.out:
        with open(args.out, "a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
