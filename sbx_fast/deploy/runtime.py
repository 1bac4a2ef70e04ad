"""Run an exported policy with numpy alone: :class:`NumpyPolicy` maps the env's raw observation to the env's action.

Nothing here imports JAX, flax, optax or sbx_fast's training code, so the runtime fits a robot's small computer::

    from sbx_fast.deploy import NumpyPolicy

    policy = NumpyPolicy.load("policy.npz")   # written by model.export("policy.npz", format="numpy")
    action = policy(observation)              # one observation (or a batch with a leading axis)

The program (observation preprocessing, the layers, the action head and the action mapping) is read once from the
file's description and turned into a list of numpy calls; a call then allocates only the intermediate vectors.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np

from sbx_fast.deploy.activations import NUMPY_ACTIVATIONS
from sbx_fast.deploy.fast_path import build_fast_path
from sbx_fast.deploy.policy_file import read_policy_file, validate_spec

__all__ = ["NumpyPolicy", "draw_noise"]

Array = np.ndarray
_LOG_STD_MIN, _LOG_STD_MAX = -20.0, 2.0  # the SAC family's clip of the state-dependent log std


def _clip(x: Array, low: Any, high: Any) -> Array:
    """np.clip in place, as two ufunc calls (np.clip's dispatch costs several microseconds a call)."""
    np.maximum(x, low, out=x)
    return np.minimum(x, high, out=x)


def _f32(arrays: dict[str, Array], name: str) -> Array:
    return np.ascontiguousarray(arrays[name], dtype=np.float32)


def _dense(arrays: dict[str, Array], layer: dict[str, Any]) -> Callable[[Array], Array]:
    weight, bias = _f32(arrays, layer["weight"]), _f32(arrays, layer["bias"])

    def dense(x: Array) -> Array:
        y = x @ weight
        y += bias
        return y

    return dense


def _affine(arrays: dict[str, Array], layer: dict[str, Any]) -> Callable[[Array], Array]:
    scale, shift = _f32(arrays, layer["scale"]), _f32(arrays, layer["shift"])

    def affine(x: Array) -> Array:
        y = x * scale
        y += shift
        return y

    return affine


def _layer(arrays: dict[str, Array], layer: dict[str, Any]) -> Callable[[Array], Array]:
    if layer["op"] == "dense":
        return _dense(arrays, layer)
    if layer["op"] == "affine":
        return _affine(arrays, layer)
    return NUMPY_ACTIVATIONS[layer["fn"]]


class _ObservationPart:
    """One entry of the observation (the whole observation unless it is a Dict): raw values -> float32 features."""

    def __init__(self, part: dict[str, Any], arrays: dict[str, Array]) -> None:
        self.key: str | None = part.get("key")
        self.space: str = part["space"]
        self.shape = tuple(part.get("shape", ()))
        norm = part.get("normalize")
        # VecNormalize's statistics, in float64 as VecNormalize computes: (obs - mean) / std, clipped, then float32
        self.mean = None if norm is None else np.asarray(arrays[norm["mean"]], np.float64).reshape(-1)
        self.std = None if norm is None else np.asarray(arrays[norm["std"]], np.float64).reshape(-1)
        self.clip = None if norm is None else float(norm["clip"])
        self.scale = part.get("scale")
        self.n = int(part.get("n", 0))
        self.start = int(part.get("start", 0))
        self.nvec = [int(n) for n in part.get("nvec", [])]

    def batch_size(self, value: Any) -> tuple[Array, int, bool]:
        """The value as an array, its batch size and whether it had a batch axis (a clear error for a wrong shape)."""
        arr = np.asarray(value)
        if arr.shape == self.shape:
            return arr, 1, False
        if arr.ndim == len(self.shape) + 1 and arr.shape[1:] == self.shape:
            return arr, arr.shape[0], True
        where = "" if self.key is None else f" for key {self.key!r}"
        raise ValueError(
            f"Unexpected observation shape {arr.shape}{where}: this policy takes {self.shape} or (batch, "
            f"{', '.join(map(str, self.shape))})"
        )

    def features(self, arr: Array, batch: int) -> Array:
        """float32 features of shape (batch, flat size), always a new array (later steps work in place)."""
        if self.space == "box" or self.space == "multi_binary":
            if self.mean is None:
                x = np.array(arr, dtype=np.float32).reshape(batch, -1)
            else:
                z = np.asarray(arr, dtype=np.float64).reshape(batch, -1) - self.mean
                z /= self.std
                x = _clip(z, -self.clip, self.clip).astype(np.float32)
            if self.scale is not None:
                x *= np.float32(self.scale)
            return x
        if self.space == "discrete":
            index = arr.reshape(batch).astype(np.int64) - self.start
            if np.any(index < 0) or np.any(index >= self.n):
                raise ValueError(f"Discrete observation {arr.tolist()!r} outside [{self.start}, {self.start + self.n})")
            return _one_hot(index, self.n)
        flat = arr.reshape(batch, -1).astype(np.int64)
        return np.concatenate([_one_hot(flat[:, i], n) for i, n in enumerate(self.nvec)], axis=1)


def draw_noise(rng: np.random.Generator, noise: dict[str, Any], batch: int) -> Array:
    """The standard noise a stochastic policy's head reads (its description's ``noise`` entry).

    :param rng: the generator.
    :param noise: ``{"distribution": "normal" | "gumbel" | "logistic", "shape": [...], "held": bool}``.
    :param batch: the batch size (ignored for a held gSDE matrix, which has no batch axis).
    :return: float32 noise, shape ``(batch, *shape)`` or ``shape`` when held.
    """
    shape = tuple(noise["shape"]) if noise.get("held") else (batch, *noise["shape"])
    if noise["distribution"] == "normal":
        return rng.standard_normal(shape, dtype=np.float32)
    if noise["distribution"] == "gumbel":
        return rng.gumbel(size=shape).astype(np.float32)
    return rng.logistic(size=shape).astype(np.float32)


def _one_hot(index: Array, n: int) -> Array:
    # jax.nn.one_hot: an index outside [0, n) gives a row of zeros
    return (index[:, None] == np.arange(n)[None, :]).astype(np.float32)


class NumpyPolicy:
    """An exported policy (``model.export(path, format="numpy")``), run with numpy.

    :param spec: the policy's description (see :mod:`sbx_fast.deploy.policy_file`).
    :param arrays: the arrays it names.
    :param seed: seed of the noise of a stochastic policy (unused by deterministic ones).
    :param sde_sample_freq: gSDE policies (stochastic): draw a new exploration matrix every this many calls;
        -1 only at construction and :meth:`reset_noise` (SB3's meaning, counted in calls instead of env steps).
    """

    def __init__(self, spec: dict[str, Any], arrays: dict[str, Array], seed: int | None = None, sde_sample_freq: int = -1):
        validate_spec(spec, arrays)
        self.spec = spec
        self.deterministic: bool = bool(spec["deterministic"])
        self._parts = [_ObservationPart(part, arrays) for part in spec["observation"]]
        self._dict_obs = self._parts[0].key is not None
        self._layers = [_layer(arrays, layer) for layer in spec["layers"]]
        self._rng = np.random.default_rng(seed)
        self._noise = spec.get("noise")
        self._sde_sample_freq = int(sde_sample_freq)
        self._calls = 0
        self._head = self._build_head(spec["head"], arrays)
        self._to_env = self._build_action(spec["action"], arrays)
        self._held: Array | None = None
        self._sde_std = _f32(arrays, spec["head"]["sde_std"]) if spec["head"].get("sde_std") else None
        if self._noise is not None and self._noise.get("held"):
            self.reset_noise()
        # one observation of a deterministic Box-observation policy: preallocated buffers (sbx_fast.deploy.fast_path)
        self._fast = build_fast_path(spec, arrays)
        self._fast_shape = self._parts[0].shape

    @classmethod
    def load(cls, path: str | pathlib.Path, seed: int | None = None, sde_sample_freq: int = -1) -> NumpyPolicy:
        """Read a policy file (``allow_pickle=False``: nothing in it runs code).

        :param path: the ``.npz`` written by ``model.export(path, format="numpy")``.
        :param seed: seed of a stochastic policy's noise.
        :param sde_sample_freq: see the class.
        :return: the policy.
        """
        spec, arrays = read_policy_file(path)
        return cls(spec, arrays, seed=seed, sde_sample_freq=sde_sample_freq)

    # -- the program --------------------------------------------------------------------------------
    def _build_head(self, head: dict[str, Any], arrays: dict[str, Array]) -> Callable[[Array, Array | None], Array]:
        kind = head["kind"]
        mean = _dense(arrays, head["mean"])
        clip_mean = head.get("clip_mean")
        log_std = head.get("log_std")
        state_log_std = _dense(arrays, log_std) if isinstance(log_std, dict) and "weight" in log_std else None
        param_log_std = _f32(arrays, log_std["param"]) if isinstance(log_std, dict) and "param" in log_std else None
        splits = np.cumsum(head.get("nvec", []))[:-1]

        def gaussian_noise(latent: Array, out: Array, noise: Array) -> Array:
            if head.get("sde_std"):
                return latent @ noise  # noise: gSDE's exploration matrix (sigma * N(0, 1))
            if state_log_std is not None:
                std = np.exp(_clip(state_log_std(latent), _LOG_STD_MIN, _LOG_STD_MAX))
            else:
                std = np.exp(param_log_std)
            return std * noise.reshape(out.shape)

        def run(latent: Array, noise: Array | None) -> Array:
            out = mean(latent)
            if kind in ("squashed_gaussian", "gaussian", "tanh"):
                if clip_mean is not None:
                    _clip(out, -clip_mean, clip_mean)
                if noise is not None:
                    out += gaussian_noise(latent, out, noise)
                return out if kind == "gaussian" else np.tanh(out, out=out)
            if noise is not None:
                out += noise.reshape(out.shape)  # Gumbel (categorical) or logistic (Bernoulli) noise
            if kind == "categorical":
                return np.argmax(out, axis=-1)
            if kind == "multi_categorical":
                return np.stack([np.argmax(part, axis=-1) for part in np.split(out, splits, axis=-1)], axis=-1)
            return out > 0  # Bernoulli: the probability above 1/2, or a sample through logistic noise

        return run

    def _build_action(self, action: dict[str, Any], arrays: dict[str, Array]) -> Callable[[Array], Array]:
        dtype = np.dtype(action.get("dtype", "float32" if action["space"] == "box" else "int64"))
        shape = tuple(action.get("shape", ()))
        if action["space"] != "box":
            start = int(action.get("start", 0))

            def index_action(a: Array) -> Array:
                a = a.astype(dtype).reshape((a.shape[0], *shape))
                return a + dtype.type(start) if start else a

            return index_action
        low, high = _f32(arrays, action["low"]).reshape(-1), _f32(arrays, action["high"]).reshape(-1)
        half_span = 0.5 * (high - low)
        center = low + half_span
        rescale, clip = bool(action.get("rescale")), bool(action.get("clip"))

        def box_action(a: Array) -> Array:
            if rescale:
                a *= half_span  # low + (a + 1) (high - low) / 2
                a += center
            if clip:
                _clip(a, low, high)
            return a.reshape((a.shape[0], *shape)).astype(dtype, copy=False)

        return box_action

    # -- acting -------------------------------------------------------------------------------------
    def _features(self, observation: Any) -> tuple[Array, int, bool]:
        if not self._dict_obs:
            arr, batch, batched = self._parts[0].batch_size(observation)
            return self._parts[0].features(arr, batch), batch, batched
        if not isinstance(observation, dict):
            raise ValueError(
                f"This policy takes a dict observation with keys {[p.key for p in self._parts]}, "
                f"got {type(observation).__name__}"
            )
        missing = [p.key for p in self._parts if p.key not in observation]
        if missing:
            raise ValueError(f"The observation is missing the keys {missing}")
        checked = [part.batch_size(observation[part.key]) for part in self._parts]
        batches = {(batch, batched) for _, batch, batched in checked}
        if len(batches) != 1:
            raise ValueError("The dict observation mixes batch sizes, or batched and unbatched entries")
        batch, batched = batches.pop()
        features = [part.features(arr, batch) for part, (arr, _, _) in zip(self._parts, checked, strict=True)]
        return np.concatenate(features, axis=1), batch, batched

    def _draw_noise(self, batch: int) -> Array | None:
        spec = self._noise
        if spec is None:
            return None
        if spec.get("held"):
            if self._sde_sample_freq > 0 and self._calls > 0 and self._calls % self._sde_sample_freq == 0:
                self.reset_noise()
            return self._held
        return draw_noise(self._rng, spec, batch)

    def reset_noise(self) -> None:
        """gSDE (stochastic policies): draw a new exploration matrix (SB3's ``policy.reset_noise()``)."""
        if self._noise is not None and self._noise.get("held"):
            self._held = self._sde_std * draw_noise(self._rng, self._noise, 0)

    def __call__(self, observation: Any, noise: Array | None = None) -> Array:
        """The action for one observation (or a batch of them).

        :param observation: the env's raw observation (a dict for Dict spaces), or a batch with a leading axis.
        :param noise: stochastic policies only: the standard noise to use instead of drawing it (shape
            ``(batch, *spec["noise"]["shape"])``, or gSDE's ``spec["noise"]["shape"]``: a standard normal matrix).
        :return: the action in the env's action space (with the batch axis if the observation had one).
        """
        if noise is None and self._fast is not None:
            shape = observation.shape if type(observation) is np.ndarray else np.shape(observation)
            if shape == self._fast_shape:
                return self._fast(observation)
        x, batch, batched = self._features(observation)
        for layer in self._layers:
            x = layer(x)
        if noise is not None:
            if self.deterministic:
                raise ValueError("noise= is for stochastic policies; export with deterministic=False to sample")
            noise = np.asarray(noise, dtype=np.float32)
            if self._noise.get("held"):
                noise = self._sde_std * noise
        else:
            noise = self._draw_noise(batch)
        self._calls += 1
        actions = self._to_env(self._head(x, noise))
        return actions if batched else actions[0]

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Array, Any]:
        """SB3's ``predict`` signature over :meth:`__call__`, for code written against a model.

        :param observation: the observation.
        :param state: returned as is (MLP policies have none).
        :param episode_start: unused.
        :param deterministic: must match how the policy was exported (it is part of the file).
        :return: (action, state).
        """
        if bool(deterministic) != self.deterministic:
            kind = "deterministic" if self.deterministic else "stochastic"
            raise ValueError(f"This policy was exported {kind}; export it again with deterministic={bool(deterministic)}")
        return self(observation), state

    def __repr__(self) -> str:
        kind = "deterministic" if self.deterministic else "stochastic"
        head = self.spec["head"]["kind"]
        return f"NumpyPolicy({self.spec.get('algorithm')}, {kind}, {len(self._layers)} layers, head={head})"
