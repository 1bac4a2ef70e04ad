"""Building a model's initial state as one compiled program.

Flax's ``init`` run eagerly dispatches each random draw and each layer of the sample forward pass as its own small
program, and XLA compiles every new shape separately: about 60 compilations and 5-8 s on a 2-core CPU for SAC,
most of it LLVM optimizing the random-bit kernels. One jit of the whole ``init`` compiles once (and lands in JAX's
persistent compilation cache, so every later model with the same networks reads it back).

The program runs once per model, so it is compiled at LLVM optimization level 1: about half the compile time of
the default level 3, and the same bits (tests/test_compiled_init.py checks the state against the eager init).

Models of the same networks lower to the same program text (the seed's key is an argument, not a constant): the
compiled program is kept in memory under that text, so the other members of a population or the other seeds of
``train_seeds`` only trace it (about a tenth of the time; the same executable, so the same bits).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import jax

# Level 0 is faster still but changes the parameters' last bits (no fused multiply-add in the initializers' scaling).
_INIT_COMPILER_OPTIONS = {"xla_backend_optimization_level": 1}
# Compiled init programs by the sha256 of their StableHLO text (every constant printed in full), newest last.
_COMPILED: OrderedDict[str, Any] = OrderedDict()
_KEEP = 16


def compiled_init(init: Callable[..., Any], *args: Any, static_argnums: tuple[int, ...] = ()) -> Any:
    """``init(*args)`` as one compiled program.

    :param init: a pure function of JAX arrays (and of the static arguments) returning the initial state.
    :param args: its arguments.
    :param static_argnums: the positions of the arguments that are Python values (shapes, counts), not arrays.
    :return: what ``init(*args)`` returns, bit for bit.
    """
    lowered = jax.jit(init, static_argnums=static_argnums, compiler_options=_INIT_COMPILER_OPTIONS).lower(*args)
    key = hashlib.sha256(lowered.as_text().encode()).hexdigest()
    compiled = _COMPILED.pop(key, None)
    if compiled is None:
        compiled = lowered.compile()
    _COMPILED[key] = compiled
    while len(_COMPILED) > _KEEP:
        _COMPILED.popitem(last=False)
    return compiled(*(a for i, a in enumerate(args) if i not in static_argnums))
