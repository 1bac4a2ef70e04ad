"""Host<->device traffic of the per-step compiled calls: one packed buffer in, small results out in host memory.

Every numpy argument of a jitted call is its own host->device copy. On a GPU each copy costs tens of
microseconds or more, so a training call that takes the staged
transitions, five scalars, the learning rate and the next observations as separate arguments pays for a dozen
copies per env step: more than the update's math at UTD 1. ``pack`` writes all of them into one uint8 buffer
on the host; ``unpack`` (pure, inside the compiled call) slices it back into typed arrays, which XLA fuses
into their first use.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class PackedLeaf(NamedTuple):
    """Where one array lies in the buffer: shape, dtype name, byte offset, byte count."""

    shape: tuple[int, ...]
    dtype: str
    offset: int
    nbytes: int


class PackedLayout(NamedTuple):
    """The buffer's layout: the pytree structure and each leaf's place. Hashable (a static jit argument)."""

    treedef: Any
    leaves: tuple[PackedLeaf, ...]


def _host_array(leaf: Any) -> np.ndarray:
    """The leaf as a contiguous array of the dtype JAX would give it (float64 -> float32 unless x64)."""
    array = np.asarray(leaf)
    return np.asarray(array, dtype=jax.dtypes.canonicalize_dtype(array.dtype), order="C")  # (keeps 0-d as 0-d)


def pack(tree: Any) -> tuple[np.ndarray, PackedLayout]:
    """Pack a pytree of arrays and scalars (None leaves allowed: they stay None) into one uint8 buffer.

    :param tree: the host inputs of a compiled call.
    :return: (the buffer, its layout for :func:`unpack`).
    """
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    arrays = [_host_array(leaf) for leaf in leaves]
    placed, offset = [], 0
    for array in arrays:
        placed.append(PackedLeaf(array.shape, array.dtype.name, offset, array.nbytes))
        offset += array.nbytes
    buffer = np.concatenate([a.reshape(-1).view(np.uint8) for a in arrays]) if arrays else np.zeros(0, np.uint8)
    return buffer, PackedLayout(treedef, tuple(placed))


def unpack(buffer: jax.Array, layout: PackedLayout) -> Any:
    """The pytree that :func:`pack` packed, as device arrays (pure; call it inside the compiled function).

    :param buffer: the uint8 buffer.
    :param layout: its layout (static).
    :return: the pytree.
    """
    leaves = []
    for leaf in layout.leaves:
        dtype = np.dtype(leaf.dtype)
        raw = jax.lax.slice(buffer, (leaf.offset,), (leaf.offset + leaf.nbytes,))
        if dtype == np.bool_:
            value = raw != 0
        elif dtype.itemsize == 1:
            value = jax.lax.bitcast_convert_type(raw, dtype)
        else:
            value = jax.lax.bitcast_convert_type(raw.reshape(-1, dtype.itemsize), dtype)
        leaves.append(jnp.reshape(value, leaf.shape))
    return jax.tree_util.tree_unflatten(layout.treedef, leaves)


def compute_device() -> jax.Device:
    """The device that un-annotated compiled calls run on: ``jax_default_device`` if set, else the first device."""
    default = jax.config.jax_default_device  # a Device, a platform name, or None
    if isinstance(default, jax.Device):
        return default
    if isinstance(default, str):
        return jax.devices(default)[0]
    return jax.devices()[0]


def compute_platform() -> str:
    """The platform of :func:`compute_device` ("cpu", "gpu", "tpu", ...)."""
    return compute_device().platform


def host_result_sharding() -> jax.sharding.Sharding | None:
    """Where a compiled call should leave a small result that the host reads right after (an action).

    On a GPU, reading a device array (``np.asarray``) is a separate device->host transfer, which can cost more
    than a UTD-1 update's kernels. A ``jax.device_put``
    to this pinned-host sharding inside the compiled call makes the program write the result to host memory
    itself, and reading it costs microseconds. None on the CPU (its arrays are host memory already) and on
    backends without pinned host memory; the caller then leaves results where they are.

    :return: a pinned-host sharding of the default device, or None.
    """
    device = compute_device()
    if device.platform == "cpu":
        return None
    try:
        kinds = {memory.kind for memory in device.addressable_memories()}
    except Exception:  # a backend without the memories API
        return None
    if "pinned_host" not in kinds:
        return None
    return jax.sharding.SingleDeviceSharding(device, memory_kind="pinned_host")


def to_host_result(value: Any, sharding: jax.sharding.Sharding | None) -> Any:
    """``value`` placed in host memory by the compiled call (see :func:`host_result_sharding`); unchanged
    where ``sharding`` is None. Call it inside ``jit`` on the outputs the host reads next.

    :param value: an array or pytree of arrays.
    :param sharding: from :func:`host_result_sharding`.
    :return: the value, in host memory when a sharding is given.
    """
    if sharding is None:
        return value
    return jax.tree_util.tree_map(lambda leaf: jax.device_put(leaf, sharding), value)


def start_host_copy(value: jax.Array) -> None:
    """Start the device->host copy of a result the host reads soon (a no-op for one already in host memory)."""
    if getattr(value.sharding, "memory_kind", "device") != "pinned_host":
        value.copy_to_host_async()
