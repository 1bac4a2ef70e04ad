"""The replay buffer's memory: estimated and checked against what is available before it is allocated, and
allocated once, on the device (issue 25, item 7)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import SAC
from sbx_fast.common import memory
from sbx_fast.common.buffers import ReplayBuffer
from sbx_fast.common.memory import MemoryLimitError, available_memory, check_buffer_memory, tree_nbytes

OBS = spaces.Box(-1.0, 1.0, (17,), np.float32)
ACT = spaces.Box(-1.0, 1.0, (6,), np.float32)


def test_estimate_is_the_storage_allocated():
    buffer = ReplayBuffer(1000, OBS, ACT, n_envs=2)
    # obs + next obs (17 each), action (6), reward, done, timeout: float32, 500 rows of 2 envs
    assert tree_nbytes(buffer._empty(buffer.buffer_size, with_next=True, layout=True)) == 500 * 2 * (17 + 17 + 6 + 3) * 4
    assert tree_nbytes(buffer.data) == sum(x.nbytes for x in jax.tree_util.tree_leaves(buffer.data))
    assert tree_nbytes(buffer.data) == 500 * 2 * (17 + 17 + 6 + 3) * 4
    small = ReplayBuffer(1000, OBS, ACT, optimize_memory_usage=True, handle_timeout_termination=False)
    assert tree_nbytes(small.data) == 1000 * (17 + 6 + 3) * 4


def test_storage_is_allocated_on_the_device_as_zeros(monkeypatch):
    host_arrays = []
    zeros = np.zeros

    def recording_zeros(shape, *args, **kwargs):
        host_arrays.append(tuple(np.atleast_1d(shape)))
        return zeros(shape, *args, **kwargs)

    monkeypatch.setattr(np, "zeros", recording_zeros)
    ReplayBuffer(4099, OBS, ACT)
    monkeypatch.undo()
    assert not [shape for shape in host_arrays if shape[0] == 4099], "the storage went through host numpy arrays"
    buffer = ReplayBuffer(64, OBS, ACT)
    for leaf in jax.tree_util.tree_leaves(buffer.data):
        assert isinstance(leaf, jax.Array) and leaf.dtype == np.float32
        assert not np.asarray(leaf).any()
    assert buffer.data.observations.shape == (64, 1, 17) and buffer.data.actions.shape == (64, 1, 6)


def test_a_buffer_larger_than_the_memory_available_is_refused(monkeypatch, tiny_kwargs):
    monkeypatch.setattr(memory, "available_memory", lambda device=None: (10**6, "host RAM"))
    with pytest.raises(
        MemoryLimitError, match=r"needs 0\.03GB > 0\.00GB available \(host RAM\).*buffer_size.*optimize_memory"
    ):
        ReplayBuffer(100_000, spaces.Box(-1, 1, (30,), np.float32), ACT)
    with pytest.raises(MemoryError):
        SAC("MlpPolicy", "Pendulum-v1", **{**tiny_kwargs, "buffer_size": 100_000})
    err = MemoryLimitError("x")
    assert isinstance(err, ValueError) and isinstance(err, AssertionError)


def test_a_buffer_close_to_the_limit_warns(monkeypatch):
    needed = 1000 * (17 + 17 + 6 + 3) * 4
    monkeypatch.setattr(memory, "available_memory", lambda device=None: (int(needed * 1.1), "host RAM"))
    with pytest.warns(UserWarning, match="takes most of the memory available"):
        ReplayBuffer(1000, OBS, ACT)


def test_a_huge_buffer_is_refused_before_anything_is_allocated():
    with pytest.raises(MemoryLimitError, match="This system does not have enough memory"):
        ReplayBuffer(10**13, OBS, ACT)  # 430 TB: refused at once (allocating it would take the process down)


def test_available_memory_and_check():
    free, place = available_memory()
    assert free is None or free > 0
    assert isinstance(place, str)
    check_buffer_memory(10, available=(None, "unknown"))  # unknown: no check
    with pytest.raises(MemoryLimitError, match=r"2\.00GB > 1\.00GB available \(GPU\)"):
        check_buffer_memory(2 * 10**9, available=(10**9, "GPU"))
