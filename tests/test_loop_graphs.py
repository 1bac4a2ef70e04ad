"""The GPU compile option of sbx_fast's looping programs (sbx_fast/common/loop_graphs.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast.common import loop_graphs
from sbx_fast.common.loop_graphs import LOOP_COMMAND_BUFFER_TYPES, jit_loop_program, loop_compiler_options


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    monkeypatch.delenv(loop_graphs.SWITCH_ENV, raising=False)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    return monkeypatch


def test_options_only_on_gpu(clean_env: pytest.MonkeyPatch) -> None:
    assert loop_compiler_options("cpu") is None
    assert loop_compiler_options("tpu") is None
    assert loop_compiler_options() is None  # this machine: the CPU
    assert loop_compiler_options("gpu") == {"xla_gpu_enable_command_buffer": LOOP_COMMAND_BUFFER_TYPES}
    assert "WHILE" in LOOP_COMMAND_BUFFER_TYPES.split(",") and "CONDITIONAL" in LOOP_COMMAND_BUFFER_TYPES.split(",")


@pytest.mark.parametrize("value", ["0", "false", "off", " No "])
def test_switch_turns_it_off(clean_env: pytest.MonkeyPatch, value: str) -> None:
    clean_env.setenv(loop_graphs.SWITCH_ENV, value)
    assert loop_compiler_options("gpu") is None


def test_users_xla_flag_wins(clean_env: pytest.MonkeyPatch) -> None:
    clean_env.setenv("XLA_FLAGS", "--xla_gpu_enable_command_buffer=FUSION")
    assert loop_compiler_options("gpu") is None
    clean_env.setenv("XLA_FLAGS", "--xla_gpu_autotune_level=0")
    assert loop_compiler_options("gpu") is not None


def test_xla_accepts_the_option_value() -> None:
    # XLA validates every enum name of a compile option on any platform (a bad one raises INVALID_ARGUMENT), so
    # compiling here with the GPU option proves the value is what a GPU compile will parse; on the CPU it does nothing.
    def loop(x: jax.Array) -> jax.Array:
        return jax.lax.fori_loop(0, 3, lambda _, v: v * 2.0, x)

    fn = jax.jit(loop, compiler_options={"xla_gpu_enable_command_buffer": LOOP_COMMAND_BUFFER_TYPES})
    np.testing.assert_array_equal(np.asarray(fn(jnp.ones(2))), [8.0, 8.0])


def test_jit_loop_program_passes_the_options(clean_env: pytest.MonkeyPatch) -> None:
    seen: dict[str, object] = {}
    real_jit = jax.jit

    def spy(fun, **kwargs):  # noqa: ANN001, ANN202
        seen.update(kwargs)
        return real_jit(fun, **kwargs)

    clean_env.setattr(loop_graphs.jax, "jit", spy)
    clean_env.setattr(loop_graphs, "compute_platform", lambda: "gpu")
    fn = jit_loop_program(lambda x: x + 1, donate_argnums=(0,))
    assert seen == {"donate_argnums": (0,), "compiler_options": {"xla_gpu_enable_command_buffer": LOOP_COMMAND_BUFFER_TYPES}}
    np.testing.assert_array_equal(np.asarray(fn(jnp.zeros(2))), [1.0, 1.0])
    seen.clear()
    clean_env.setattr(loop_graphs, "compute_platform", lambda: "cpu")
    jit_loop_program(lambda x: x + 1)
    assert seen == {}
