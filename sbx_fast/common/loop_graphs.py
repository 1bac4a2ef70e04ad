"""On a GPU, compile the programs that loop (gradient steps, env-step chunks, PPO epochs) with their loops
inside XLA's command buffers (CUDA graphs).

With JAX's default flags XLA puts runs of kernels into CUDA graphs but leaves ``while`` loops (``fori_loop``,
``scan``) and conditionals (``cond``) outside them: every loop iteration is launched from the host, and a
loop whose trip count is traced makes the host wait for the device's loop condition before each iteration.
Adding ``CONDITIONAL`` and ``WHILE`` to ``xla_gpu_enable_command_buffer`` puts the whole loop into one graph
launch. Measured with the same flags set in ``XLA_FLAGS`` (``bench/gpu_cmdbuf.sh``, H100): SAC at UTD 1 688 env
steps/s against 577 with the defaults; DroQ at UTD 20 4,272 gradient steps/s against 3,798 (RESULTS.md,
"calls 11-15"). Passing the option per program (``jax.jit(..., compiler_options=...)``) keeps it to
sbx_fast's own programs: nothing else in the user's process changes.

The user decides over sbx_fast: an ``xla_gpu_enable_command_buffer`` in ``XLA_FLAGS`` is left alone, and
``SBX_FAST_GPU_LOOP_GRAPHS=0`` turns the option off. On other platforms nothing is passed.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax

from sbx_fast.common.host_transfer import compute_platform

# JAX's default command buffer types plus loops and conditionals.
LOOP_COMMAND_BUFFER_TYPES = "FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
SWITCH_ENV = "SBX_FAST_GPU_LOOP_GRAPHS"
_XLA_OPTION = "xla_gpu_enable_command_buffer"


def loop_compiler_options(platform: str | None = None) -> dict[str, str] | None:
    """The XLA compile options for sbx_fast's looping programs, or None where there are none to pass.

    :param platform: the platform the program runs on; None: the platform of un-annotated calls.
    :return: ``{"xla_gpu_enable_command_buffer": ...}`` on a GPU, unless the user chose otherwise (see the
        module's docstring); else None.
    """
    platform = compute_platform() if platform is None else platform
    if platform != "gpu":
        return None
    if os.environ.get(SWITCH_ENV, "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    if _XLA_OPTION in os.environ.get("XLA_FLAGS", ""):
        return None
    return {_XLA_OPTION: LOOP_COMMAND_BUFFER_TYPES}


def jit_loop_program(fun: Callable[..., Any], **jit_kwargs: Any) -> Any:
    """``jax.jit(fun, **jit_kwargs)`` with :func:`loop_compiler_options` (none on the CPU).

    :param fun: the function to compile.
    :param jit_kwargs: ``jax.jit``'s other arguments (static_argnums, donate_argnums, ...).
    :return: the jitted function.
    """
    options = loop_compiler_options()
    if options is not None:
        jit_kwargs["compiler_options"] = options
    return jax.jit(fun, **jit_kwargs)
