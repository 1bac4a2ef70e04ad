"""Running an exported policy on a robot: numpy only, no JAX, flax or optax.

- :class:`NumpyPolicy` runs a policy written by ``model.export(path, format="numpy")``;
- :class:`OnnxPolicy` runs one written with ``format="onnx"`` through onnxruntime (the ``export`` extra);
- :mod:`sbx_fast.deploy.control_loop` calls a policy at a fixed rate and measures its timing.
"""

from __future__ import annotations

from typing import Any

from sbx_fast.deploy.policy_file import PolicyFileError, read_policy_file
from sbx_fast.deploy.runtime import NumpyPolicy

__all__ = ["NumpyPolicy", "OnnxPolicy", "PolicyFileError", "load_policy", "read_policy_file"]


def load_policy(path: str, **kwargs: Any) -> Any:
    """Load an exported policy by its suffix: ``.npz`` with numpy, ``.onnx`` with onnxruntime.

    :param path: the file.
    :param kwargs: passed to :class:`NumpyPolicy.load` or :class:`OnnxPolicy` (``seed``, ``sde_sample_freq``).
    :return: the policy, called as ``policy(observation) -> action``.
    """
    if str(path).endswith(".onnx"):
        from sbx_fast.deploy.onnx_policy import OnnxPolicy

        return OnnxPolicy(path, **kwargs)
    return NumpyPolicy.load(path, **kwargs)


def __getattr__(name: str) -> Any:
    if name == "OnnxPolicy":  # imported on use: the numpy runtime never needs onnxruntime's module
        from sbx_fast.deploy.onnx_policy import OnnxPolicy

        return OnnxPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
