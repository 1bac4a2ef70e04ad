"""``model.export(path, format=...)``: a trained policy as a file that runs without JAX.

The exported policy maps the env's raw observation to the env's action, with everything ``predict`` and the
env's wrappers do in between:

1. VecNormalize's observation normalization, if the model's env has one (or one passed explicitly):
   ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` with its current statistics;
2. the model's preprocessing: Box values as float32 (images divided by 255), Discrete and MultiDiscrete one-hot,
   Dict entries flattened and concatenated in the space's key order;
3. the acting network (:mod:`sbx_fast.common.export_nets`); CrossQ's BatchRenorm in evaluation mode;
4. the action head: the distribution's mode (``deterministic=True``: what ``predict(deterministic=True)`` returns),
   or a sample from standard noise (``deterministic=False``);
5. the action mapping: squashed actions rescaled from [-1, 1] to the Box, then clipped to it (PPO's Gaussian
   actions clipped only), argmax for Discrete (plus the space's start for DQN).

Formats: ``"numpy"`` (an ``.npz`` of the arrays and a JSON description, run by :class:`sbx_fast.deploy.NumpyPolicy`,
numpy only) and ``"onnx"`` (written with the ``onnx`` package, checked with onnxruntime when it is installed:
``pip install "sbx_fast[export]"``). A stochastic ONNX policy takes the standard noise as its second input,
``noise`` (see :func:`sbx_fast.deploy.onnx_graph.onnx_model`); the numpy runtime draws it itself. The arrays are
float32 (VecNormalize's statistics float64, as VecNormalize computes); a model trained with bf16 matmuls
(``policy_kwargs=dict(dtype="bfloat16")``) is exported in float32, so its exported actions differ from its
``predict()`` by bf16's rounding.
"""

from __future__ import annotations

import copy
import pathlib
from typing import Any

import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.export_nets import ArrayTable, actor_program
from sbx_fast.common.preprocessing import is_image_space
from sbx_fast.deploy.policy_file import FORMAT, VERSION, validate_spec, write_policy_file

__all__ = ["FORMATS", "export_policy", "policy_program"]

FORMATS = ("numpy", "onnx")


def _normalizer(vec_normalize: Any, key: str | None, table: ArrayTable) -> dict[str, Any] | None:
    """VecNormalize's statistics for one entry of the observation (None where it leaves the entry alone)."""
    if vec_normalize is None or not vec_normalize.norm_obs:
        return None
    rms = vec_normalize.obs_rms
    if key is not None:
        if not isinstance(rms, dict) or key not in rms:
            return None
        rms = rms[key]
    std = np.sqrt(np.asarray(rms.var, np.float64) + vec_normalize.epsilon)
    return {
        "mean": table.add("obs_mean", rms.mean, np.float64),
        "std": table.add("obs_std", std, np.float64),
        "clip": float(vec_normalize.clip_obs),
    }


def _observation_part(
    space: spaces.Space, key: str | None, vec_normalize: Any, normalize_images: bool, table: ArrayTable
) -> dict[str, Any]:
    part: dict[str, Any] = {"key": key, "shape": [int(n) for n in getattr(space, "shape", ()) or ()]}
    if isinstance(space, spaces.Box):
        scale = 1.0 / 255.0 if normalize_images and is_image_space(space) else None
        part.update(space="box", normalize=_normalizer(vec_normalize, key, table), scale=scale)
    elif isinstance(space, spaces.Discrete):
        part.update(space="discrete", shape=[], n=int(space.n), start=int(space.start))
    elif isinstance(space, spaces.MultiDiscrete):
        part.update(space="multi_discrete", nvec=[int(n) for n in np.asarray(space.nvec).reshape(-1)])
    elif isinstance(space, spaces.MultiBinary):
        part.update(space="multi_binary")
    else:
        raise SbxFastInputError(f"Observation space {space} cannot be exported")
    return part


def _action(model: Any, table: ArrayTable, head_kind: str) -> dict[str, Any]:
    space = model.action_space
    dtype = np.dtype(space.dtype).name
    if isinstance(space, spaces.Box):
        return {
            "space": "box",
            "shape": [int(n) for n in space.shape],
            "low": table.add("action_low", space.low),
            "high": table.add("action_high", space.high),
            "rescale": head_kind != "gaussian",  # squashed policies act in [-1, 1]; PPO's Gaussian in the env's units
            "clip": True,
            "dtype": dtype,
        }
    if isinstance(space, spaces.Discrete):
        # DQN acts in the space's indices (start included); PPO's predict returns the argmax itself
        start = int(space.start) if hasattr(model._fns, "q_net") else 0
        return {"space": "discrete", "shape": [], "start": start, "dtype": dtype}
    kind = "multi_discrete" if isinstance(space, spaces.MultiDiscrete) else "multi_binary"
    return {"space": kind, "shape": [int(n) for n in space.shape], "dtype": dtype}


def _resolve_vec_normalize(model: Any, vec_normalize: Any) -> Any:
    if isinstance(vec_normalize, str):
        if vec_normalize != "auto":
            raise SbxFastInputError(f"vec_normalize must be 'auto', None or a VecNormalize, got {vec_normalize!r}")
        return model.get_vec_normalize_env()
    if vec_normalize is not None and not all(hasattr(vec_normalize, a) for a in ("obs_rms", "clip_obs", "epsilon")):
        raise SbxFastInputError(
            f"vec_normalize must be 'auto', None or a VecNormalize (e.g. VecNormalize.load(path, venv)), got "
            f"{type(vec_normalize).__name__}"
        )
    return vec_normalize


def policy_program(
    model: Any, deterministic: bool = True, vec_normalize: Any = "auto"
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The exported policy of ``model`` as a description and its arrays (the format of
    :mod:`sbx_fast.deploy.policy_file`), without writing anything.

    :param model: a trained sbx_fast model.
    :param deterministic: the distribution's mode (what ``predict(deterministic=True)`` returns) or a sample.
    :param vec_normalize: "auto" (the model's env's VecNormalize, if any), None (no observation normalization) or a
        VecNormalize whose statistics to apply (a model loaded without its env).
    :return: (spec, arrays).
    """
    if not isinstance(deterministic, (bool, np.bool_)):
        raise SbxFastInputError(f"deterministic must be True or False, got {deterministic!r}")
    if model.observation_space is None or getattr(model, "state", None) is None:
        raise SbxFastInputError("This model has no networks yet: create it with an env, or load() it, then export()")
    vec_normalize = _resolve_vec_normalize(model, vec_normalize)
    dtype = getattr(getattr(model._fns, "actor", None) or getattr(model._fns, "network", None), "dtype", None)
    table = ArrayTable()
    program = actor_program(model, bool(deterministic), table)
    space = model.observation_space
    normalize_images = bool(getattr(model._fns, "normalize_images", True))
    if isinstance(space, spaces.Dict):
        parts = [_observation_part(sub, key, vec_normalize, normalize_images, table) for key, sub in space.spaces.items()]
    else:
        parts = [_observation_part(space, None, vec_normalize, normalize_images, table)]
    spec = {
        "format": FORMAT,
        "version": VERSION,
        "algorithm": model.algo_name,
        "deterministic": bool(deterministic),
        "observation": parts,
        "layers": program.layers,
        "head": program.head,
        "action": _action(model, table, program.head["kind"]),
        "noise": program.noise,
        "matmul_dtype": "float32" if dtype is None else np.dtype(dtype).name,  # bf16 models are exported in float32
    }
    validate_spec(spec, table.arrays)
    return spec, table.arrays


def export_policy(
    model: Any,
    path: str | pathlib.Path,
    format: str = "onnx",
    deterministic: bool = True,
    vec_normalize: Any = "auto",
    check: bool = True,
) -> pathlib.Path:
    """Write ``model``'s policy to ``path`` (see the module's docstring for what it computes).

    :param model: a trained sbx_fast model.
    :param path: the file (".npz" or ".onnx" is appended when it has no suffix).
    :param format: "numpy" (run with :class:`sbx_fast.deploy.NumpyPolicy`) or "onnx" (any ONNX runtime).
    :param deterministic: the mode (True) or a sampling policy.
    :param vec_normalize: "auto", None or a VecNormalize (see :func:`policy_program`).
    :param check: read the written file back and compare its actions on a few observations with the numpy runtime's
        (ONNX: with onnxruntime, when it is installed).
    :return: the path written.
    """
    if format not in FORMATS:
        raise SbxFastInputError(f"format must be one of {FORMATS}, got {format!r}")
    spec, arrays = policy_program(model, deterministic, vec_normalize)
    path = pathlib.Path(path)
    if format == "numpy":
        written = write_policy_file(path, spec, arrays)
        if check:
            from sbx_fast.deploy.runtime import NumpyPolicy

            NumpyPolicy.load(written)(_sample_observations(model.observation_space))
        return written
    from sbx_fast.deploy.onnx_graph import write_onnx_file
    from sbx_fast.deploy.onnx_policy import check_onnx_file

    written = write_onnx_file(path if path.suffix else path.with_suffix(".onnx"), spec, arrays)
    if check:
        check_onnx_file(written, spec, arrays, _sample_observations(model.observation_space))
    return written


def _sample_observations(space: spaces.Space, n: int = 8) -> Any:
    """A batch of ``n`` observations of ``space`` (a dict of batches for Dict spaces), for the checks."""
    space = copy.deepcopy(space)  # seeding a copy leaves the model's space's generator alone
    space.seed(0)
    samples = [space.sample() for _ in range(n)]
    if isinstance(space, spaces.Dict):
        return {key: np.stack([s[key] for s in samples]) for key in space.spaces}
    return np.stack(samples)
