"""Host<->device traffic of the per-step calls: the one-buffer host->device transfer (every dtype and structure comes
back exact) and small results left in pinned host memory."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast.common.host_transfer import host_result_sharding, pack, start_host_copy, to_host_result, unpack


def example_tree():
    rng = np.random.default_rng(0)
    return {
        "obs": rng.normal(size=(4, 2, 3)).astype(np.float32),
        "obs64": rng.normal(size=(5,)),  # float64: travels as float32, as jnp.asarray would make it
        "image": rng.integers(0, 255, size=(2, 3, 3), dtype=np.uint8),
        "counters": np.array([3, -1, 2**30, 1, 20], np.int32),
        "flags": np.array([True, False, True]),
        "lr": np.float32(3e-4),
        "stats": None,
        "empty": np.zeros((0, 3), np.float32),
        "int64": np.arange(4),  # int64 -> int32
    }


@pytest.mark.parametrize("compiled", [False, True])
def test_round_trip_is_exact(compiled):
    tree = example_tree()
    buffer, layout = pack(tree)
    assert buffer.dtype == np.uint8 and buffer.ndim == 1
    unpack_fn = jax.jit(unpack, static_argnums=1) if compiled else unpack
    out = unpack_fn(buffer, layout)
    assert out["stats"] is None
    for key, value in tree.items():
        if value is None:
            continue
        expected = np.asarray(value, dtype=jax.dtypes.canonicalize_dtype(np.asarray(value).dtype))
        got = np.asarray(out[key])
        assert got.shape == expected.shape, key
        assert got.dtype == expected.dtype, key
        np.testing.assert_array_equal(got, expected, err_msg=key)
    assert np.asarray(out["lr"]).shape == ()


def test_layout_is_hashable_and_stable():
    tree = example_tree()
    _, layout_a = pack(tree)
    tree["obs"] = tree["obs"] + 1.0  # same shapes and dtypes, other values
    _, layout_b = pack(tree)
    assert layout_a == layout_b and hash(layout_a) == hash(layout_b)
    tree["obs"] = tree["obs"][:2]
    _, layout_c = pack(tree)
    assert layout_c != layout_a


def test_one_transfer_replaces_many_arguments():
    # The compiled function sees one argument however many leaves travel.
    buffer, layout = pack(example_tree())
    lowered = jax.jit(unpack, static_argnums=1).lower(buffer, layout)
    assert len(jax.tree_util.tree_leaves(lowered.args_info)) == 1


def test_host_result_sharding_is_none_on_cpu():
    # CPU arrays are host memory already: the act and train calls leave their results where they are.
    assert jax.devices()[0].platform == "cpu"
    assert host_result_sharding() is None
    x = jnp.arange(3.0)
    assert to_host_result(x, None) is x


def test_result_placed_in_pinned_host_memory_keeps_values():
    # The GPU path (a device_put to pinned host memory inside jit), exercised on the CPU backend's pinned memory.
    pinned = jax.sharding.SingleDeviceSharding(jax.devices()[0], memory_kind="pinned_host")

    @jax.jit
    def act(x):
        return to_host_result({"a": jnp.tanh(x), "b": x * 2}, pinned), x + 1

    out, rest = act(jnp.linspace(-1.0, 1.0, 5))
    assert out["a"].sharding.memory_kind == "pinned_host" and rest.sharding.memory_kind == "device"
    np.testing.assert_allclose(np.asarray(out["a"]), np.tanh(np.linspace(-1.0, 1.0, 5)), rtol=1e-6)
    start_host_copy(out["b"])  # a no-op for host memory, a started copy otherwise: neither fails
    start_host_copy(rest)
    np.testing.assert_allclose(np.asarray(out["b"]), 2 * np.linspace(-1.0, 1.0, 5), rtol=1e-6)
