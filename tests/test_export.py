"""model.export(): the exported policy (numpy runtime and ONNX through onnxruntime) gives predict()'s actions.

Every algorithm, with tiny networks and no training (parameters perturbed where their initial values would hide a
mistake: CrossQ's BatchRenorm statistics, VecNormalize's statistics, PPO's action scale): on 1000 raw observations the
exported actions equal ``predict(deterministic=True)`` (on the VecNormalize-normalized observations) within 1e-5.
Sampling policies are checked against the same formula from the model's own networks with the same noise.
"""

from __future__ import annotations

import gymnasium as gym
import jax
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import A2C, DDPG, DQN, PPO, SAC, TD3, TQC, CrossQ, DroQ
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.export_nets import activation_name
from sbx_fast.common.vec_env import DummyVecEnv, VecNormalize
from sbx_fast.deploy import NumpyPolicy, PolicyFileError, load_policy

N_OBS = 1000


class SpacesEnv(gym.Env):
    """Observations drawn from ``observation_space``; any action space."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


IMAGE = spaces.Box(0, 255, (6, 6, 1), np.uint8)  # an image space: the policies divide it by 255


class DictEnv(SpacesEnv):
    """Every observation kind in one Dict, and an asymmetric Box action (the rescaling shows)."""

    OBSERVATIONS = spaces.Dict(
        {
            "pos": spaces.Box(-2.0, 2.0, (3,), np.float32),
            "mode": spaces.Discrete(3),
            "flags": spaces.MultiBinary(2),
            "grid": spaces.MultiDiscrete([2, 3]),
        }
    )
    ACTIONS = spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([2.0, 5.0], np.float32))

    def __init__(self, action_space: spaces.Space | None = None) -> None:
        super().__init__(self.OBSERVATIONS, self.ACTIONS if action_space is None else action_space)


def _scale_params(model, name: str, factor: float) -> None:
    """Multiply the parameters under submodule ``name`` by ``factor`` (for outputs beyond the action bounds)."""
    params = model.get_parameters()

    def visit(tree, inside):
        for key, value in tree.items():
            if isinstance(value, dict):
                visit(value, inside or key == name)
            elif inside:
                tree[key] = value * factor

    visit(params, False)
    model.set_parameters(params)


def _randomize_batch_stats(model, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    stats = jax.tree_util.tree_map(np.asarray, model.state.actor_batch_stats)
    for layer in stats.values():
        layer["mean"] = rng.normal(0.0, 0.5, layer["mean"].shape).astype(np.float32)
        layer["var"] = rng.uniform(0.2, 3.0, layer["var"].shape).astype(np.float32)
    model.state = model.state.replace(actor_batch_stats=jax.tree_util.tree_map(jax.numpy.asarray, stats))


def _vec_normalize(env_fn, seed: int = 0, **kwargs) -> VecNormalize:
    venv = VecNormalize(DummyVecEnv([env_fn]), **kwargs)
    rng = np.random.default_rng(seed)
    rms = venv.obs_rms
    for r in rms.values() if isinstance(rms, dict) else [rms]:
        r.mean = rng.normal(0.0, 1.0, r.mean.shape)
        r.var = rng.uniform(0.05, 4.0, r.var.shape)
    return venv


# The settings of other test files (conftest's TINY_KWARGS, test_ppo's, test_a2c's, test_dqn's): the session's
# compilation cache then shares their programs.
OFF = dict(learning_starts=10, batch_size=32, buffer_size=1000, policy_kwargs=dict(net_arch=[32, 32]))
PPO_KW = dict(n_steps=16, batch_size=16, n_epochs=2, policy_kwargs=dict(net_arch=[16]))


def _make(name: str):
    if name == "sac":
        return SAC("MlpPolicy", "Pendulum-v1", seed=0, **OFF)
    if name == "sac_gsde":
        return SAC(
            "MlpPolicy",
            "Pendulum-v1",
            use_sde=True,
            seed=1,
            **dict(OFF, policy_kwargs=dict(net_arch=[32, 32], log_std_init=-1.0)),
        )
    if name == "tqc":
        return TQC("MlpPolicy", "Pendulum-v1", seed=2, **OFF)
    if name == "droq":
        return DroQ("MlpPolicy", "Pendulum-v1", seed=3, **OFF)
    if name in ("crossq", "crossq_gsde"):
        model = CrossQ("MlpPolicy", "Pendulum-v1", use_sde=name.endswith("gsde"), seed=4, **OFF)
        _randomize_batch_stats(model)
        return model
    if name == "td3":
        return TD3("MlpPolicy", "Pendulum-v1", seed=5, **OFF)
    if name == "ddpg":
        return DDPG("MlpPolicy", "Pendulum-v1", seed=6, **OFF)
    if name == "dqn":
        kwargs = dict(learning_starts=10, batch_size=16, buffer_size=1000, train_freq=4, policy_kwargs=dict(net_arch=[32, 32]))
        return DQN("MlpPolicy", "CartPole-v1", seed=7, **kwargs)
    if name == "ppo_box":
        venv = _vec_normalize(lambda: gym.make("Pendulum-v1"), clip_obs=1.5)
        model = PPO("MlpPolicy", venv, seed=8, **PPO_KW)
        _scale_params(model, "action_net", 1000.0)  # actions beyond the bounds: the clip shows
        return model
    if name == "ppo_discrete":
        return PPO("MlpPolicy", "CartPole-v1", seed=9, **PPO_KW)
    if name == "ppo_gsde":
        return PPO("MlpPolicy", "Pendulum-v1", use_sde=True, seed=10, **PPO_KW)
    if name == "a2c":  # image observations (divided by 255), MultiBinary actions (Bernoulli head)
        env = SpacesEnv(IMAGE, spaces.MultiBinary(3))
        return A2C("MlpPolicy", env, n_steps=8, policy_kwargs=dict(net_arch=[16], activation_fn="relu"), seed=11)
    if name == "ppo_multidiscrete":  # Dict observations, MultiDiscrete actions
        env = DictEnv(spaces.MultiDiscrete([3, 4]))
        return PPO("MultiInputPolicy", env, seed=13, **dict(PPO_KW, policy_kwargs=dict(net_arch=[16], activation_fn="gelu")))
    if name == "sac_dict":
        venv = _vec_normalize(lambda: DictEnv(), norm_obs_keys=["pos"], clip_obs=2.0)
        return SAC("MultiInputPolicy", venv, seed=12, **dict(OFF, policy_kwargs=dict(net_arch=[32, 32], activation_fn="elu")))
    raise KeyError(name)


CONFIGS = [
    "sac",
    "sac_gsde",
    "tqc",
    "droq",
    "crossq",
    "crossq_gsde",
    "td3",
    "ddpg",
    "dqn",
    "ppo_box",
    "ppo_discrete",
    "ppo_gsde",
    "a2c",
    "ppo_multidiscrete",
    "sac_dict",
]
_MODELS: dict[str, object] = {}


def model_for(name: str):
    if name not in _MODELS:
        _MODELS[name] = _make(name)
    return _MODELS[name]


def raw_observations(model, n: int = N_OBS, seed: int = 0):
    """Raw (unnormalized) observations: uniform over bounded Boxes, wider around VecNormalize's means."""
    venv = model.get_vec_normalize_env()
    space = venv.venv.observation_space if venv is not None else model.observation_space
    space.seed(seed)
    samples = [space.sample() for _ in range(n)]
    if isinstance(space, spaces.Dict):
        return {key: np.stack([s[key] for s in samples]) for key in space.spaces}
    return np.stack(samples)


def expected_actions(model, raw):
    venv = model.get_vec_normalize_env()
    obs = venv.normalize_obs(raw) if venv is not None else raw
    return model.predict(obs, deterministic=True)[0]


def _assert_same(expected: np.ndarray, got: np.ndarray) -> None:
    assert got.shape == expected.shape and got.dtype == expected.dtype
    if np.issubdtype(expected.dtype, np.integer):
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", CONFIGS)
def test_numpy_export_equals_predict(name, tmp_path):
    model = model_for(name)
    raw = raw_observations(model)
    path = model.export(tmp_path / name, format="numpy")
    assert path.suffix == ".npz"
    policy = NumpyPolicy.load(path)
    expected = expected_actions(model, raw)
    _assert_same(expected, policy(raw))
    one = {k: v[0] for k, v in raw.items()} if isinstance(raw, dict) else raw[0]  # one observation: no batch axis
    _assert_same(expected[0], policy(one))
    if name == "ppo_box":  # the perturbed action net drives actions beyond the bounds: clipped, as predict clips
        assert np.mean(np.abs(expected) == 2.0) > 0.1


@pytest.mark.parametrize("name", CONFIGS)
def test_onnx_export_equals_predict(name, tmp_path):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    model = model_for(name)
    raw = raw_observations(model, seed=1)
    path = model.export(tmp_path / name, format="onnx")
    assert path.suffix == ".onnx"
    _assert_same(expected_actions(model, raw), load_policy(str(path))(raw))


# -- sampling ------------------------------------------------------------------------------------------------


def _features(raw):
    return np.asarray(raw, np.float32)


def _sac_sample(model, raw, noise):
    out = model.actor(_features(raw))
    mean, log_std = np.asarray(out[0]), np.asarray(out[1])
    if model.use_sde:  # (mean clipped, log_std parameter, latent): tanh(mean + latent @ (exp(log_std) * eps))
        std = np.broadcast_to(np.exp(log_std), noise.shape)
        return model.policy.unscale_action(np.tanh(mean + np.asarray(out[2]) @ (std * noise)))
    return model.policy.unscale_action(np.tanh(mean + np.exp(log_std) * noise))


@pytest.mark.parametrize("name", ["sac", "sac_gsde", "crossq_gsde", "tqc"])
def test_sampling_policy_of_the_sac_family(name, tmp_path):
    model = model_for(name)
    raw = raw_observations(model, n=200, seed=2)
    policy = NumpyPolicy.load(model.export(tmp_path / name, format="numpy", deterministic=False))
    shape = policy.spec["noise"]["shape"]
    noise = np.random.default_rng(0).standard_normal(shape if model.use_sde else (len(raw), *shape)).astype(np.float32)
    if name == "crossq_gsde":
        ref = NumpyPolicy.load(model.export(tmp_path / "det", format="numpy"))
        assert not np.allclose(policy(raw, noise=noise), ref(raw))
        return  # its actor's eval-mode outputs need the BatchRenorm variables; the parity test covers the mean
    np.testing.assert_allclose(policy(raw, noise=noise), _sac_sample(model, raw, noise), rtol=0, atol=1e-5)
    first, second = policy(raw), policy(raw)
    if model.use_sde:  # the exploration matrix is held between calls, until reset_noise()
        np.testing.assert_array_equal(first, second)
        policy.reset_noise()
        assert not np.allclose(policy(raw), first)
    else:
        assert not np.allclose(first, second)


def test_sampling_ppo_box_is_mean_plus_std_noise_then_clipped(tmp_path):
    model = model_for("ppo_box")
    raw = raw_observations(model, n=300, seed=3)
    policy = NumpyPolicy.load(model.export(tmp_path / "ppo", format="numpy", deterministic=False))
    noise = np.random.default_rng(1).standard_normal((len(raw), 1)).astype(np.float32)
    params = model.state.policy.params
    obs = model.get_vec_normalize_env().normalize_obs(raw)
    out, _ = model._fns.network.apply(params, obs, method=type(model._fns.network).policy)
    expected = np.clip(np.asarray(out) + np.exp(np.asarray(params["params"]["log_std"])) * noise, -2.0, 2.0)
    np.testing.assert_allclose(policy(raw, noise=noise), expected, rtol=0, atol=1e-5)


def test_sampling_discrete_follows_the_softmax(tmp_path):
    model = model_for("ppo_discrete")
    policy = NumpyPolicy.load(model.export(tmp_path / "ppo", format="numpy", deterministic=False), seed=0)
    obs = np.array([0.1, -0.3, 0.05, 0.2], np.float32)
    logits = np.asarray(
        model._fns.network.apply(model.state.policy.params, obs[None], method=type(model._fns.network).policy)[0]
    )[0]
    probs = np.exp(logits - logits.max()) / np.exp(logits - logits.max()).sum()
    draws = policy(np.repeat(obs[None], 20000, axis=0))
    frequencies = np.bincount(draws, minlength=2) / len(draws)
    np.testing.assert_allclose(frequencies, probs, atol=0.015)  # 4 standard errors of 20000 draws


@pytest.mark.parametrize("name", ["sac", "sac_gsde", "ppo_gsde", "ppo_discrete", "a2c", "ppo_multidiscrete", "sac_dict"])
def test_onnx_sampling_equals_numpy_sampling(name, tmp_path):
    pytest.importorskip("onnxruntime")
    model = model_for(name)
    raw = raw_observations(model, n=100, seed=4)
    numpy_policy = NumpyPolicy.load(model.export(tmp_path / name, format="numpy", deterministic=False))
    onnx_policy = load_policy(str(model.export(tmp_path / name, format="onnx", deterministic=False)))
    noise_spec = numpy_policy.spec["noise"]
    shape = noise_spec["shape"] if noise_spec["held"] else (100, *noise_spec["shape"])
    noise = np.random.default_rng(5).standard_normal(shape).astype(np.float32)
    _assert_same(numpy_policy(raw, noise=noise), onnx_policy(raw, noise=noise))


# -- errors --------------------------------------------------------------------------------------------------


def test_export_errors(tmp_path):
    model = model_for("sac")
    with pytest.raises(SbxFastInputError, match="format must be one of"):
        model.export(tmp_path / "p", format="tflite")
    with pytest.raises(SbxFastInputError, match="vec_normalize must be"):
        model.export(tmp_path / "p", format="numpy", vec_normalize=object())
    with pytest.raises(SbxFastInputError, match="deterministic must be True or False"):
        model.export(tmp_path / "p", format="numpy", deterministic="yes")
    for name, words in (("td3", "action_noise"), ("dqn", "epsilon-greedy")):
        with pytest.raises(SbxFastInputError, match=words):
            model_for(name).export(tmp_path / "p", format="numpy", deterministic=False)
    with pytest.raises(SbxFastInputError, match="cannot be exported"):  # a custom activation_fn
        activation_name(lambda x: x * 2.0)
    assert activation_name(jax.nn.relu) == "relu" and activation_name(jax.numpy.tanh) == "tanh"


def test_exported_policy_refuses_wrong_input(tmp_path):
    model = model_for("sac_dict")
    policy = NumpyPolicy.load(model.export(tmp_path / "d", format="numpy"))
    raw = raw_observations(model, n=2)
    with pytest.raises(ValueError, match="dict observation"):
        policy(raw["pos"])
    with pytest.raises(ValueError, match="missing the keys"):
        policy({"pos": raw["pos"]})
    with pytest.raises(ValueError, match="Unexpected observation shape"):
        policy({**raw, "pos": raw["pos"][:, :2]})
    with pytest.raises(ValueError, match="Discrete observation"):
        policy({**raw, "mode": np.array([5, 0])})
    with pytest.raises(ValueError, match="exported deterministic"):
        policy.predict({k: v[0] for k, v in raw.items()}, deterministic=False)


def test_policy_file_is_data_only(tmp_path):
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(PolicyFileError, match="not one written by model.export"):
        NumpyPolicy.load(tmp_path / "other.npz")
    np.save(tmp_path / "pickled.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    (tmp_path / "pickled.npz").write_bytes((tmp_path / "pickled.npy").read_bytes())
    with pytest.raises(PolicyFileError):
        NumpyPolicy.load(tmp_path / "pickled.npz")
    with pytest.raises(FileNotFoundError, match="export one"):
        NumpyPolicy.load(tmp_path / "missing.npz")
    path = model_for("sac").export(tmp_path / "v", format="numpy")
    with np.load(path) as data:
        arrays = dict(data)
    spec = bytes(arrays["__spec__"]).replace(b'"version": 1', b'"version": 99')
    arrays["__spec__"] = np.frombuffer(spec, np.uint8)
    np.savez(tmp_path / "future.npz", **arrays)
    with pytest.raises(PolicyFileError, match="version 99"):
        NumpyPolicy.load(tmp_path / "future.npz")
