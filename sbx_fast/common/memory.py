"""How much memory a replay buffer needs, how much the place that will hold it has, and the check between them
(SB3 warns when its buffer will not fit in RAM; sbx_fast refuses, since XLA would fail later with
RESOURCE_EXHAUSTED or the kernel's OOM killer would end the process)."""

from __future__ import annotations

import os
import warnings
from typing import Any

import jax
import numpy as np

from sbx_fast.common.errors import SbxFastInputError

__all__ = ["MemoryLimitError", "available_memory", "check_buffer_memory", "tree_nbytes"]

# Warn when the buffer takes more than this fraction of the memory available (training needs some too).
WARN_FRACTION = 0.8


class MemoryLimitError(SbxFastInputError, MemoryError):
    """A replay buffer larger than the memory available to hold it."""


def tree_nbytes(tree: Any) -> int:
    """Bytes of every array of a pytree of arrays or ``jax.ShapeDtypeStruct`` (its storage, once allocated)."""
    return int(sum(int(np.prod(x.shape)) * np.dtype(x.dtype).itemsize for x in jax.tree_util.tree_leaves(tree)))


def host_available_memory() -> int | None:
    """Bytes of RAM available to a new allocation (Linux ``MemAvailable``; ``sysconf`` elsewhere), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def available_memory(device: Any = None) -> tuple[int | None, str]:
    """Bytes available where arrays of ``device`` live (the default device: the first of ``jax.devices()``).

    :param device: a JAX device, or None for the default one.
    :return: (bytes, or None when unknown; the place's name, for messages).
    """
    device = jax.devices()[0] if device is None else device
    if device.platform != "cpu":
        stats = None
        try:
            stats = device.memory_stats()
        except Exception:  # not offered by every backend
            stats = None
        if stats and "bytes_limit" in stats:
            return int(stats["bytes_limit"]) - int(
                stats.get("bytes_in_use", 0)
            ), f"{device.platform.upper()} memory of {device}"
        return None, str(device)
    return host_available_memory(), "host RAM"


def _gb(n: int) -> str:
    return f"{n / 1e9:.2f}GB"


def check_buffer_memory(needed: int, what: str = "replay buffer", available: tuple[int | None, str] | None = None) -> None:
    """Refuse a buffer that cannot fit, warn when it takes most of the memory available.

    :param needed: its bytes.
    :param what: its name, for messages.
    :param available: (bytes, place) as :func:`available_memory` returns them (it is asked when None).
    :raise MemoryLimitError: when ``needed`` is more than the memory available.
    """
    free, place = available_memory() if available is None else available
    if free is None:
        return
    remedy = "use a smaller buffer_size, or optimize_memory_usage=True (stores each observation once)"
    if needed > free:
        raise MemoryLimitError(
            f"This system does not have enough memory to store the complete {what}: it needs {_gb(needed)} > "
            f"{_gb(free)} available ({place}); {remedy}"
        )
    if needed > WARN_FRACTION * free:
        warnings.warn(
            f"The {what} takes most of the memory available: {_gb(needed)} of {_gb(free)} ({place}); training "
            f"needs memory too. If it fails, {remedy}",
            UserWarning,
            stacklevel=3,
        )
