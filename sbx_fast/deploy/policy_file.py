"""The exported policy's file: one ``.npz`` holding the arrays and, under ``SPEC_KEY``, a JSON description of the
program that maps a raw observation to an action (numpy only; read with ``allow_pickle=False``).

The description (``spec``) is a dict::

    {"format": "sbx_fast.policy", "version": 1, "algorithm": "SAC", "deterministic": true,
     "observation": [part, ...],   # in concatenation order; each part one Box/Discrete/... entry of the observation
     "layers": [layer, ...],       # the trunk: features -> latent
     "head": {...},                # latent -> actions in the policy's space
     "action": {...},              # the policy's space -> the env's action space
     "noise": null | {...}}        # stochastic policies: the standard noise the head reads

Array entries of the spec are names of arrays in the file. An observation part is
``{"key": None | str, "space": "box" | "discrete" | "multi_discrete" | "multi_binary", "shape": [...],
"normalize": None | {"mean", "std", "clip"} (float64: VecNormalize's
(obs - mean) / std, clipped, then float32), "scale": None | float, "n": int, "start": int, "nvec": [...]}``;
a layer ``{"op": "dense", "weight", "bias"}``, ``{"op": "affine", "scale", "shift"}`` (BatchRenorm in evaluation
mode) or ``{"op": "activation", "fn": name}``; the head ``{"kind": ..., "mean": dense, "log_std": None | dense |
{"param"}, "clip_mean": None | float, "sde_std": None | array name, "nvec": [...]}`` with kind one of ``HEAD_KINDS``;
the action ``{"space": "box", "shape", "low", "high", "rescale", "clip"}``, ``{"space": "discrete", "start"}``,
``{"space": "multi_discrete"}`` or ``{"space": "multi_binary", "shape"}``; the noise
``{"distribution": "normal" | "gumbel" | "logistic", "shape": [...], "held": bool}`` (``held``: gSDE's exploration
matrix, drawn once and kept until resampled; else one draw per observation, the shape without the batch axis).
"""

from __future__ import annotations

import json
import pathlib
import zipfile
from typing import Any

import numpy as np

__all__ = [
    "ACTIVATIONS",
    "FORMAT",
    "HEAD_KINDS",
    "SPEC_KEY",
    "VERSION",
    "PolicyFileError",
    "read_policy_file",
    "validate_spec",
    "write_policy_file",
]

FORMAT = "sbx_fast.policy"
VERSION = 1
SPEC_KEY = "__spec__"
ACTIVATIONS = (
    "relu",
    "tanh",
    "elu",
    "gelu",
    "leaky_relu",
    "silu",
    "sigmoid",
    "softplus",
    "selu",
    "celu",
    "mish",
    "identity",
)
HEAD_KINDS = ("tanh", "squashed_gaussian", "gaussian", "categorical", "multi_categorical", "bernoulli")
_SPACES = ("box", "discrete", "multi_discrete", "multi_binary")
_NOISE = ("normal", "gumbel", "logistic")


class PolicyFileError(ValueError):
    """A policy file that is not one, is of another version, or describes something this runtime cannot run."""


def write_policy_file(path: str | pathlib.Path, spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> pathlib.Path:
    """Write ``spec`` and ``arrays`` to one ``.npz`` (".npz" is appended when the path has no suffix).

    :param path: the file to write.
    :param spec: the description (validated first, see :func:`validate_spec`).
    :param arrays: the arrays it names (float32, or integer for index tables).
    :return: the path written.
    """
    validate_spec(spec, arrays)
    path = pathlib.Path(path)
    if not path.suffix:
        path = path.with_suffix(".npz")
    encoded = np.frombuffer(json.dumps(spec, sort_keys=True).encode("utf-8"), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **{SPEC_KEY: encoded}, **arrays)
    tmp.replace(path)  # atomically: a crash never leaves half a policy
    return path


def read_policy_file(path: str | pathlib.Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a file written by :func:`write_policy_file` (arrays only: nothing is unpickled).

    :param path: the ``.npz`` file.
    :return: (spec, arrays).
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No policy file at {path} (export one with model.export({str(path)!r}, format='numpy'))")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, ValueError, OSError) as e:
        raise PolicyFileError(f"{path} is not a policy file written by model.export(..., format='numpy'): {e}") from e
    if SPEC_KEY not in arrays:
        raise PolicyFileError(f"{path} has no {SPEC_KEY!r} entry: it is an .npz, but not one written by model.export()")
    try:
        spec = json.loads(arrays.pop(SPEC_KEY).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PolicyFileError(f"{path}: the policy description is not valid JSON ({e})") from e
    validate_spec(spec, arrays)
    return spec, arrays


def _need(condition: bool, message: str) -> None:
    if not condition:
        raise PolicyFileError(message)


def _check_array(arrays: dict[str, np.ndarray], name: Any, where: str) -> np.ndarray:
    _need(isinstance(name, str) and name in arrays, f"{where}: the array {name!r} is missing from the policy file")
    return arrays[name]


def _check_dense(layer: Any, arrays: dict[str, np.ndarray], where: str) -> None:
    _need(isinstance(layer, dict), f"{where}: a dense layer must be a dict with 'weight' and 'bias'")
    weight = _check_array(arrays, layer.get("weight"), where)
    bias = _check_array(arrays, layer.get("bias"), where)
    _need(weight.ndim == 2 and bias.shape == weight.shape[1:], f"{where}: weight {weight.shape} and bias {bias.shape}")


def validate_spec(spec: Any, arrays: dict[str, np.ndarray]) -> None:
    """Check a policy description against the arrays it names; a :class:`PolicyFileError` says what is wrong.

    :param spec: the description.
    :param arrays: the arrays.
    """
    _need(isinstance(spec, dict) and spec.get("format") == FORMAT, f"not a {FORMAT} description")
    version = spec.get("version")
    _need(
        version == VERSION,
        f"policy format version {version!r}, this runtime reads version {VERSION}: export the policy again with this "
        "sbx_fast version, or use the sbx_fast version that wrote it",
    )
    parts = spec.get("observation")
    _need(isinstance(parts, list) and len(parts) > 0, "observation: a non-empty list of parts")
    for i, part in enumerate(parts):
        where = f"observation[{i}]"
        _need(isinstance(part, dict) and part.get("space") in _SPACES, f"{where}: space must be one of {_SPACES}")
        if part.get("normalize") is not None:
            for name in ("mean", "std"):
                _check_array(arrays, part["normalize"].get(name), where)
    for i, layer in enumerate(spec.get("layers", [])):
        where = f"layers[{i}]"
        op = layer.get("op") if isinstance(layer, dict) else None
        if op == "dense":
            _check_dense(layer, arrays, where)
        elif op == "affine":
            _check_array(arrays, layer.get("scale"), where)
            _check_array(arrays, layer.get("shift"), where)
        elif op == "activation":
            _need(layer.get("fn") in ACTIVATIONS, f"{where}: activation {layer.get('fn')!r} unknown, not in {ACTIVATIONS}")
        else:
            raise PolicyFileError(f"{where}: op {op!r} unknown (dense, affine, activation)")
    head = spec.get("head")
    _need(isinstance(head, dict) and head.get("kind") in HEAD_KINDS, f"head: kind must be one of {HEAD_KINDS}")
    _check_dense(head.get("mean"), arrays, "head.mean")
    action = spec.get("action")
    _need(isinstance(action, dict) and action.get("space") in _SPACES, f"action: space must be one of {_SPACES}")
    noise = spec.get("noise")
    _need(spec.get("deterministic") in (True, False), "deterministic: true or false")
    _need((noise is None) == bool(spec["deterministic"]), "noise: null exactly when the policy is deterministic")
    if noise is not None:
        _need(noise.get("distribution") in _NOISE, f"noise.distribution must be one of {_NOISE}")
        _need(all(isinstance(n, int) and n > 0 for n in noise.get("shape", [None])), "noise.shape: positive ints")
