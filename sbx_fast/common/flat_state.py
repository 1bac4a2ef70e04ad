"""The algorithm state as a few buffers between the host driver's training calls.

A compiled call pays for every argument and result buffer on the host (checking, donating, recording events,
allocating), so a call over a hundred donated arrays costs many times one over three. An off-policy state has
over a hundred leaves (parameters, the Adam moments and injected hyperparameters of three optimizers, running
statistics, counters), paid on every env step at UTD 1. The driver hands them over as a few buffers instead: the
small leaves of each dtype concatenated into one, each large leaf (a kernel, its Adam moments) as it is
(concatenating those would cost a copy of them per call). Inside the call the buffers are sliced back into the
pytree (:func:`unflatten`) and the new state is written back (:func:`flatten`); XLA fuses both into their
neighbours.

:class:`StateHolder` keeps the state as a pytree, as flat buffers, or both, and makes one from the other only
when asked: the training loop passes the flat form from call to call and never builds the pytree, while
``predict()``, ``save()`` or a callback that reads ``model.state`` gets the pytree (one compiled call to build it).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

# Leaves of at least this many elements keep a buffer of their own: handing one over costs as little as a small
# leaf, while copying it into a shared buffer after every update costs its size (SAC's and TQC's kernels and their
# Adam moments are ~3 MB; with them concatenated TQC's UTD-1 learn() gained nothing, bench/RESULTS.md).
OWN_BUFFER_MIN_SIZE = 4096


class FlatLeaf(NamedTuple):
    """Where one leaf lies: the index of its buffer, its offset in it (-1: the buffer is the leaf itself), its shape."""

    buffer: int
    offset: int
    shape: tuple[int, ...]


class FlatSpec:
    """The layout of a flattened pytree (a static argument of compiled calls): its structure and each leaf's
    place. Hashed once at construction, since a jitted call hashes its static arguments on every call."""

    def __init__(self, treedef: Any, leaves: tuple[FlatLeaf, ...], n_buffers: int) -> None:
        self.treedef = treedef
        self.leaves = leaves
        self.n_buffers = n_buffers
        self._key = (treedef, leaves, n_buffers)
        self._hash = hash(self._key)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return self is other or (isinstance(other, FlatSpec) and self._hash == other._hash and self._key == other._key)

    def __repr__(self) -> str:
        return f"FlatSpec({len(self.leaves)} leaves in {self.n_buffers} buffers)"


def _shares_buffer(dtype: Any, size: int, min_own_size: int) -> bool:
    # Typed PRNG keys (extended dtypes) cannot be reshaped into a shared buffer; large leaves are cheaper alone.
    return size < min_own_size and not jax.dtypes.issubdtype(dtype, jax.dtypes.extended)


def flat_spec(tree: Any, min_own_size: int = OWN_BUFFER_MIN_SIZE) -> FlatSpec:
    """The layout that :func:`flatten` gives ``tree``: the small leaves of each dtype in one shared 1-D buffer (in
    pytree order), each large leaf (``min_own_size`` elements or more) and each typed key as a buffer of its own.

    :param tree: a pytree of arrays (its values are not read).
    :param min_own_size: the size from which a leaf keeps its own buffer.
    :return: the layout.
    """
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    shared: dict[Any, int] = {}  # dtype -> index of its shared buffer
    fill: dict[int, int] = {}  # shared buffer -> elements placed so far
    placed, n_buffers = [], 0
    for leaf in leaves:
        dtype, shape = jnp.result_type(leaf), tuple(np.shape(leaf))
        size = int(np.prod(shape, dtype=np.int64))
        if not _shares_buffer(dtype, size, min_own_size):
            placed.append(FlatLeaf(n_buffers, -1, shape))
            n_buffers += 1
            continue
        if dtype not in shared:
            shared[dtype], fill[n_buffers] = n_buffers, 0
            n_buffers += 1
        index = shared[dtype]
        placed.append(FlatLeaf(index, fill[index], shape))
        fill[index] += size
    return FlatSpec(treedef, tuple(placed), n_buffers)


def flatten(tree: Any, spec: FlatSpec) -> tuple[jax.Array, ...]:
    """The leaves of ``tree`` as the buffers of ``spec`` (pure; also inside compiled calls).

    :param tree: a pytree with the structure, shapes and dtypes ``spec`` was made from.
    :param spec: its layout (:func:`flat_spec`).
    :return: the buffers: shared ones 1-D, a leaf with a buffer of its own unchanged.
    """
    leaves = jax.tree_util.tree_leaves(tree)
    parts: list[list[jax.Array]] = [[] for _ in range(spec.n_buffers)]
    for leaf, place in zip(leaves, spec.leaves, strict=True):
        parts[place.buffer].append(leaf if place.offset < 0 else jnp.reshape(leaf, (-1,)))
    return tuple(p[0] if len(p) == 1 else jnp.concatenate(p) for p in parts)


def unflatten(buffers: tuple[jax.Array, ...], spec: FlatSpec) -> Any:
    """The pytree that :func:`flatten` flattened (pure; also inside compiled calls).

    :param buffers: the buffers.
    :param spec: their layout.
    :return: the pytree.
    """
    leaves = []
    for place in spec.leaves:
        buffer = buffers[place.buffer]
        if place.offset < 0:
            leaves.append(buffer)
            continue
        size = int(np.prod(place.shape, dtype=np.int64))
        leaves.append(jnp.reshape(jax.lax.slice(buffer, (place.offset,), (place.offset + size,)), place.shape))
    return jax.tree_util.tree_unflatten(spec.treedef, leaves)


_jit_flatten = jax.jit(flatten, static_argnums=1)
_jit_unflatten = jax.jit(unflatten, static_argnums=1)


class StateHolder:
    """An algorithm state held as a pytree, as flat buffers (:func:`flatten`), or both; each form is built from
    the other on first use after a change."""

    def __init__(self, tree: Any) -> None:
        """:param tree: the state as a pytree."""
        self._tree: Any = tree
        self._flat: tuple[jax.Array, ...] | None = None
        self._spec: FlatSpec | None = None

    @property
    def tree(self) -> Any:
        """The state as a pytree (built from the flat buffers if they are newer)."""
        if self._tree is None:
            self._tree = _jit_unflatten(self._flat, self._spec)
        return self._tree

    def set_tree(self, tree: Any) -> None:
        """Replace the state; the flat buffers are rebuilt when next asked for.

        :param tree: the new state.
        """
        self._tree, self._flat = tree, None

    def flat(self) -> tuple[tuple[jax.Array, ...], FlatSpec]:
        """The state as flat buffers and their layout (built from the pytree if it is newer).

        :return: (buffers, layout).
        """
        if self._flat is None:
            spec = flat_spec(self._tree)
            if spec != self._spec:
                self._spec = spec
            self._flat = _jit_flatten(self._tree, self._spec)
        return self._flat, self._spec

    def set_flat(self, buffers: tuple[jax.Array, ...], spec: FlatSpec) -> None:
        """Replace the state by flat buffers (a training call's result); the pytree is rebuilt when next asked for.

        :param buffers: the buffers.
        :param spec: their layout.
        """
        self._flat, self._spec, self._tree = buffers, spec, None
