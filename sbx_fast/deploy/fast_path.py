"""The numpy runtime's path for one observation of a deterministic policy with a Box observation: the call a
control loop makes, tens of times a second, where numpy's per-call overheads are the cost (a [256, 256] MLP's
matmuls take under 10 us; each further numpy call about 1 us).

It runs the same program as :class:`sbx_fast.deploy.runtime.NumpyPolicy`'s batched path, in preallocated buffers:
each dense layer's input lives in a buffer with a trailing 1 and its weight has the bias as its last row, so that
``x @ W + b`` is one ``np.dot`` into a preallocated output, and each activation writes straight into the next
layer's input buffer. A call allocates only the action it returns. (So one policy object must not be called from
two threads at once.)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sbx_fast.deploy.activations import NUMPY_ACTIVATIONS

__all__ = ["build_fast_path"]

Array = np.ndarray
_IN_PLACE = {"relu": lambda x, out: np.maximum(x, 0.0, out=out), "tanh": lambda x, out: np.tanh(x, out=out)}


def _augmented(size: int) -> Array:
    buffer = np.zeros(size + 1, np.float32)
    buffer[-1] = 1.0
    return buffer


def _weight_with_bias(arrays: dict[str, Array], layer: dict[str, Any]) -> Array:
    weight = np.asarray(arrays[layer["weight"]], np.float32)
    return np.ascontiguousarray(np.vstack([weight, np.asarray(arrays[layer["bias"]], np.float32)[None]]))


def _observation_step(part: dict[str, Any], arrays: dict[str, Array], dest: Array) -> Callable[[Any], None]:
    """Raw observation -> ``dest`` (float32 features), for a Box part."""
    norm, scale = part.get("normalize"), part.get("scale")
    if norm is not None:
        mean = np.asarray(arrays[norm["mean"]], np.float64).reshape(-1)
        std = np.asarray(arrays[norm["std"]], np.float64).reshape(-1)
        clip = float(norm["clip"])
        z = np.empty(mean.shape, np.float64)

        def normalized(obs: Any) -> None:
            np.subtract(np.asarray(obs, np.float64).reshape(-1), mean, out=z)
            np.divide(z, std, out=z)
            np.maximum(z, -clip, out=z)
            np.minimum(z, clip, out=z)
            np.copyto(dest, z, casting="unsafe")
            if scale is not None:
                np.multiply(dest, np.float32(scale), out=dest)

        return normalized

    view = dest.reshape(part.get("shape", [])) if len(part.get("shape", [])) != 1 else dest  # the same buffer

    def plain(obs: Any) -> None:
        np.copyto(view, obs, casting="unsafe")
        if scale is not None:
            np.multiply(dest, np.float32(scale), out=dest)

    return plain


def build_fast_path(spec: dict[str, Any], arrays: dict[str, Array]) -> Callable[[Any], Array] | None:
    """The one-observation program of a policy description, or None where the batched path must serve it (Dict or
    discrete observations, sampling policies).

    :param spec: the description (see :mod:`sbx_fast.deploy.policy_file`).
    :param arrays: its arrays.
    :return: ``run(observation) -> action`` (no batch axis).
    """
    parts, head, action = spec["observation"], spec["head"], spec["action"]
    if len(parts) != 1 or parts[0]["space"] != "box" or not spec["deterministic"]:
        return None
    if head["kind"] not in ("tanh", "squashed_gaussian", "gaussian", "categorical"):
        return None
    steps: list[Callable[[], None]] = []
    # the buffer each step writes, and whether it is the [:-1] view of an augmented buffer (a dense layer's input)
    size = int(np.prod(parts[0].get("shape", []) or [1]))
    first = _augmented(size)
    observe = _observation_step(parts[0], arrays, first[:-1])
    current, current_aug = first[:-1], first
    layers = [*spec["layers"], {"op": "dense", **head["mean"]}]  # the head's dense layer closes the chain
    for i, layer in enumerate(layers):
        next_is_dense = i + 1 < len(layers) and layers[i + 1]["op"] == "dense"
        if layer["op"] == "dense":
            weight = _weight_with_bias(arrays, layer)
            if current_aug is None:  # its input is not in an augmented buffer yet: copy it into one
                aug = _augmented(current.shape[0])
                steps.append(lambda src=current, dst=aug[:-1]: np.copyto(dst, src))
                current_aug = aug
            out = np.empty(weight.shape[1], np.float32)
            steps.append(lambda x=current_aug, w=weight, o=out: np.dot(x, w, out=o))
            current, current_aug = out, None
            continue
        dest_aug = _augmented(current.shape[0]) if next_is_dense else None
        dest = dest_aug[:-1] if dest_aug is not None else np.empty_like(current)
        if layer["op"] == "affine":
            scale, shift = np.asarray(arrays[layer["scale"]], np.float32), np.asarray(arrays[layer["shift"]], np.float32)

            def affine(x: Array = current, s: Array = scale, t: Array = shift, o: Array = dest) -> None:
                np.multiply(x, s, out=o)
                np.add(o, t, out=o)

            steps.append(affine)
        elif layer["fn"] in _IN_PLACE:
            steps.append(lambda x=current, o=dest, f=_IN_PLACE[layer["fn"]]: f(x, o))
        else:
            steps.append(lambda x=current, o=dest, f=NUMPY_ACTIVATIONS[layer["fn"]]: np.copyto(o, f(x.copy())))
        current, current_aug = dest, dest_aug
    return _finish(observe, steps, current, head, action, arrays)


def _finish(
    observe: Callable[[Any], None],
    steps: list[Callable[[], None]],
    out: Array,
    head: dict[str, Any],
    action: dict[str, Any],
    arrays: dict[str, Array],
) -> Callable[[Any], Array]:
    """The head's nonlinearity and the action mapping on ``out``, the head's dense output."""
    if head["kind"] == "categorical":
        dtype = np.dtype(action.get("dtype", "int64"))
        start = int(action.get("start", 0))

        def run_discrete(observation: Any) -> Array:
            observe(observation)
            for step in steps:
                step()
            return np.asarray(int(np.argmax(out)) + start, dtype=dtype)

        return run_discrete
    clip_mean, squash = head.get("clip_mean"), head["kind"] != "gaussian"
    low = np.asarray(arrays[action["low"]], np.float32).reshape(-1)
    high = np.asarray(arrays[action["high"]], np.float32).reshape(-1)
    half_span = 0.5 * (high - low)
    center = low + half_span
    rescale, clip = bool(action.get("rescale")), bool(action.get("clip"))
    if rescale and squash and clip:
        # tanh is in [-1, 1], so center + half_span * tanh(u) is within [center - half_span, center + half_span] also
        # in float32 (rounding is monotonic): where those are within [low, high], the clip changes nothing
        clip = not (np.all(center + half_span <= high) and np.all(center - half_span >= low))
    identity = bool(np.all(half_span == 1.0) and np.all(center == 0.0))
    shape, dtype = tuple(action.get("shape", ())), np.dtype(action.get("dtype", "float32"))
    reshape = shape != out.shape or dtype != np.float32

    def run_box(observation: Any) -> Array:
        observe(observation)
        for step in steps:
            step()
        if clip_mean is not None:
            np.maximum(out, -clip_mean, out=out)
            np.minimum(out, clip_mean, out=out)
        a = out
        if squash:
            a = np.tanh(a, out=a) if rescale and not identity else np.tanh(a)
        if rescale and not identity:
            np.multiply(a, half_span, out=a)
            a = np.add(a, center, out=None if clip or a is out else a)
        if clip:
            np.maximum(a, low, out=a)
            a = np.minimum(a, high, out=None if a is out else a)
        if a is out:  # the action returned must not be the buffer the next call overwrites
            a = a.copy()
        return a.reshape(shape).astype(dtype, copy=False) if reshape else a

    return run_box
