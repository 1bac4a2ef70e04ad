"""Safe loading (SECURITY.md): nothing sbx_fast loads runs code stored in the file unless asked.

Every public loading path (``load``, ``set_parameters(path)``, ``load_replay_buffer``, ``VecNormalize.load``,
``sbx-fast enjoy --model``) meets a pickle payload in each member and format; the payload (an object whose
``__reduce__`` creates a marker file) must never run by default, and the error must say how to opt in.
Then: data-only round trips of every algorithm, the checks made before anything is assigned (algorithm,
format version, parameter shapes and dtypes), damaged files, stale temporary files, and the codec itself.
"""

from __future__ import annotations

import base64
import io
import json
import os
import pathlib
import time
import zipfile

import cloudpickle
import numpy as np
import pytest
from flax import serialization
from gymnasium import spaces

from sbx_fast import A2C, DDPG, DQN, PPO, SAC, TD3, TQC, CrossQ, DroQ
from sbx_fast.common import save_codec
from sbx_fast.common.errors import SaveFileError, SbxFastInputError
from sbx_fast.common.vec_env import DummyVecEnv, VecNormalize

# -- the payload ----------------------------------------------------------------------------------


class Payload:
    """Unpickling it creates ``marker`` (``open(marker, "w")``): proof that a pickle in a file ran."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def pickled_entry(marker: pathlib.Path) -> dict:
    """A data entry as SB3 and sbx_fast 0.1 wrote objects JSON cannot hold."""
    return {":type:": "<class 'Payload'>", ":serialized:": base64.b64encode(cloudpickle.dumps(Payload(marker))).decode()}


def legacy_data_json(model, extra: dict | None = None) -> str:
    """The data member as sbx_fast 0.1 wrote it: plain JSON, everything else cloudpickled."""
    excluded = set(model._excluded_save_params())
    data = {k: v for k, v in model.__dict__.items() if k not in excluded and not k.startswith("_jit")}
    data["algo_name"] = model.algo_name
    out = {}
    for key, value in {**data, **(extra or {})}.items():
        try:
            json.dumps(value)
            out[key] = value
        except (TypeError, ValueError):
            out[key] = {":type:": str(type(value)), ":serialized:": base64.b64encode(cloudpickle.dumps(value)).decode()}
    return json.dumps(out)


def write_legacy_model(model, path: pathlib.Path, extra: dict | None = None) -> pathlib.Path:
    """A model file in sbx_fast 0.1's layout (no format version member, pickled data entries)."""
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", legacy_data_json(model, extra))
        archive.writestr("state.msgpack", serialization.to_bytes(model.state))
        archive.writestr("_sbx_fast_version", "0.1.0")
    return path


def members(path: pathlib.Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def rewrite(path: pathlib.Path, entries: dict[str, bytes | str]) -> pathlib.Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    return path


def with_data(entries: dict[str, bytes], **changes) -> dict[str, bytes]:
    data = json.loads(entries["data"])
    for key, value in changes.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    return {**entries, "data": json.dumps(data)}


@pytest.fixture
def trained(make_env, tiny_kwargs):
    return SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=30)


def observations(space, n: int = 6) -> np.ndarray:
    space.seed(1)
    return np.stack([space.sample() for _ in range(n)])


# -- model files: the payload never runs ----------------------------------------------------------


def test_model_file_payloads_never_run(trained, tmp_path):
    marker = tmp_path / "ran"
    trained.save(tmp_path / "model.zip")
    entries = members(tmp_path / "model.zip")
    assert b":serialized:" not in entries["data"]  # nothing sbx_fast writes is a pickle
    assert entries["_sbx_fast_format_version"] == b"1.0.0"

    # a pickle in an entry the model uses: an error that says how to opt in
    used = rewrite(tmp_path / "used.zip", with_data(entries, observation_space=pickled_entry(marker)))
    with pytest.raises(SaveFileError, match=r"allow_pickle=True.*trust"):
        SAC.load(used)
    # in an entry the model does not use: ignored, not decoded, even with allow_pickle=True
    unused = rewrite(tmp_path / "unused.zip", with_data(entries, not_an_attribute=pickled_entry(marker)))
    SAC.load(unused)
    SAC.load(unused, allow_pickle=True)
    # nested inside an entry
    nested = rewrite(tmp_path / "nested.zip", with_data(entries, policy_kwargs={"net_arch": pickled_entry(marker)}))
    with pytest.raises(SaveFileError, match="allow_pickle=True"):
        SAC.load(nested)
    # a pickle as the parameters member or the version members: read as data, so an error
    for member in ("state.msgpack", "_sbx_fast_version", "_sbx_fast_format_version"):
        broken = rewrite(tmp_path / "member.zip", {**entries, member: cloudpickle.dumps(Payload(marker))})
        with pytest.raises(SaveFileError):
            SAC.load(broken)
    # the system info is never read
    SAC.load(rewrite(tmp_path / "member.zip", {**entries, "system_info.txt": cloudpickle.dumps(Payload(marker))}))
    # the whole file a pickle
    (tmp_path / "pickle.zip").write_bytes(cloudpickle.dumps(Payload(marker)))
    with pytest.raises(SaveFileError, match="damaged"):
        SAC.load(tmp_path / "pickle.zip")
    assert not marker.exists()


def test_legacy_model_files_load_only_with_allow_pickle(trained, make_env, tmp_path):
    marker = tmp_path / "ran"
    legacy = write_legacy_model(trained, tmp_path / "legacy.zip", extra={"not_an_attribute": Payload(marker)})
    with pytest.raises(SaveFileError, match=r"observation_space.*allow_pickle=True"):
        SAC.load(legacy)
    assert not marker.exists()
    loaded = SAC.load(legacy, allow_pickle=True)
    assert not marker.exists()  # only the entries the model uses are decoded
    obs = observations(trained.observation_space)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], trained.predict(obs, deterministic=True)[0])
    # saved again, it is a data-only file
    loaded.save(tmp_path / "again.zip")
    assert b":serialized:" not in members(tmp_path / "again.zip")["data"]
    SAC.load(tmp_path / "again.zip")


def test_set_parameters_from_file_never_decodes_data(trained, make_env, tiny_kwargs, tmp_path):
    marker = tmp_path / "ran"
    legacy = write_legacy_model(trained, tmp_path / "legacy.zip", extra={"learning_rate": Payload(marker)})
    other = SAC("MlpPolicy", make_env("box"), seed=1, **tiny_kwargs)
    other.set_parameters(legacy)  # the parameters are data even in old files: no opt-in needed, nothing unpickled
    assert not marker.exists()
    obs = observations(trained.observation_space)
    np.testing.assert_array_equal(other.predict(obs, deterministic=True)[0], trained.predict(obs, deterministic=True)[0])
    entries = members(legacy)
    broken = rewrite(tmp_path / "state.zip", {**entries, "state.msgpack": cloudpickle.dumps(Payload(marker))})
    with pytest.raises(SaveFileError, match="damaged"):
        other.set_parameters(broken)
    assert not marker.exists()


def test_cli_enjoy_refuses_pickles_unless_asked(tiny_kwargs, tmp_path, capsys):
    from sbx_fast.cli import main

    marker = tmp_path / "ran"
    trained = SAC("MlpPolicy", "Pendulum-v1", seed=0, **tiny_kwargs)
    legacy = write_legacy_model(trained, tmp_path / "legacy.zip", extra={"not_an_attribute": Payload(marker)})
    argv = ["enjoy", "--algo", "sac", "--env", "Pendulum-v1", "--model", str(legacy), "--eval-episodes", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "allow_pickle=True" in err and "--allow-pickle" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists()
    assert main([*argv, "--allow-pickle"]) == 0
    assert not marker.exists()
    trained.save(tmp_path / "model.zip")
    argv[argv.index("--model") + 1] = str(tmp_path / "model.zip")
    assert main(argv) == 0


# -- replay buffers and VecNormalize ---------------------------------------------------------------


def test_replay_buffer_payloads_never_run(trained, make_env, tiny_kwargs, tmp_path):
    marker = tmp_path / "ran"
    other = SAC("MlpPolicy", make_env("box"), seed=1, **tiny_kwargs)
    # an old (pickled) buffer file, or any pickle
    (tmp_path / "old.pkl").write_bytes(cloudpickle.dumps(trained.replay_buffer))
    (tmp_path / "payload.pkl").write_bytes(cloudpickle.dumps(Payload(marker)))
    for name in ("old.pkl", "payload.pkl"):
        with pytest.raises(SaveFileError, match="allow_pickle=True"):
            other.load_replay_buffer(tmp_path / name)
    # payloads inside the data format: an object array member, a pickled metadata entry
    trained.save_replay_buffer(tmp_path / "buffer.pkl")
    entries = members(tmp_path / "buffer.pkl")
    assert set(entries) >= {"metadata.json", "_sbx_fast_format_version"}
    array_member = json.loads(entries["metadata.json"])["arrays"][0]["member"]
    object_array = io.BytesIO()
    np.save(object_array, np.array([Payload(marker)], dtype=object), allow_pickle=True)
    rewrite(tmp_path / "object_array.pkl", {**entries, array_member: object_array.getvalue()})
    metadata = json.loads(entries["metadata.json"])
    metadata["attributes"]["observation_space"] = pickled_entry(marker)
    rewrite(tmp_path / "pickled_meta.pkl", {**entries, "metadata.json": json.dumps(metadata)})
    for name in ("object_array.pkl", "pickled_meta.pkl"):
        with pytest.raises(SaveFileError):
            other.load_replay_buffer(tmp_path / name)
    assert not marker.exists()
    # an old buffer on request; a truncated file: a clear error
    other.load_replay_buffer(tmp_path / "old.pkl", allow_pickle=True)
    assert other.replay_buffer.size() == trained.replay_buffer.size()
    payload = (tmp_path / "buffer.pkl").read_bytes()
    (tmp_path / "truncated.pkl").write_bytes(payload[: len(payload) // 2])
    with pytest.raises(SaveFileError, match="damaged"):
        other.load_replay_buffer(tmp_path / "truncated.pkl")
    (tmp_path / "truncated_old.pkl").write_bytes(cloudpickle.dumps(trained.replay_buffer)[:300])
    with pytest.raises(SaveFileError, match="damaged"):
        other.load_replay_buffer(tmp_path / "truncated_old.pkl", allow_pickle=True)


def _vec_normalize(make_env) -> VecNormalize:
    venv = VecNormalize(DummyVecEnv([lambda: make_env("box")]), gamma=0.9, clip_obs=5.0)
    venv.reset()
    for _ in range(4):
        venv.step(np.zeros((1, 1), np.float32))
    return venv


def test_vec_normalize_payloads_never_run(make_env, tmp_path):
    marker = tmp_path / "ran"
    venv = _vec_normalize(make_env)
    venv.save(tmp_path / "vecnormalize.pkl")
    entries = members(tmp_path / "vecnormalize.pkl")
    assert b":serialized:" not in entries["vec_normalize.json"]
    loaded = VecNormalize.load(tmp_path / "vecnormalize.pkl", DummyVecEnv([lambda: make_env("box")]))
    np.testing.assert_array_equal(loaded.obs_rms.mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(loaded.ret_rms.var, venv.ret_rms.var)
    assert (loaded.gamma, loaded.clip_obs, loaded.obs_rms.count) == (0.9, 5.0, venv.obs_rms.count)

    import pickle

    (tmp_path / "old.pkl").write_bytes(pickle.dumps(venv))
    (tmp_path / "payload.pkl").write_bytes(pickle.dumps(Payload(marker), protocol=0))  # no magic bytes
    stats = json.loads(entries["vec_normalize.json"])
    stats["obs_rms"] = pickled_entry(marker)
    rewrite(tmp_path / "pickled_entry.pkl", {**entries, "vec_normalize.json": json.dumps(stats)})
    for name in ("old.pkl", "payload.pkl", "pickled_entry.pkl"):
        with pytest.raises(SaveFileError, match="allow_pickle=True"):
            VecNormalize.load(tmp_path / name, DummyVecEnv([lambda: make_env("box")]))
    assert not marker.exists()
    old = VecNormalize.load(tmp_path / "old.pkl", DummyVecEnv([lambda: make_env("box")]), allow_pickle=True)
    np.testing.assert_array_equal(old.obs_rms.mean, venv.obs_rms.mean)
    payload = (tmp_path / "vecnormalize.pkl").read_bytes()
    (tmp_path / "truncated.pkl").write_bytes(payload[: len(payload) // 2])
    with pytest.raises(SaveFileError, match="damaged"):
        VecNormalize.load(tmp_path / "truncated.pkl", DummyVecEnv([lambda: make_env("box")]))


# -- every algorithm: a data-only round trip -------------------------------------------------------

OFF_POLICY_TINY = dict(learning_starts=10, batch_size=16, buffer_size=200, policy_kwargs=dict(net_arch=[16]))
ROUND_TRIPS = {
    SAC: OFF_POLICY_TINY,
    TQC: OFF_POLICY_TINY,
    DroQ: OFF_POLICY_TINY,
    CrossQ: OFF_POLICY_TINY,
    TD3: OFF_POLICY_TINY,
    DDPG: OFF_POLICY_TINY,
    DQN: dict(OFF_POLICY_TINY, exploration_fraction=0.5),
    PPO: dict(n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=dict(net_arch=[16])),
    A2C: dict(n_steps=8, policy_kwargs=dict(net_arch=[16])),
}


@pytest.mark.parametrize("algo", list(ROUND_TRIPS), ids=lambda c: c.__name__)
def test_round_trip_every_algorithm(algo, make_env, tmp_path):
    kwargs = dict(ROUND_TRIPS[algo])
    env = make_env("discrete_action") if algo is DQN else make_env("box")
    model = algo("MlpPolicy", env, seed=0, **kwargs).learn(total_timesteps=32)
    model.save(tmp_path / "model.zip")
    entries = members(tmp_path / "model.zip")
    assert b":serialized:" not in entries["data"] and b"unstorable" not in entries["data"]
    loaded = algo.load(tmp_path / "model.zip")
    obs = observations(model.observation_space)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert loaded.observation_space == model.observation_space and loaded.action_space == model.action_space
    assert loaded.num_timesteps == model.num_timesteps
    for key in ("learning_rate", "gamma", "policy_kwargs", "train_freq", "clip_range"):
        if key in model.__dict__:
            assert repr(getattr(loaded, key)) == repr(getattr(model, key)), key


# -- checks before anything is assigned ------------------------------------------------------------


def test_wrong_shapes_dtypes_algorithm_and_version_are_clear_errors(trained, make_env, tiny_kwargs, tmp_path):
    trained.save(tmp_path / "model.zip")
    entries = members(tmp_path / "model.zip")

    # parameters of another architecture under this file's settings: the first mismatching parameter and both shapes
    tiny_kwargs["policy_kwargs"] = dict(net_arch=[16, 16])
    small = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    wrong = rewrite(tmp_path / "wrong.zip", {**entries, "state.msgpack": serialization.to_bytes(small.state)})
    with pytest.raises(SaveFileError, match=r"Parameter /.*shape \(\d+(, \d+)?\), expected \(\d+(, \d+)?\)"):
        SAC.load(wrong)
    # same shapes, another dtype
    tree = serialization.msgpack_restore(entries["state.msgpack"])
    leaf_path = []
    node = tree
    while isinstance(node, dict):
        key = next(k for k, v in node.items() if isinstance(v, dict) or np.asarray(v).dtype == np.float32)
        leaf_path.append(key)
        parent, node = node, node[key]
    parent[leaf_path[-1]] = np.asarray(node, np.float64)
    float64 = rewrite(tmp_path / "float64.zip", {**entries, "state.msgpack": serialization.msgpack_serialize(tree)})
    with pytest.raises(SaveFileError, match="dtype float64, expected float32"):
        SAC.load(float64)
    with pytest.raises(SbxFastInputError, match="dtype float64, expected float32"):
        trained.set_parameters(float64)

    # the algorithm: missing, or another one
    missing = rewrite(tmp_path / "no_algo.zip", with_data(entries, algo_name=None))
    with pytest.raises(SaveFileError, match="algo_name"):
        SAC.load(missing)
    with pytest.raises(SaveFileError, match="algo_name"):
        trained.set_parameters(missing)
    with pytest.raises(SaveFileError, match="holds a SAC model, not TQC"):
        TQC.load(tmp_path / "model.zip")

    # a newer major format or sbx_fast version
    for member in ("_sbx_fast_format_version", "_sbx_fast_version"):
        future = rewrite(tmp_path / "future.zip", {**entries, member: "99.0.0"})
        with pytest.raises(SaveFileError, match=r"99\.0\.0.*upgrade sbx_fast"):
            SAC.load(future)
    minor = rewrite(tmp_path / "minor.zip", {**entries, "_sbx_fast_format_version": "1.7.0"})
    SAC.load(minor)

    # damaged: truncated, bad parameters; the trained model was never touched
    before = trained.get_parameters()
    payload = (tmp_path / "model.zip").read_bytes()
    for cut in (len(payload) // 2, len(payload) - 10, 30):
        (tmp_path / "cut.zip").write_bytes(payload[:cut])
        with pytest.raises(SaveFileError, match="damaged"):
            SAC.load(tmp_path / "cut.zip")
        with pytest.raises(SaveFileError, match="damaged"):
            trained.set_parameters(tmp_path / "cut.zip")
    short = rewrite(tmp_path / "short.zip", {**entries, "state.msgpack": entries["state.msgpack"][:-100]})
    with pytest.raises(SaveFileError, match="damaged"):
        SAC.load(short)
    after = trained.get_parameters()
    assert serialization.to_bytes(before) == serialization.to_bytes(after)


def test_unstorable_schedule_warns_and_loads_as_its_value(make_env, tiny_kwargs, tmp_path):
    tiny_kwargs["learning_rate"] = lambda progress: 1e-3 * progress
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    with pytest.warns(UserWarning, match=r"'learning_rate'.*never pickles.*custom_objects"):
        model.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip")
    assert loaded.learning_rate == pytest.approx(1e-3) and loaded.lr_schedule(0.5) == pytest.approx(1e-3)
    restored = SAC.load(tmp_path / "model.zip", custom_objects={"learning_rate": lambda p: 2e-3 * p})
    assert restored.lr_schedule(0.5) == pytest.approx(1e-3)
    # an entry the codec cannot decode (a newer file): a warning, and the attribute keeps its default
    entries = with_data(members(tmp_path / "model.zip"), gamma={":codec:": "from_the_future"})
    with pytest.warns(UserWarning, match="gamma"):
        assert SAC.load(rewrite(tmp_path / "future_codec.zip", entries)).gamma == 0.99


# -- stale temporary files -------------------------------------------------------------------------


def test_stale_temporary_files_are_removed_by_the_next_save(trained, tmp_path):
    old = time.time() - 3600
    stale = tmp_path / ".model.zip.ab12_xYz.tmp"
    fresh = tmp_path / ".model.zip.cd34_xYz.tmp"  # maybe a save in progress in another process
    unrelated = [tmp_path / ".other.zip.ab12_xYz.tmp", tmp_path / ".model.zip.short.tmp", tmp_path / "model.zip.ab12_xYz.tmp"]
    for path in (stale, fresh, *unrelated):
        path.write_bytes(b"half a file")
        os.utime(path, (old, old))
    os.utime(fresh, None)
    trained.save(tmp_path / "model.zip")
    assert not stale.exists()
    assert fresh.exists() and all(path.exists() for path in unrelated)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in (fresh, *unrelated, tmp_path / "model.zip"))
    # the same for replay buffers and VecNormalize files
    stale_buffer = tmp_path / ".buffer.pkl.ab12_xYz.tmp"
    stale_buffer.write_bytes(b"")
    os.utime(stale_buffer, (old, old))
    trained.save_replay_buffer(tmp_path / "buffer.pkl")
    assert not stale_buffer.exists()


# -- the codec -------------------------------------------------------------------------------------


def test_codec_round_trips_what_models_store():
    import flax.linen as nn
    import jax.numpy as jnp
    import optax

    from sbx_fast.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise
    from sbx_fast.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from sbx_fast.common.utils import ConstantSchedule, LinearSchedule

    values = [
        spaces.Box(-1.0, np.array([1.0, 2.0], np.float32), dtype=np.float32),
        spaces.Box(0, 255, (2, 3), np.uint8),
        spaces.Box(-np.inf, np.inf, (2,), np.float64),
        spaces.Discrete(5, start=2),
        spaces.MultiDiscrete([3, 4]),
        spaces.MultiBinary([2, 3]),
        spaces.Dict({"b": spaces.Discrete(2), "a": spaces.Box(-1, 1, (2,))}),
        spaces.Tuple([spaces.Discrete(2), spaces.Box(-1, 1, (1,))]),
        np.arange(6, dtype=np.int16).reshape(2, 3),
        np.float64(0.5),
        (1, "two", [3.0, None]),
        {1: "int keys", "x": (np.int64(3),)},
        {"net_arch": {"pi": [64], "qf": [64]}, "activation_fn": nn.tanh, "optimizer_class": optax.adamw},
        TrainFreq(4, TrainFrequencyUnit.EPISODE),
        np.float32,
        np.dtype("int32"),
        jnp.float32,
        float("nan"),
    ]
    for value in values:
        encoded = json.loads(json.dumps(save_codec.encode(value), allow_nan=True))
        decoded = save_codec.decode(encoded)
        if isinstance(value, np.ndarray):
            assert decoded.dtype == value.dtype and np.array_equal(decoded, value)
        elif isinstance(value, float) and np.isnan(value):
            assert np.isnan(decoded)
        else:
            assert decoded == value and type(decoded) is type(value), value
    assert save_codec.decode(save_codec.encode(spaces.Dict({"b": spaces.Discrete(2), "a": spaces.Discrete(3)}))).keys()
    schedule = save_codec.decode(save_codec.encode(LinearSchedule(1.0, 0.1, 0.5)))
    assert isinstance(schedule, LinearSchedule) and schedule(0.75) == LinearSchedule(1.0, 0.1, 0.5)(0.75)
    assert save_codec.decode(save_codec.encode(ConstantSchedule(3e-4)))(0.1) == 3e-4
    ou = OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.2 * np.ones(2), theta=0.3)
    ou()
    for noise in (NormalActionNoise(np.zeros(2), np.ones(2)), ou, VectorizedActionNoise(ou, 3)):
        decoded = save_codec.decode(json.loads(json.dumps(save_codec.encode(noise))))
        assert type(decoded) is type(noise)
        assert repr(getattr(decoded, "noises", decoded)) == repr(getattr(noise, "noises", noise))
    np.testing.assert_array_equal(save_codec.decode(save_codec.encode(ou)).noise_prev, ou.noise_prev)
    # PyTorch classes by name, without importing torch (a stand-in sbx_fast translates the same way)
    stand_in = save_codec.decode({":codec:": "ref", "name": "torch.nn.ReLU"})
    assert stand_in.__name__ == "ReLU" and stand_in.__module__.startswith("torch")
    # what the codec refuses
    for bad in (lambda x: x, object(), np.array([object()], dtype=object)):
        with pytest.raises(save_codec.NotStorable):
            save_codec.encode(bad)
    for bad in (
        {":codec:": "ref", "name": "os.system"},
        {":codec:": "ref", "name": "torch.load"},
        {":codec:": "ndarray", "dtype": "object", "shape": [1], "data": ""},
        {":codec:": "ndarray", "dtype": "float32", "shape": [4], "data": "AAAA"},
        {":serialized:": "gAR9lC4="},
        {":codec:": "no_such_codec"},
    ):
        with pytest.raises(save_codec.UndecodableEntry):
            save_codec.decode(bad)
