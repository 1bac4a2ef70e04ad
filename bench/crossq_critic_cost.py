#!/usr/bin/env python
"""What CrossQ's critic update costs by itself on this machine: the jitted forward and forward + backward of two
[256, 256] Q-networks over the joint batch (current and next states, 2 x 256 rows) in training mode, with and without
BatchRenorm, against the matmul work they contain (the FLOPs of the forward, input-gradient and weight-gradient
products of the 256 x 256 layer timed alone). This is the floor under CrossQ's UTD-1 env step that sbx_fast and SBX
share (same XLA, same products); what remains of the step is where the two libraries can differ.

    python bench/crossq_critic_cost.py
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import jax
import jax.numpy as jnp

from sbx_fast.nets.batch_renorm import BRNQEnsemble


def best_us(fn: Any, *args: Any, calls: int = 300, rounds: int = 5) -> float:
    """Best over ``rounds`` of the mean time of ``calls / rounds`` back-to-back calls, in microseconds."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls // rounds):
            out = fn(*args)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - start) / (calls // rounds) * 1e6)
    return best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rows", type=int, default=512, help="joint batch: 2 x batch_size")
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--obs-dim", type=int, default=3)
    p.add_argument("--act-dim", type=int, default=1)
    args = p.parse_args()
    key = jax.random.PRNGKey(0)
    obs = jax.random.normal(key, (args.rows, args.obs_dim))
    act = jax.random.normal(key, (args.rows, args.act_dim))
    for batch_norm in (True, False):
        net = BRNQEnsemble([args.width, args.width], batch_norm=batch_norm)
        variables = net.init(key, obs, act, train=False)
        stats = {"batch_stats": variables["batch_stats"]} if batch_norm else {}

        def loss(params: Any, stats: Any, net: BRNQEnsemble = net, batch_norm: bool = batch_norm) -> Any:
            if batch_norm:
                q, updates = net.apply({"params": params, **stats}, obs, act, train=True, mutable=["batch_stats"])
                return jnp.sum(q**2), updates
            return jnp.sum(net.apply({"params": params}, obs, act) ** 2), {}

        grad = jax.jit(lambda p, s, loss=loss: jax.value_and_grad(loss, has_aux=True)(p, s))
        forward = jax.jit(lambda p, s, loss=loss: loss(p, s)[0])
        print(
            f"2 critics {[args.width] * 2}, {args.rows} rows, BatchRenorm {batch_norm}: forward "
            f"{best_us(forward, variables['params'], stats):,.0f} us, forward + backward "
            f"{best_us(grad, variables['params'], stats):,.0f} us"
        )
    x = jax.random.normal(key, (2, args.rows, args.width))
    w = jax.random.normal(key, (2, args.width, args.width))
    products = {
        "x @ W (forward)": (jax.jit(lambda x, w: jnp.einsum("cbi,cio->cbo", x, w)), (x, w)),
        "dy @ W.T (input gradient)": (jax.jit(lambda d, w: jnp.einsum("cbo,cio->cbi", d, w)), (x, w)),
        "x.T @ dy (weight gradient)": (jax.jit(lambda x, d: jnp.einsum("cbi,cbo->cio", x, d)), (x, x)),
    }
    flops = 2 * 2 * args.rows * args.width * args.width
    total = 0.0
    for name, (fn, fn_args) in products.items():
        us = best_us(fn, *fn_args, calls=500)
        total += us
        rate = flops / us / 1e3
        print(f"hidden {args.width} x {args.width} layer of both critics, {name}: {us:,.0f} us ({rate:,.0f} GFLOP/s)")
    print(f"the three products of the hidden layer together: {total:,.0f} us")
    # The weight gradient with the activations' transpose materialized first (the barrier keeps XLA from folding
    # the transpose back into the product): what a layout change would cost.
    transposed = jax.jit(lambda x, d: jnp.einsum("cib,cbo->cio", jax.lax.optimization_barrier(jnp.swapaxes(x, 1, 2)), d))
    us = best_us(transposed, x, x, calls=500)
    print(f"the weight gradient after a materialized transpose of the activations: {us:,.0f} us")


if __name__ == "__main__":
    main()
