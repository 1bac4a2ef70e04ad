"""Data-only encoding of the attributes a model file stores: JSON plus a small, explicit codec.

Every value that JSON cannot hold as it is becomes ``{":codec:": NAME, ...fields}``, where NAME is one
of the entries below; decoding builds objects only from this fixed list, so reading a file never runs
code stored in it (no pickle, no import of a module the file names).

- ``tuple``, ``dict`` (non-string keys), ``set``: containers of encoded values
- ``ndarray``, ``scalar``: numpy arrays and scalars (dtype, shape, little-endian bytes in base64; no object dtype)
- ``dtype``: a numpy or jax.numpy dtype or scalar type (``np.float32``, ``jnp.float32``, ``np.dtype("int64")``)
- ``space``: gymnasium Box / Discrete / MultiDiscrete / MultiBinary / Dict / Tuple (dtype, shape, bounds)
- ``schedule``: constant and linear schedules (sbx_fast's and SB3's classes)
- ``train_freq``, ``train_freq_unit``: SB3's ``TrainFreq`` and its unit
- ``action_noise``: Normal, Ornstein-Uhlenbeck and vectorized action noise, by their parameters
- ``goal_selection_strategy``: HER's ``GoalSelectionStrategy`` (sbx_fast's or SB3's), by its name
- ``ref``: a class or function from a whitelist of names (gymnasium spaces, sbx_fast buffers and noises,
  flax/jax activations, optax optimizers, PyTorch activation and optimizer classes by name)
- ``unstorable``: what the codec cannot hold (a lambda schedule, a custom class): saved with a warning,
  as its value at the time of saving where it is a schedule, else left out when loading
"""

from __future__ import annotations

import base64
import importlib
import math
import sys
from typing import Any

import numpy as np
from gymnasium import spaces

CODEC = ":codec:"
LEGACY_PICKLE = ":serialized:"  # SB3's (and sbx_fast 0.1's) cloudpickled entries

_DTYPE_NAMES = {
    "bool",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
    "float16",
    "float32",
    "float64",
    "complex64",
    "complex128",
    "bfloat16",
}
_SPACE_CLASSES = ("Box", "Discrete", "MultiDiscrete", "MultiBinary", "Dict", "Tuple")
_ACTIVATION_NAMES = ("relu", "tanh", "elu", "gelu", "leaky_relu", "silu", "swish", "sigmoid", "softplus", "selu", "celu")
_OPTAX_NAMES = (
    "adam",
    "adamw",
    "sgd",
    "rmsprop",
    "radam",
    "nadam",
    "nadamw",
    "lamb",
    "lion",
    "adabelief",
    "adagrad",
    "adamax",
    "adamaxw",
    "adafactor",
    "novograd",
    "yogi",
    "lars",
    "amsgrad",
)
_TORCH_CLASSES = {
    "torch.nn": ("ReLU", "Tanh", "ELU", "GELU", "LeakyReLU", "SiLU", "Sigmoid", "Softplus", "SELU", "CELU", "Mish"),
    "torch.optim": ("Adam", "AdamW", "RMSprop", "SGD"),
}
_SBX_CLASSES = {
    "sbx_fast.common.buffers": ("ReplayBuffer", "DictReplayBuffer", "NStepReplayBuffer"),
    "sbx_fast.common.noise": ("NormalActionNoise", "OrnsteinUhlenbeckActionNoise", "VectorizedActionNoise"),
    "sbx_fast.her.her_replay_buffer": ("HerReplayBuffer",),
}
# Attributes that hold a function of progress_remaining: an unstorable one keeps its current value.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "exploration_schedule", "ent_coef", "target_kl")


class NotStorable(Exception):
    """The value has no data encoding (raised while encoding)."""


class UndecodableEntry(Exception):
    """An entry of a file that the codec cannot decode (an unknown name, a damaged field)."""


# -- the whitelist of classes and functions -----------------------------------------------------


def _refs() -> dict[str, Any]:
    """Name -> object for every class or function a file may name (built on first use)."""
    global _REFS
    if _REFS is None:
        import flax.linen as nn
        import optax

        refs: dict[str, Any] = {f"gymnasium.spaces.{name}": getattr(spaces, name) for name in _SPACE_CLASSES}
        refs.update({f"flax.linen.{name}": getattr(nn, name) for name in _ACTIVATION_NAMES if hasattr(nn, name)})
        refs.update({f"optax.{name}": getattr(optax, name) for name in _OPTAX_NAMES if hasattr(optax, name)})
        for module, names in _SBX_CLASSES.items():  # imported here: buffers and noise sit beside this module
            mod = importlib.import_module(module)
            refs.update({f"{module}.{name}": getattr(mod, name) for name in names})
        _REFS = refs
    return _REFS


_REFS: dict[str, Any] | None = None


def _torch_name(value: Any) -> str | None:
    if not isinstance(value, type) or not value.__module__.startswith("torch"):
        return None
    for module, names in _TORCH_CLASSES.items():
        if value.__name__ in names and value.__module__.startswith(module):
            return f"{module}.{value.__name__}"
    return None


def _torch_class(name: str) -> Any:
    """The PyTorch class if torch is already imported, else a stand-in with its name and module: sbx_fast
    translates PyTorch activations and optimizers by class name, so the stand-in works the same."""
    module, _, cls_name = name.rpartition(".")
    if cls_name not in _TORCH_CLASSES.get(module, ()):
        raise UndecodableEntry(f"unknown PyTorch class {name!r}")
    if "torch" in sys.modules:
        return getattr(importlib.import_module(module), cls_name)
    return _STAND_INS.setdefault(name, type(cls_name, (), {"__module__": module, "__doc__": f"Stand-in for {name}."}))


_STAND_INS: dict[str, type] = {}


def ref_name(value: Any) -> str | None:
    """The whitelisted name of a class or function, or None."""
    torch_name = _torch_name(value)
    if torch_name is not None:
        return torch_name
    for name, obj in _refs().items():
        if obj is value:
            return name
    return None


def resolve_ref(name: str) -> Any:
    """The class or function a whitelisted name stands for (never imports a module the file chose)."""
    if name.startswith("torch."):
        return _torch_class(name)
    if name not in _refs():
        raise UndecodableEntry(f"{name!r} is not a class or function sbx_fast restores from a file")
    return _refs()[name]


# -- arrays and dtypes ----------------------------------------------------------------------------


def _dtype_name(dtype: Any) -> str:
    name = np.dtype(dtype).name
    if name not in _DTYPE_NAMES:
        raise NotStorable(f"dtype {dtype!r}")
    return name


def _to_dtype(name: str) -> np.dtype:
    if name not in _DTYPE_NAMES:
        raise UndecodableEntry(f"unknown dtype {name!r}")
    if name == "bfloat16":
        import jax.numpy as jnp

        return np.dtype(jnp.bfloat16)
    return np.dtype(name)


def _encode_array(array: np.ndarray) -> dict[str, Any]:
    dtype = _dtype_name(array.dtype)
    data = np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
    return {CODEC: "ndarray", "dtype": dtype, "shape": list(array.shape), "data": base64.b64encode(data).decode()}


def _decode_array(obj: dict[str, Any]) -> np.ndarray:
    dtype = _to_dtype(obj["dtype"])
    shape = tuple(int(n) for n in obj["shape"])
    raw = base64.b64decode(obj["data"], validate=True)
    if len(raw) != math.prod(shape) * dtype.itemsize:
        raise UndecodableEntry(f"array of shape {shape} and dtype {dtype} has {len(raw)} bytes")
    return np.frombuffer(raw, dtype=dtype.newbyteorder("<")).astype(dtype).reshape(shape)


def _is_dtype_like(value: Any) -> bool:
    if isinstance(value, np.dtype):
        return True
    if isinstance(value, type) and issubclass(value, np.generic):
        return True
    return type(value).__name__ == "_ScalarMeta"  # jax.numpy's scalar types (jnp.float32)


# -- encoding -------------------------------------------------------------------------------------


def encode(value: Any) -> Any:
    """A JSON-compatible form of ``value`` (see the module docstring).

    :param value: the value.
    :return: plain JSON data.
    :raises NotStorable: if the codec has no encoding for the value or something inside it.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int) and type(value) is int:
        return value
    if type(value) is float:
        return value
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            raise NotStorable("an object array")
        return _encode_array(value)
    if isinstance(value, np.generic):
        return {CODEC: "scalar", "value": _encode_array(np.asarray(value))}
    if _is_dtype_like(value):
        kind = "jax" if type(value).__name__ == "_ScalarMeta" else ("dtype" if isinstance(value, np.dtype) else "numpy")
        return {CODEC: "dtype", "name": _dtype_name(value), "kind": kind}
    if isinstance(value, list):
        return [encode(item) for item in value]
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        return {CODEC: "tuple", "items": [encode(item) for item in value]}
    if isinstance(value, (set, frozenset)):
        return {CODEC: "set", "items": [encode(item) for item in sorted(value, key=repr)]}
    if isinstance(value, dict):
        if all(isinstance(k, str) for k in value) and CODEC not in value and LEGACY_PICKLE not in value:
            return {k: encode(v) for k, v in value.items()}
        return {CODEC: "dict", "items": [[encode(k), encode(v)] for k, v in value.items()]}
    if isinstance(value, spaces.Space):
        return _encode_space(value)
    encoded = _encode_object(value)
    if encoded is not None:
        return encoded
    name = ref_name(value)
    if name is not None:
        return {CODEC: "ref", "name": name}
    raise NotStorable(f"a {type(value).__module__}.{type(value).__qualname__}")


def _encode_space(space: spaces.Space) -> dict[str, Any]:
    base = {CODEC: "space"}
    if type(space) is spaces.Box:
        return {**base, "type": "Box", "low": encode(space.low), "high": encode(space.high), "dtype": _dtype_name(space.dtype)}
    if type(space) is spaces.Discrete:
        return {**base, "type": "Discrete", "n": int(space.n), "start": int(space.start), "dtype": _dtype_name(space.dtype)}
    if type(space) is spaces.MultiDiscrete:
        return {
            **base,
            "type": "MultiDiscrete",
            "nvec": encode(np.asarray(space.nvec)),
            "start": encode(np.asarray(space.start)),
            "dtype": _dtype_name(space.dtype),
        }
    if type(space) is spaces.MultiBinary:
        n = space.n
        return {**base, "type": "MultiBinary", "n": np.asarray(n).tolist()}
    if type(space) is spaces.Dict:
        return {**base, "type": "Dict", "items": [[key, _encode_space(sub)] for key, sub in space.spaces.items()]}
    if type(space) is spaces.Tuple:
        return {**base, "type": "Tuple", "items": [_encode_space(sub) for sub in space.spaces]}
    raise NotStorable(f"a {type(space).__name__} space")


def _encode_object(value: Any) -> dict[str, Any] | None:
    """Schedules, TrainFreq and action noises by their parameters (None for anything else)."""
    from sbx_fast.common.type_aliases import TrainFreq, TrainFrequencyUnit

    cls, module = type(value).__name__, type(value).__module__
    ours_or_sb3 = module in ("sbx_fast.common.utils", "stable_baselines3.common.utils")
    if isinstance(value, TrainFrequencyUnit):
        return {CODEC: "train_freq_unit", "value": value.value}
    if isinstance(value, TrainFreq):
        return {CODEC: "train_freq", "frequency": int(value.frequency), "unit": value.unit.value}
    if ours_or_sb3 and cls == "LinearSchedule":
        fields = {"start": float(value.start), "end": float(value.end), "end_fraction": float(value.end_fraction)}
        return {CODEC: "schedule", "type": "linear", **fields}
    if ours_or_sb3 and cls == "ConstantSchedule":
        return {CODEC: "schedule", "type": "constant", "value": float(getattr(value, "value", getattr(value, "val", 0.0)))}
    if ours_or_sb3 and cls == "FloatSchedule":  # SB3's wrapper around another schedule
        inner = getattr(value, "value_schedule", None)
        return _encode_object(inner) if inner is not None else None
    if module == "sbx_fast.common.noise":
        return _encode_noise(value)
    if cls == "GoalSelectionStrategy" and module in (
        "sbx_fast.her.goal_selection_strategy",
        "stable_baselines3.her.goal_selection_strategy",
    ):
        return {CODEC: "goal_selection_strategy", "name": value.name.lower()}
    return None


def _encode_noise(noise: Any) -> dict[str, Any] | None:
    cls = type(noise).__name__
    if cls == "NormalActionNoise":
        fields = {"mean": encode(noise._mu), "sigma": encode(noise._sigma), "dtype": encode(noise._dtype)}
        return {CODEC: "action_noise", "type": cls, **fields}
    if cls == "OrnsteinUhlenbeckActionNoise":
        return {
            CODEC: "action_noise",
            "type": cls,
            "mean": encode(noise._mu),
            "sigma": encode(noise._sigma),
            "theta": float(noise._theta),
            "dt": float(noise._dt),
            "initial_noise": encode(noise.initial_noise),
            "noise_prev": encode(np.asarray(noise.noise_prev)),
            "dtype": encode(noise._dtype),
        }
    if cls == "VectorizedActionNoise":
        return {
            CODEC: "action_noise",
            "type": cls,
            "base_noise": encode(noise.base_noise),
            "noises": [encode(n) for n in noise.noises],
            "n_envs": int(noise.n_envs),
        }
    return None


def encode_unstorable(value: Any, schedule_value: float | None) -> dict[str, Any]:
    """The placeholder for a value the codec cannot hold (with a schedule's current value, if any)."""
    entry = {CODEC: "unstorable", "type": f"{type(value).__module__}.{type(value).__qualname__}", "repr": repr(value)[:200]}
    if schedule_value is not None:
        entry["value"] = schedule_value
    return entry


# -- decoding -------------------------------------------------------------------------------------


def decode(obj: Any) -> Any:
    """The value :func:`encode` encoded.

    :param obj: JSON data.
    :return: the value.
    :raises UndecodableEntry: for names outside the codec or damaged fields (and for pickled entries).
    """
    if isinstance(obj, list):
        return [decode(item) for item in obj]
    if not isinstance(obj, dict):
        return obj
    if LEGACY_PICKLE in obj:
        raise UndecodableEntry("a pickled entry")
    if CODEC not in obj:
        return {k: decode(v) for k, v in obj.items()}
    try:
        return _decode_tagged(obj)
    except UndecodableEntry:
        raise
    except Exception as e:  # a damaged field: a KeyError, a wrong type, bad base64
        raise UndecodableEntry(f"damaged {obj.get(CODEC)!r} entry ({type(e).__name__}: {e})") from None


def _decode_tagged(obj: dict[str, Any]) -> Any:
    kind = obj[CODEC]
    if kind == "tuple":
        return tuple(decode(item) for item in obj["items"])
    if kind == "set":
        return {decode(item) for item in obj["items"]}
    if kind == "dict":
        return {decode(k): decode(v) for k, v in obj["items"]}
    if kind == "ndarray":
        return _decode_array(obj)
    if kind == "scalar":
        return _decode_array(obj["value"])[()]
    if kind == "dtype":
        dtype = _to_dtype(obj["name"])
        if obj.get("kind") == "dtype":
            return dtype
        if obj.get("kind") == "jax":
            import jax.numpy as jnp

            return getattr(jnp, obj["name"])
        return dtype.type
    if kind == "space":
        return _decode_space(obj)
    if kind == "schedule":
        # by name, like the whitelist: common.utils reaches the vec envs, which load files through this module
        utils = importlib.import_module("sbx_fast.common.utils")
        ConstantSchedule, LinearSchedule = utils.ConstantSchedule, utils.LinearSchedule  # noqa: N806

        if obj["type"] == "constant":
            return ConstantSchedule(float(obj["value"]))
        if obj["type"] == "linear":
            return LinearSchedule(float(obj["start"]), float(obj["end"]), float(obj["end_fraction"]))
    if kind in ("train_freq", "train_freq_unit"):
        from sbx_fast.common.type_aliases import TrainFreq, TrainFrequencyUnit

        if kind == "train_freq_unit":
            return TrainFrequencyUnit(obj["value"])
        return TrainFreq(int(obj["frequency"]), TrainFrequencyUnit(obj["unit"]))
    if kind == "action_noise":
        return _decode_noise(obj)
    if kind == "goal_selection_strategy":
        from sbx_fast.her.goal_selection_strategy import KEY_TO_GOAL_STRATEGY

        return KEY_TO_GOAL_STRATEGY[str(obj["name"])]
    if kind == "ref":
        return resolve_ref(str(obj["name"]))
    if kind == "unstorable":
        if "value" in obj:
            return float(obj["value"])
        raise UndecodableEntry(f"a {obj.get('type')} that sbx_fast could not store ({obj.get('repr')})")
    raise UndecodableEntry(f"unknown codec entry {kind!r} (a file from a newer sbx_fast?)")


def _decode_space(obj: dict[str, Any]) -> spaces.Space:
    kind = obj["type"]
    if kind == "Box":
        low, high = decode(obj["low"]), decode(obj["high"])
        return spaces.Box(low=low, high=high, shape=low.shape, dtype=_to_dtype(obj["dtype"]))
    if kind == "Discrete":
        return spaces.Discrete(int(obj["n"]), start=int(obj.get("start", 0)), dtype=_to_dtype(obj.get("dtype", "int64")))
    if kind == "MultiDiscrete":
        return spaces.MultiDiscrete(decode(obj["nvec"]), dtype=_to_dtype(obj["dtype"]), start=decode(obj["start"]))
    if kind == "MultiBinary":
        return spaces.MultiBinary(obj["n"])
    if kind == "Dict":
        return spaces.Dict({str(key): _decode_space(sub) for key, sub in obj["items"]})
    if kind == "Tuple":
        return spaces.Tuple([_decode_space(sub) for sub in obj["items"]])
    raise UndecodableEntry(f"unknown space type {kind!r}")


def _decode_noise(obj: dict[str, Any]) -> Any:
    from sbx_fast.common import noise

    kind = obj["type"]
    if kind == "NormalActionNoise":
        return noise.NormalActionNoise(decode(obj["mean"]), decode(obj["sigma"]), dtype=decode(obj["dtype"]))
    if kind == "OrnsteinUhlenbeckActionNoise":
        result = noise.OrnsteinUhlenbeckActionNoise(
            decode(obj["mean"]),
            decode(obj["sigma"]),
            theta=float(obj["theta"]),
            dt=float(obj["dt"]),
            initial_noise=decode(obj["initial_noise"]),
            dtype=decode(obj["dtype"]),
        )
        result.noise_prev = decode(obj["noise_prev"])
        return result
    if kind == "VectorizedActionNoise":
        result = noise.VectorizedActionNoise(decode(obj["base_noise"]), int(obj["n_envs"]))
        result.noises = [decode(n) for n in obj["noises"]]
        return result
    raise UndecodableEntry(f"unknown action noise {kind!r}")
