"""sbx_fast.deploy: the numpy runtime runs with JAX, flax and optax hidden; its activations and the ONNX graph's
agree with flax's; a policy written by hand in the file format runs the same in numpy and in onnxruntime."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sbx_fast.deploy import NumpyPolicy, PolicyFileError
from sbx_fast.deploy.activations import NUMPY_ACTIVATIONS
from sbx_fast.deploy.policy_file import ACTIVATIONS, FORMAT, VERSION, read_policy_file, write_policy_file

# A meta-path finder that makes JAX, flax and optax unimportable, as on a robot without them.
_HIDE = """
import importlib.abc, sys
class _Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("jax", "jaxlib", "flax", "optax"):
            raise ModuleNotFoundError(f"No module named {name!r} (hidden by the test)")
        return None
sys.meta_path.insert(0, _Hide())
"""


def _run_hidden(code: str) -> subprocess.CompletedProcess:
    script = _HIDE + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)


def test_hiding_works():
    result = _run_hidden("import jax\n")
    assert result.returncode != 0 and "hidden by the test" in result.stderr


def test_runtime_runs_with_jax_flax_and_optax_hidden(tmp_path):
    from sbx_fast import SAC

    model = SAC("MlpPolicy", "Pendulum-v1", learning_starts=10, batch_size=32, buffer_size=1000, seed=0,
                policy_kwargs=dict(net_arch=[32, 32]))  # fmt: skip
    path = model.export(tmp_path / "policy", format="numpy")
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 3)).astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    expected = model.predict(obs, deterministic=True)[0]
    code = f"""
        import sys
        import numpy as np
        from sbx_fast.deploy import NumpyPolicy, load_policy
        from sbx_fast.deploy.control_loop import ControlLoop
        policy = NumpyPolicy.load({str(path)!r})
        actions = policy(np.load({str(tmp_path / "obs.npy")!r}))
        np.save({str(tmp_path / "actions.npy")!r}, actions)
        assert load_policy({str(path)!r}) is not None
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("jax", "jaxlib", "flax", "optax"))
        print("loaded:", loaded)
    """
    result = _run_hidden(code)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "loaded: []" in result.stdout
    np.testing.assert_allclose(np.load(tmp_path / "actions.npy"), expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", ACTIVATIONS)
def test_numpy_activations_equal_flax(name):
    from sbx_fast.nets.policies import resolve_activation

    x = np.linspace(-12.0, 12.0, 2001, dtype=np.float32)
    expected = np.asarray(resolve_activation(name)(x))
    np.testing.assert_allclose(NUMPY_ACTIVATIONS[name](x.copy()), expected, rtol=1e-6, atol=1e-6)


def _hand_spec(activation: str, rng: np.random.Generator) -> tuple[dict, dict]:
    """obs (4,) -> dense 8 -> activation -> affine -> tanh head -> Box [-1, 3] x [0, 2]."""
    arrays = {
        "w0": rng.normal(0, 1, (4, 8)).astype(np.float32),
        "b0": rng.normal(0, 1, 8).astype(np.float32),
        "s": rng.uniform(0.5, 2, 8).astype(np.float32),
        "t": rng.normal(0, 1, 8).astype(np.float32),
        "wm": rng.normal(0, 1, (8, 2)).astype(np.float32),
        "bm": rng.normal(0, 1, 2).astype(np.float32),
        "low": np.array([-1.0, 0.0], np.float32),
        "high": np.array([3.0, 2.0], np.float32),
    }
    spec = {
        "format": FORMAT,
        "version": VERSION,
        "algorithm": "hand",
        "deterministic": True,
        "observation": [{"key": None, "space": "box", "shape": [4], "normalize": None, "scale": None}],
        "layers": [
            {"op": "dense", "weight": "w0", "bias": "b0"},
            {"op": "activation", "fn": activation},
            {"op": "affine", "scale": "s", "shift": "t"},
        ],
        "head": {"kind": "tanh", "mean": {"weight": "wm", "bias": "bm"}, "clip_mean": None},
        "action": {"space": "box", "shape": [2], "low": "low", "high": "high", "rescale": True, "clip": True},
        "noise": None,
    }
    return spec, arrays


def _reference(spec: dict, arrays: dict, obs: np.ndarray) -> np.ndarray:
    from sbx_fast.nets.policies import resolve_activation

    h = np.asarray(resolve_activation(spec["layers"][1]["fn"])(obs @ arrays["w0"] + arrays["b0"]))
    a = np.tanh((h * arrays["s"] + arrays["t"]) @ arrays["wm"] + arrays["bm"])
    return arrays["low"] + 0.5 * (a + 1.0) * (arrays["high"] - arrays["low"])


@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_hand_written_policy_in_numpy_and_onnx(activation, tmp_path):
    rng = np.random.default_rng(0)
    spec, arrays = _hand_spec(activation, rng)
    obs = rng.normal(0, 2, (64, 4)).astype(np.float32)
    path = write_policy_file(tmp_path / "hand", spec, arrays)
    np.testing.assert_allclose(NumpyPolicy.load(path)(obs), _reference(spec, arrays, obs), rtol=0, atol=1e-5)
    pytest.importorskip("onnxruntime")
    from sbx_fast.deploy.onnx_graph import write_onnx_file
    from sbx_fast.deploy.onnx_policy import OnnxPolicy

    onnx_path = write_onnx_file(tmp_path / "hand.onnx", spec, arrays)
    np.testing.assert_allclose(OnnxPolicy(onnx_path)(obs), _reference(spec, arrays, obs), rtol=0, atol=1e-5)


def test_policy_file_round_trip_and_validation(tmp_path):
    spec, arrays = _hand_spec("relu", np.random.default_rng(1))
    path = write_policy_file(tmp_path / "p", spec, arrays)
    assert path.suffix == ".npz"
    read_spec, read_arrays = read_policy_file(path)
    assert read_spec == json.loads(json.dumps(spec)) and sorted(read_arrays) == sorted(arrays)
    broken = dict(spec, layers=[{"op": "conv"}])
    with pytest.raises(PolicyFileError, match="op 'conv' unknown"):
        write_policy_file(tmp_path / "b", broken, arrays)
    with pytest.raises(PolicyFileError, match="missing from the policy file"):
        write_policy_file(tmp_path / "b", spec, {k: v for k, v in arrays.items() if k != "w0"})
    with pytest.raises(PolicyFileError, match="activation 'swishy' unknown"):
        write_policy_file(tmp_path / "b", dict(spec, layers=[{"op": "activation", "fn": "swishy"}]), arrays)


def test_gsde_matrix_resampled_every_sde_sample_freq_calls(tmp_path):
    from sbx_fast import SAC

    model = SAC("MlpPolicy", "Pendulum-v1", use_sde=True, learning_starts=10, batch_size=32, buffer_size=1000, seed=0,
                policy_kwargs=dict(net_arch=[32, 32], log_std_init=-1.0))  # fmt: skip
    path = model.export(tmp_path / "g", format="numpy", deterministic=False)
    obs = np.zeros(3, np.float32)
    a = [NumpyPolicy.load(path, seed=3, sde_sample_freq=2)(obs) for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])  # the same seed, the same first matrix
    policy = NumpyPolicy.load(path, seed=3, sde_sample_freq=2)
    actions = [policy(obs) for _ in range(5)]
    np.testing.assert_array_equal(actions[0], actions[1])
    assert not np.allclose(actions[1], actions[2])
    np.testing.assert_array_equal(actions[2], actions[3])


def test_command_line_info_latency_and_to_onnx(tmp_path, capsys):
    from sbx_fast.deploy.__main__ import main

    spec, arrays = _hand_spec("tanh", np.random.default_rng(2))
    path = write_policy_file(tmp_path / "p", spec, arrays)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "hand policy, deterministic" in out and "dense 4 -> 8" in out and "action: box (2,)" in out
    assert main(["latency", str(path), "--calls", "50"]) == 0
    assert "50 calls: p50" in capsys.readouterr().out
    pytest.importorskip("onnxruntime")
    from sbx_fast.deploy.onnx_policy import OnnxPolicy

    assert main(["to-onnx", str(path)]) == 0
    obs = np.random.default_rng(3).normal(size=(16, 4)).astype(np.float32)
    np.testing.assert_allclose(OnnxPolicy(tmp_path / "p.onnx")(obs), NumpyPolicy.load(path)(obs), rtol=0, atol=1e-5)
