"""The activation functions of sbx_fast's networks in numpy, as flax / jax.nn define them (pure functions).

Each maps a float32 array to one of the same shape; where flax has a parameter (leaky_relu's slope, elu's and
celu's alpha, gelu's tanh approximation) the value is flax's default, which is what the networks use.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["NUMPY_ACTIVATIONS", "sigmoid", "softplus"]

_SELU_ALPHA = 1.6732632423543772848170429916717
_SELU_SCALE = 1.0507009873554804934193349852946
_GELU_C = float(np.sqrt(2.0 / np.pi))


def sigmoid(x: np.ndarray) -> np.ndarray:
    """1 / (1 + exp(-x)), computed as 0.5 (1 + tanh(x / 2)) (no overflow for large |x|).

    :param x: inputs.
    :return: values in (0, 1).
    """
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def softplus(x: np.ndarray) -> np.ndarray:
    """log(1 + exp(x)) (jax.nn.softplus: ``logaddexp(x, 0)``).

    :param x: inputs.
    :return: positive values.
    """
    return np.logaddexp(x, np.zeros((), x.dtype))


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0, out=x)  # in place: the runtime only passes arrays it owns


def _tanh(x: np.ndarray) -> np.ndarray:
    return np.tanh(x, out=x)


def _elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _gelu(x: np.ndarray) -> np.ndarray:
    # flax.linen.gelu = jax.nn.gelu(approximate=True)
    return 0.5 * x * (1.0 + np.tanh(_GELU_C * (x + 0.044715 * x**3)))


def _leaky_relu(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0, x, 0.01 * x)


def _silu(x: np.ndarray) -> np.ndarray:
    return x * sigmoid(x)


def _selu(x: np.ndarray) -> np.ndarray:
    return _SELU_SCALE * np.where(x > 0, x, _SELU_ALPHA * np.expm1(np.minimum(x, 0.0)))


def _mish(x: np.ndarray) -> np.ndarray:
    return x * np.tanh(softplus(x))


def _identity(x: np.ndarray) -> np.ndarray:
    return x


NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "relu": _relu,
    "tanh": _tanh,
    "elu": _elu,
    "gelu": _gelu,
    "leaky_relu": _leaky_relu,
    "silu": _silu,
    "sigmoid": sigmoid,
    "softplus": softplus,
    "selu": _selu,
    "celu": _elu,  # celu with flax's alpha = 1 is elu
    "mish": _mish,
    "identity": _identity,
}
