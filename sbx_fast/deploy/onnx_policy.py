"""An exported ONNX policy run with onnxruntime, called like :class:`sbx_fast.deploy.NumpyPolicy`.

Needs onnxruntime (the ``export`` extra). The policy's description travels in the ONNX file's metadata
(``sbx_fast.policy``), so the wrapper knows the inputs, the noise of a stochastic policy and the action's shape.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import numpy as np

from sbx_fast.deploy.onnx_graph import INPUT_DTYPES, SPEC_METADATA
from sbx_fast.deploy.runtime import NumpyPolicy, draw_noise

__all__ = ["OnnxPolicy", "check_onnx_file"]


class OnnxPolicy:
    """An ONNX file written by ``model.export(path, format="onnx")``, run with onnxruntime on the CPU.

    :param path: the ``.onnx`` file.
    :param threads: onnxruntime's intra- and inter-op threads (1: no thread pool, the lowest latency per call).
    :param seed: seed of the noise of a stochastic policy.
    :param sde_sample_freq: gSDE: a new exploration matrix every this many calls (-1: only at :meth:`reset_noise`).
    """

    def __init__(
        self,
        path: str | pathlib.Path,
        threads: int = 1,
        seed: int | None = None,
        sde_sample_freq: int = -1,
        _runtime: Any = None,
    ) -> None:
        if _runtime is None:
            try:
                import onnxruntime as _runtime
            except ImportError as e:
                raise ImportError('OnnxPolicy needs onnxruntime: pip install "sbx_fast[export]"') from e
        options = _runtime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = threads
        options.execution_mode = _runtime.ExecutionMode.ORT_SEQUENTIAL
        self.session = _runtime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        if SPEC_METADATA not in meta:
            raise ValueError(f"{path} has no {SPEC_METADATA!r} metadata: it was not written by model.export()")
        self.spec: dict[str, Any] = json.loads(meta[SPEC_METADATA])
        self.deterministic = bool(self.spec["deterministic"])
        self._parts = self.spec["observation"]
        self._noise = self.spec.get("noise")
        self._rng = np.random.default_rng(seed)
        self._sde_sample_freq = int(sde_sample_freq)
        self._calls = 0
        self._held: np.ndarray | None = None
        self._output = ["action"]
        self.reset_noise()

    def reset_noise(self) -> None:
        """gSDE (stochastic policies): draw a new standard normal exploration matrix."""
        if self._noise is not None and self._noise.get("held"):
            self._held = draw_noise(self._rng, self._noise, 0)

    def _feeds(self, observation: Any) -> tuple[dict[str, np.ndarray], int, bool]:
        feeds: dict[str, np.ndarray] = {}
        batch, batched = 1, False
        for part in self._parts:
            key = part["key"]
            if key is not None and not isinstance(observation, dict):
                raise ValueError(f"This policy takes a dict observation with keys {[p['key'] for p in self._parts]}")
            value = np.asarray(observation if key is None else observation[key], dtype=INPUT_DTYPES[part["space"]])
            shape = tuple(part.get("shape", ()))
            if value.shape == shape:
                value = value[None]
            elif not (value.ndim == len(shape) + 1 and value.shape[1:] == shape):
                raise ValueError(f"Unexpected observation shape {value.shape}: this policy takes {shape} or (batch, *{shape})")
            else:
                batched = True
            feeds["obs" if key is None else key] = value
            batch = value.shape[0]
        return feeds, batch, batched

    def __call__(self, observation: Any, noise: np.ndarray | None = None) -> np.ndarray:
        """The action for one observation (or a batch).

        :param observation: the env's raw observation (a dict for Dict spaces), or a batch with a leading axis.
        :param noise: stochastic policies: the standard noise to use (see :mod:`sbx_fast.deploy.onnx_graph`).
        :return: the action (with the batch axis if the observation had one).
        """
        feeds, batch, batched = self._feeds(observation)
        if self._noise is not None:
            if noise is None:
                held = self._noise.get("held")
                if held and self._sde_sample_freq > 0 and self._calls > 0 and self._calls % self._sde_sample_freq == 0:
                    self.reset_noise()
                noise = self._held if held else draw_noise(self._rng, self._noise, batch)
            feeds["noise"] = np.asarray(noise, dtype=np.float32)
        elif noise is not None:
            raise ValueError("noise= is for stochastic policies; export with deterministic=False to sample")
        self._calls += 1
        action = self.session.run(self._output, feeds)[0]
        return action if batched else action[0]


def check_onnx_file(
    path: str | pathlib.Path, spec: dict[str, Any], arrays: dict[str, np.ndarray], observations: Any, atol: float = 1e-4
) -> bool:
    """Run the file with onnxruntime on ``observations`` and compare with the numpy runtime (same noise).

    :param path: the ``.onnx`` file.
    :param spec: its description.
    :param arrays: its arrays.
    :param observations: a batch of raw observations (a dict of batches for Dict spaces).
    :param atol: the largest difference allowed (Box actions; discrete ones must be equal).
    :return: False when onnxruntime is not installed (nothing checked), True when the two agree.
    """
    try:
        import onnxruntime
    except ImportError:
        return False
    reference = NumpyPolicy(spec, arrays, seed=0)
    session = OnnxPolicy(path, threads=1, seed=0, _runtime=onnxruntime)
    noise = None
    if spec.get("noise") is not None:
        first = next(iter(observations.values())) if isinstance(observations, dict) else observations
        held = spec["noise"].get("held")
        shape = spec["noise"]["shape"] if held else [len(first), *spec["noise"]["shape"]]
        noise = np.random.default_rng(0).standard_normal(shape).astype(np.float32)
    expected, got = reference(observations, noise=noise), session(observations, noise=noise)
    if expected.shape != got.shape or not np.allclose(expected, got, rtol=0.0, atol=atol):
        raise RuntimeError(
            f"The ONNX file {path} and the numpy runtime disagree (largest difference "
            f"{np.max(np.abs(expected.astype(np.float64) - got)) if expected.shape == got.shape else 'shape'}): "
            "please report this with the model's policy_kwargs"
        )
    return True
