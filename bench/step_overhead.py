"""Where one host-driver step of SAC goes: device round trips, transfers, and the phases of ``learn()``.

On a GPU, SAC at UTD 1 spends little of its time on the update's math (about 0.1 ms on an H100): the rest is
dispatch, host->device transfers of the staged transitions and scalars, and the device->host fetch of the next
action. This script measures each of those alone (micro-benchmarks), then times the phases of a real
``SAC.learn()`` (action fetch, env step, storing, the training call) by wrapping the model's methods, for the
training call as it ships and for variants:

- ``separate_args``: every host input of the training call its own argument (a dozen transfers instead of the
  one packed buffer that ships, see ``sbx_fast/common/host_transfer.py``);
- ``dynamic_steps`` / ``static_steps``: the loop over gradient steps with a traced trip count (a GPU while loop
  whose condition the host waits for every iteration, without XLA's loop command buffers) / with the trip count a
  compile-time constant; as shipped, the driver takes the constant on a GPU and the traced count on the CPU;
- ``device_action``: the next action left in device memory and fetched by a separate copy (as shipped, the
  program writes it to pinned host memory on a GPU: ``sbx_fast/common/host_transfer.py``);
- ``no_async_copy``: as shipped, without the early ``copy_to_host_async`` of the action;
- ``reuse_input``: as shipped, the packed input copied into the same numpy array every call;
- ``device_put_input``: as shipped, the packed input sent by ``jax.device_put`` before the call;
- ``gc_off``: as shipped, with Python's garbage collector off while timing;
- ``metrics_device``: the metrics (a few scalars the logger holds until the next phase) left in device memory
  (as shipped, the program writes them to pinned host memory on a GPU, like the action);
- ``metrics_stacked``: as shipped, the metrics stacked into one array before they go to host memory (one
  output instead of one per metric);
- ``metrics_dropped``: as shipped, the metrics never handed to the logger (a bound, not a way to ship).

Why the metrics: XLA's command buffer (CUDA graph) of the training program is re-recorded
(``command_buffer::update``) whenever a buffer it touches has moved since the last call. State and replay storage
are donated, so they stay put; metrics left on the device are fresh outputs, and the logger holds one phase's
metrics while the next call runs, so consecutive calls alternate between two sets of addresses
(``bench/command_buffer_log.py`` counts the updates).

Run:  ``JAX_PLATFORMS=cuda python bench/step_overhead.py`` (or on CPU, any ``JAX_PLATFORMS``).
"""

from __future__ import annotations

import argparse
import gc
import json
import re
import statistics
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def p50_us(fn: Callable[[], Any], n: int, warmup: int = 20) -> float:
    """Median wall time of ``fn()`` in microseconds over ``n`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def micro(n: int) -> dict[str, float]:
    """Round-trip costs of tiny compiled calls: what a per-step call pays before any math."""
    add = jax.jit(lambda x: x + 1)
    add_many = jax.jit(lambda *xs: sum(x.astype(jnp.float32) for x in xs))
    x_dev = jnp.ones((1, 3), jnp.float32)
    x_np = np.ones((1, 3), np.float32)
    scalars = [np.int32(1)] * 6
    packed = np.ones(6, np.int32)
    big = np.ones((1, 64), np.float32)
    return {
        "jit call, device input, no fetch": p50_us(lambda: add(x_dev), n),
        "jit call + block_until_ready": p50_us(lambda: add(x_dev).block_until_ready(), n),
        "jit call + fetch (np.asarray)": p50_us(lambda: np.asarray(add(x_dev)), n),
        "jit call, numpy input, + fetch": p50_us(lambda: np.asarray(add(x_np)), n),
        "jit call, 6 numpy scalars, + fetch": p50_us(lambda: np.asarray(add_many(*scalars)), n),
        "jit call, 1 packed array of 6, + fetch": p50_us(lambda: np.asarray(add_many(packed)), n),
        "device_put (1, 64) float32 + block": p50_us(lambda: jax.device_put(big).block_until_ready(), n),
    }


class PhaseTimer:
    """Accumulate wall time per named phase by wrapping bound methods of an object (totals and each call)."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.calls: dict[str, list[float]] = {}

    def wrap(self, obj: Any, name: str, label: str | None = None) -> None:
        inner = getattr(obj, name)
        label = label or name

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self.totals[label] = self.totals.get(label, 0.0) + dt
                self.counts[label] = self.counts.get(label, 0) + 1
                self.calls.setdefault(label, []).append(dt)

        setattr(obj, name, timed)

    def medians_us(self) -> dict[str, float]:
        return {k: round(statistics.median(v) * 1e6, 1) for k, v in self.calls.items()}

    def reset(self) -> None:
        self.totals.clear()
        self.counts.clear()
        self.calls.clear()


def separate_args_train(model: Any) -> Callable[..., Any]:
    """The training call with every host input its own argument (a dozen host->device copies per call)."""
    from sbx_fast.agents.off_policy import train_phase

    n_steps = int(getattr(model.replay_buffer, "n_steps", 1))
    jitted = jax.jit(
        partial(train_phase, model._fns, int(model.batch_size), float(model.gamma), n_steps), donate_argnums=(0, 1)
    )

    def call(layout, static_steps, state, data, host_inputs, sde_noise):
        chunk, counters, lr, stats, next_obs = unpack_host(host_inputs, layout)
        count, chunk_pos, pos, full, steps = (np.int32(c) for c in counters)
        return jitted(state, data, chunk, count, chunk_pos, pos, np.bool_(full), steps, lr, stats, next_obs, sde_noise)

    return call


def dynamic_steps_train(model: Any) -> Callable[..., Any]:
    """The shipped training call with the trip count always traced (one compile for every count)."""
    inner = model._jit_train

    def call(layout, static_steps, *rest):
        return inner(layout, None, *rest)

    call.lower = inner.lower  # type: ignore[attr-defined]
    return call


def static_steps_train(model: Any) -> Callable[..., Any]:
    """The shipped training call with the trip count the configured gradient_steps, a compile-time constant."""
    inner = model._jit_train

    def call(layout, static_steps, *rest):
        return inner(layout, int(model.gradient_steps), *rest)

    call.lower = inner.lower  # type: ignore[attr-defined]
    return call


def device_action_train(model: Any) -> Callable[..., Any]:
    """The packed training call with the next action left in device memory, fetched by a separate
    device->host copy (what shipped before actions were written to pinned host memory on a GPU)."""
    from sbx_fast.agents.off_policy import train_phase_packed

    n_steps = int(getattr(model.replay_buffer, "n_steps", 1))
    inner = partial(train_phase_packed, model._fns, int(model.batch_size), float(model.gamma), n_steps)

    def fn(layout, static_steps, state, data, host_inputs, sde_noise):
        return inner(layout, state, data, host_inputs, sde_noise, static_steps)

    return jax.jit(fn, static_argnums=(0, 1), donate_argnums=(2, 3))


class _NoAsyncCopy:
    """An action whose ``copy_to_host_async`` does nothing (reading it is a plain fetch)."""

    def __init__(self, value: jax.Array) -> None:
        self.value = value

    def copy_to_host_async(self) -> None:
        pass

    def block_until_ready(self) -> _NoAsyncCopy:
        self.value.block_until_ready()
        return self

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        return np.asarray(self.value, dtype=dtype)


def no_async_copy_train(model: Any) -> Callable[..., Any]:
    """The shipped training call, but the driver's early ``copy_to_host_async`` of the action is skipped."""
    inner = model._jit_train

    def call(*args: Any) -> Any:
        state, data, metrics, actions, sde_noise = inner(*args)
        return state, data, metrics, _NoAsyncCopy(actions), sde_noise

    call.lower = inner.lower  # type: ignore[attr-defined]
    return call


def reuse_input_train(model: Any) -> Callable[..., Any]:
    """The shipped training call, the packed input first copied into one persistent numpy array (the same host
    buffer every call)."""
    inner = model._jit_train
    keep: dict[str, np.ndarray] = {}

    def call(layout, static_steps, state, data, host_inputs, sde_noise):
        buf = keep.get("buf")
        if buf is None or buf.shape != host_inputs.shape:
            buf = keep["buf"] = np.empty_like(host_inputs)
        np.copyto(buf, host_inputs)
        return inner(layout, static_steps, state, data, buf, sde_noise)

    call.lower = inner.lower  # type: ignore[attr-defined]
    return call


def device_put_input_train(model: Any) -> Callable[..., Any]:
    """The shipped training call, the packed input sent with ``jax.device_put`` before the call."""
    inner = model._jit_train

    def call(layout, static_steps, state, data, host_inputs, sde_noise):
        return inner(layout, static_steps, state, data, jax.device_put(host_inputs), sde_noise)

    call.lower = inner.lower  # type: ignore[attr-defined]
    return call


def _metrics_variant(model: Any, place: Callable[[Any, Any], Any]) -> Callable[..., Any]:
    """The shipped training call with ``place(metrics, host_sharding)`` instead of the metrics' host copy."""
    from sbx_fast.agents.off_policy import train_phase_packed
    from sbx_fast.common.host_transfer import host_result_sharding, to_host_result

    host = host_result_sharding()
    n_steps = int(getattr(model.replay_buffer, "n_steps", 1))
    inner = partial(train_phase_packed, model._fns, int(model.batch_size), float(model.gamma), n_steps)

    def fn(layout, static_steps, state, data, host_inputs, sde_noise):
        state, data, metrics, actions, sde_noise = inner(layout, state, data, host_inputs, sde_noise, static_steps)
        return state, data, place(metrics, host), to_host_result(actions, host), sde_noise

    return jax.jit(fn, static_argnums=(0, 1), donate_argnums=(2, 3))


def metrics_device_train(model: Any) -> Callable[..., Any]:
    """The training call with its metrics left in device memory (as shipped before they went to the host)."""
    return _metrics_variant(model, lambda metrics, host: metrics)


def metrics_stacked_train(model: Any) -> Callable[..., Any]:
    """The training call with its metrics stacked into one array in host memory, held until the next call as the
    logger would hold them (not handed to the logger: splitting it is the host's job, not timed here)."""
    from sbx_fast.common.host_transfer import to_host_result

    def place(metrics: dict[str, jax.Array], host: Any) -> jax.Array:
        return to_host_result(jnp.stack([metrics[k].astype(jnp.float32) for k in sorted(metrics)]), host)

    jitted = _metrics_variant(model, place)
    held: dict[str, Any] = {}

    def call(*args: Any) -> Any:
        state, data, held["metrics"], actions, sde_noise = jitted(*args)
        return state, data, {}, actions, sde_noise

    call.lower = jitted.lower  # type: ignore[attr-defined]
    return call


def metrics_dropped_train(model: Any) -> Callable[..., Any]:
    """The shipped training call whose metrics are dropped at once (the logger records nothing)."""
    inner = model._jit_train

    def call(*args: Any) -> Any:
        state, data, _, actions, sde_noise = inner(*args)
        return state, data, {}, actions, sde_noise

    call.lower = inner.lower  # type: ignore[attr-defined]
    return call


# variant name -> the training call it installs (as_shipped and gc_off keep the shipped one)
TRAIN_VARIANTS: dict[str, Callable[[Any], Callable[..., Any]]] = {
    "separate_args": separate_args_train,
    "dynamic_steps": dynamic_steps_train,
    "static_steps": static_steps_train,
    "device_action": device_action_train,
    "reuse_input": reuse_input_train,
    "device_put_input": device_put_input_train,
    "no_async_copy": no_async_copy_train,
    "metrics_device": metrics_device_train,
    "metrics_stacked": metrics_stacked_train,
    "metrics_dropped": metrics_dropped_train,
}


def unpack_host(buffer: np.ndarray, layout: Any) -> Any:
    """:func:`sbx_fast.common.host_transfer.unpack` on the host (numpy), to feed the separate-argument variant."""
    leaves = [
        buffer[leaf.offset : leaf.offset + leaf.nbytes].view(np.dtype(leaf.dtype)).reshape(leaf.shape)
        for leaf in layout.leaves
    ]
    return jax.tree_util.tree_unflatten(layout.treedef, leaves)


def train_call_costs(model: Any, layout: Any, static_steps: int | None, host_inputs: np.ndarray, n: int) -> dict[str, Any]:
    """What one training call costs alone, after ``learn()``: the device work with device-resident inputs
    (blocked on), the packed host->device copy added, and the next action's fetch added (what the driver pays).
    Also the compiled program's size: on a GPU every fusion and custom call is a kernel launch."""
    dev_inputs = jax.device_put(host_inputs)
    carry = {"state": model.state, "data": model.replay_buffer.data}

    def call(inputs: Any, keep_metrics: bool = False) -> jax.Array:
        carry["state"], carry["data"], metrics, actions, _ = model._jit_train(
            layout, static_steps, carry["state"], carry["data"], inputs, model._sde_noise
        )
        if keep_metrics:  # held until after the next call, as the logger holds them
            carry["metrics"] = metrics
        return actions

    out = {
        "train call, device inputs, block": p50_us(lambda: call(dev_inputs).block_until_ready(), n),
        "train call, packed numpy input, block": p50_us(lambda: call(host_inputs).block_until_ready(), n),
        "train call, packed numpy input, fetch action": p50_us(lambda: np.asarray(call(host_inputs)), n),
        "train call, packed numpy input, fetch action, metrics held": p50_us(
            lambda: np.asarray(call(host_inputs, keep_metrics=True)), n
        ),
    }
    carry.pop("metrics", None)
    model.state, model.replay_buffer.data = carry["state"], carry["data"]
    try:
        text = model._jit_train.lower(
            layout, static_steps, model.state, model.replay_buffer.data, dev_inputs, model._sde_noise
        )
        hlo = text.compile().as_text()
        out["hlo fusions"] = len(re.findall(r"= [^ ]+ fusion\(", hlo))
        out["hlo custom-calls"] = len(re.findall(r"custom-call\(", hlo))
        out["hlo while loops"] = len(re.findall(r" while\(", hlo))
    except Exception as exc:  # a variant whose call is not a jitted function
        out["hlo"] = f"not inspected: {type(exc).__name__}"
    return out


def run_sac(utd: int, variant: str, steps: int, learning_starts: int, trace_dir: str | None = None) -> dict[str, Any]:
    """Train SAC on Pendulum-v1 and time the phases of every env step after learning_starts."""
    from sbx_fast import SAC

    model = SAC(
        "MlpPolicy",
        "Pendulum-v1",
        batch_size=256,
        learning_starts=learning_starts,
        gradient_steps=utd,
        policy_kwargs=dict(net_arch=[256, 256]),
        seed=0,
    )
    if variant in TRAIN_VARIANTS:
        model._jit_train = TRAIN_VARIANTS[variant](model)
    seen: dict[str, Any] = {}
    inner_train = model._jit_train

    def recording_train(layout, static_steps, state, data, host_inputs, sde_noise):
        seen["layout"], seen["static_steps"], seen["host_inputs"] = layout, static_steps, np.array(host_inputs)
        return inner_train(layout, static_steps, state, data, host_inputs, sde_noise)

    model._jit_train = recording_train
    timer = PhaseTimer()
    for name in ("_sample_action", "_store_transition", "train", "_update_info_buffer"):
        timer.wrap(model, name)
    timer.wrap(model.env, "step", "env.step")
    timer.wrap(model, "predict")  # a predict() inside learn() means the prefetched action was not used
    # Inside train(): the compiled call's dispatch, and the host work around it.
    import sbx_fast.agents.off_policy as off_policy

    original_pack, original_batch_observation = off_policy.pack, off_policy.batch_observation
    timer.wrap(model, "_jit_train", "train: compiled call dispatch")
    timer.wrap(model, "_record_train_metrics", "train: record metrics")
    timer.wrap(model.replay_buffer, "take_chunk", "train: take_chunk")
    timer.wrap(off_policy, "pack", "train: pack")
    timer.wrap(off_policy, "batch_observation", "train: batch_observation")
    nested = {"train: compiled call dispatch", "train: record metrics", "train: take_chunk", "train: pack"}
    nested |= {"train: batch_observation", "predict"}
    warm = learning_starts + 100
    model.learn(warm)  # compile and warm up (not timed)
    timer.reset()
    t0 = time.perf_counter()
    if variant == "gc_off":
        gc.disable()
    try:
        model.learn(steps, reset_num_timesteps=False)
    finally:
        gc.enable()
        off_policy.pack, off_policy.batch_observation = original_pack, original_batch_observation
    wall = time.perf_counter() - t0
    per_step = {k: v / steps * 1e6 for k, v in timer.totals.items() if k not in nested}
    per_step["other (callbacks, loop, logging)"] = wall / steps * 1e6 - sum(per_step.values())
    medians = timer.medians_us()
    if trace_dir:  # a profiler trace of a few more steps (perfetto JSON: host threads and GPU streams)
        with jax.profiler.trace(f"{trace_dir}/{variant}_utd{utd}", create_perfetto_trace=True):
            model.learn(30, reset_num_timesteps=False)
    model._jit_train = inner_train
    model.replay_buffer.__dict__.pop("take_chunk", None)
    costs = (
        train_call_costs(model, seen["layout"], seen["static_steps"], seen["host_inputs"], 200)
        if variant != "separate_args"
        else {}
    )
    return {
        "utd": utd,
        "variant": variant,
        "env_steps_per_s": steps / wall,
        "grad_steps_per_s": steps * utd / wall,
        "us_per_env_step": {k: round(v, 1) for k, v in per_step.items()},
        "predict_calls_in_learn": timer.counts.get("predict", 0),
        "p50_us_per_call": medians,
        "train_call_alone_us_p50": {k: round(v, 1) if isinstance(v, float) else v for k, v in costs.items()},
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--micro-calls", type=int, default=300)
    p.add_argument("--steps", type=int, default=1000, help="timed env steps per SAC run (UTD 20: a tenth)")
    p.add_argument("--learning-starts", type=int, default=200)
    p.add_argument("--variants", default="as_shipped,separate_args,dynamic_steps")
    p.add_argument("--utds", default="1,20")
    p.add_argument("--out", default=None, help="also write the results as JSON lines here")
    p.add_argument("--trace", default=None, help="also write a profiler trace of 30 more steps per run under here")
    args = p.parse_args()
    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({jax.default_backend()}), jax {jax.__version__}", flush=True)
    rows: list[dict[str, Any]] = [{"micro_us_p50": {k: round(v, 1) for k, v in micro(args.micro_calls).items()}}]
    print(json.dumps(rows[0], indent=1), flush=True)
    for utd in [int(u) for u in args.utds.split(",")]:
        for variant in args.variants.split(","):
            steps = args.steps if utd == 1 else max(args.steps // 10, 50)
            row = run_sac(utd, variant, steps, args.learning_starts, args.trace)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)


if __name__ == "__main__":
    main()
