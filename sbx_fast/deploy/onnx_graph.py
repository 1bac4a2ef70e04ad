"""The exported policy (:mod:`sbx_fast.deploy.policy_file`'s description and arrays) as an ONNX graph.

Needs the ``onnx`` package (the ``export`` extra: ``pip install "sbx_fast[export]"``); checking the file needs
onnxruntime too. Nothing here imports JAX: a ``.npz`` policy can be turned into ONNX on any machine with numpy and
onnx (:func:`write_onnx_file`).

The graph's inputs: ``obs`` (float32 ``(batch, *shape)`` for a Box, int64 ``(batch,)`` for Discrete, int64
``(batch, *shape)`` for MultiDiscrete / MultiBinary), or one input per key of a Dict observation, named by the key;
a stochastic policy has one more, ``noise``, the standard noise its head reads: ``(batch, *noise_shape)``, or for
gSDE the standard normal exploration matrix ``noise_shape`` itself (multiplied by the policy's sigma inside the
graph; keep it between resamples). Its output, ``action``, is the env's action (float32 Box, int64 indices).
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import numpy as np

__all__ = ["INPUT_DTYPES", "OPSET", "SPEC_METADATA", "onnx_model", "write_onnx_file"]

OPSET = 20  # Gelu (tanh approximation) is in opset 20; onnxruntime >= 1.17 runs it
IR_VERSION = 9  # readable by onnxruntime >= 1.15

SPEC_METADATA = "sbx_fast.policy"  # the model's metadata entry holding the policy's description (JSON)
INPUT_DTYPES = {"box": np.float32, "discrete": np.int64, "multi_discrete": np.int64, "multi_binary": np.int64}


def _onnx() -> Any:
    try:
        import onnx
    except ImportError as e:
        raise ImportError(
            'format="onnx" needs the onnx package: pip install "sbx_fast[export]" (onnx and onnxruntime), '
            'or export with format="numpy" (the runtime needs numpy only)'
        ) from e
    return onnx


class _Graph:
    """Nodes and initializers under fresh names."""

    def __init__(self, onnx: Any, arrays: dict[str, np.ndarray]) -> None:
        self.onnx, self.helper = onnx, onnx.helper
        self.arrays = arrays
        self.nodes: list[Any] = []
        self.initializers: dict[str, Any] = {}
        self._count = 0

    def const(self, value: Any, dtype: Any = np.float32) -> str:
        name = f"c{len(self.initializers)}"
        self.initializers[name] = self.onnx.numpy_helper.from_array(np.asarray(value, dtype=dtype), name)
        return name

    def array(self, name: str, dtype: Any = np.float32) -> str:
        """An array of the policy file as an initializer (once)."""
        if name not in self.initializers:
            self.initializers[name] = self.onnx.numpy_helper.from_array(np.asarray(self.arrays[name], dtype=dtype), name)
        return name

    def op(self, op_type: str, *inputs: str, **attrs: Any) -> str:
        return self.ops(op_type, 1, *inputs, **attrs)[0]

    def ops(self, op_type: str, n_outputs: int, *inputs: str, **attrs: Any) -> list[str]:
        """A node with ``n_outputs`` outputs; their names."""
        self._count += 1
        outs = [f"{op_type.lower()}{self._count}_{i}" for i in range(n_outputs)]
        self.nodes.append(self.helper.make_node(op_type, list(inputs), outs, **attrs))
        return outs

    def dense(self, x: str, layer: dict[str, Any]) -> str:
        return self.op("Gemm", x, self.array(layer["weight"]), self.array(layer["bias"]))


def _activation(g: _Graph, x: str, fn: str) -> str:
    simple = {"relu": "Relu", "tanh": "Tanh", "sigmoid": "Sigmoid", "softplus": "Softplus", "selu": "Selu", "mish": "Mish"}
    if fn in simple:
        return g.op(simple[fn], x)
    if fn in ("elu", "celu"):
        return g.op("Elu", x, alpha=1.0)
    if fn == "gelu":
        return g.op("Gelu", x, approximate="tanh")
    if fn == "leaky_relu":
        return g.op("LeakyRelu", x, alpha=0.01)
    if fn == "silu":
        return g.op("Mul", x, g.op("Sigmoid", x))
    return x  # identity


def _observation_part(g: _Graph, x: str, part: dict[str, Any]) -> str:
    space = part["space"]
    if space == "discrete":
        index = g.op("Sub", x, g.const(part.get("start", 0), np.int64)) if part.get("start", 0) else x
        return g.op("OneHot", index, g.const([part["n"]], np.int64), g.const([0.0, 1.0]), axis=-1)
    if space == "multi_discrete":
        flat = g.op("Flatten", x, axis=1)
        columns = [
            g.op("OneHot", g.op("Gather", flat, g.const(i, np.int64), axis=1), g.const([n], np.int64), g.const([0.0, 1.0]))
            for i, n in enumerate(part["nvec"])
        ]
        return columns[0] if len(columns) == 1 else g.op("Concat", *columns, axis=1)
    if space == "multi_binary":
        return g.op("Flatten", g.op("Cast", x, to=g.onnx.TensorProto.FLOAT), axis=1)
    norm = part.get("normalize")
    if norm is not None:  # in float64, as VecNormalize
        z = g.op("Cast", x, to=g.onnx.TensorProto.DOUBLE)
        z = g.op("Div", g.op("Sub", z, g.array(norm["mean"], np.float64)), g.array(norm["std"], np.float64))
        z = g.op("Clip", z, g.const(-norm["clip"], np.float64), g.const(norm["clip"], np.float64))
        x = g.op("Cast", z, to=g.onnx.TensorProto.FLOAT)
    if part.get("scale") is not None:
        x = g.op("Mul", x, g.const(part["scale"]))
    return g.op("Flatten", x, axis=1)


def _head(g: _Graph, latent: str, head: dict[str, Any], noise: str | None) -> str:
    out = g.dense(latent, head["mean"])
    kind = head["kind"]
    if kind in ("squashed_gaussian", "gaussian", "tanh"):
        if head.get("clip_mean") is not None:
            out = g.op("Clip", out, g.const(-head["clip_mean"]), g.const(head["clip_mean"]))
        if noise is not None:
            if head.get("sde_std"):
                eps = g.op("MatMul", latent, g.op("Mul", g.array(head["sde_std"]), noise))
            elif "weight" in head["log_std"]:
                log_std = g.op("Clip", g.dense(latent, head["log_std"]), g.const(-20.0), g.const(2.0))
                eps = g.op("Mul", g.op("Exp", log_std), noise)
            else:
                eps = g.op("Mul", g.op("Exp", g.array(head["log_std"]["param"])), noise)
            out = g.op("Add", out, eps)
        return out if kind == "gaussian" else g.op("Tanh", out)
    if noise is not None:
        out = g.op("Add", out, noise)
    if kind == "categorical":
        return g.op("ArgMax", out, axis=1, keepdims=0)
    if kind == "multi_categorical":
        names = g.ops("Split", len(head["nvec"]), out, g.const(head["nvec"], np.int64), axis=1)
        return g.op("Concat", *[g.op("ArgMax", p, axis=1, keepdims=1) for p in names], axis=1)
    return g.op("Greater", out, g.const(0.0))


def _action(g: _Graph, a: str, action: dict[str, Any]) -> str:
    shape = [int(n) for n in action.get("shape", [])]
    if action["space"] == "box":
        if action.get("rescale"):
            low, high = np.asarray(g.arrays[action["low"]], np.float32), np.asarray(g.arrays[action["high"]], np.float32)
            half_span = 0.5 * (high - low)
            a = g.op("Add", g.op("Mul", a, g.const(half_span.reshape(-1))), g.const((low + half_span).reshape(-1)))
        if action.get("clip"):
            low = np.asarray(g.arrays[action["low"]], np.float32).reshape(-1)
            a = g.op("Min", g.op("Max", a, g.const(low)), g.const(np.asarray(g.arrays[action["high"]]).reshape(-1)))
    elif action.get("start"):
        a = g.op("Add", a, g.const(action["start"], np.int64))
    if len(shape) > 1:
        a = g.op("Reshape", a, g.const([-1, *shape], np.int64))
    dtype = np.dtype(action.get("dtype", "float32" if action["space"] == "box" else "int64"))
    return g.op("Cast", a, to=g.helper.np_dtype_to_tensor_dtype(dtype))


def onnx_model(spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> Any:
    """The ONNX model (an ``onnx.ModelProto``) of a policy description.

    :param spec: the description (see :mod:`sbx_fast.deploy.policy_file`).
    :param arrays: its arrays.
    :return: the model, checked by ``onnx.checker``.
    """
    onnx = _onnx()
    helper = onnx.helper
    g = _Graph(onnx, arrays)
    inputs, features = [], []
    for part in spec["observation"]:
        name = part["key"] if part["key"] is not None else "obs"
        dtype = helper.np_dtype_to_tensor_dtype(np.dtype(INPUT_DTYPES[part["space"]]))
        inputs.append(helper.make_tensor_value_info(name, dtype, ["batch", *part.get("shape", [])]))
        features.append(_observation_part(g, name, part))
    x = features[0] if len(features) == 1 else g.op("Concat", *features, axis=1)
    for layer in spec["layers"]:
        if layer["op"] == "dense":
            x = g.dense(x, layer)
        elif layer["op"] == "affine":
            x = g.op("Add", g.op("Mul", x, g.array(layer["scale"])), g.array(layer["shift"]))
        else:
            x = _activation(g, x, layer["fn"])
    noise = spec.get("noise")
    if noise is not None:
        shape = list(noise["shape"]) if noise.get("held") else ["batch", *noise["shape"]]
        inputs.append(helper.make_tensor_value_info("noise", onnx.TensorProto.FLOAT, shape))
    action = _action(g, _head(g, x, spec["head"], None if noise is None else "noise"), spec["action"])
    g.nodes.append(helper.make_node("Identity", [action], ["action"]))
    out_dtype = helper.np_dtype_to_tensor_dtype(np.dtype(spec["action"].get("dtype", "float32")))
    output = helper.make_tensor_value_info("action", out_dtype, ["batch", *spec["action"].get("shape", [])])
    graph = helper.make_graph(g.nodes, f"{spec['algorithm']}_policy", inputs, [output], list(g.initializers.values()))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="sbx_fast")
    model.ir_version = IR_VERSION
    helper.set_model_props(model, {SPEC_METADATA: json.dumps(spec, sort_keys=True)})
    onnx.checker.check_model(model, full_check=True)
    return model


def write_onnx_file(path: str | pathlib.Path, spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> pathlib.Path:
    """Write the ONNX model of a policy description (atomically).

    :param path: the ``.onnx`` file.
    :param spec: the description.
    :param arrays: its arrays.
    :return: the path.
    """
    onnx = _onnx()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    onnx.save(onnx_model(spec, arrays), str(tmp))
    tmp.replace(path)
    return path
