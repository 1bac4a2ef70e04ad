"""Save / load: identical behaviour after a round trip, continuing training, replay buffers, file objects,
and clear errors (never a half-written or silently misread file)."""

from __future__ import annotations

import builtins
import io
import os
import zipfile

import jax
import numpy as np
import pytest

from sbx_fast import SAC
from sbx_fast.common.errors import SaveFileError, SbxFastInputError
from sbx_fast.common.vec_env import DummyVecEnv


def assert_same_tree(a, b) -> None:
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def observations(env, n: int = 8) -> np.ndarray:
    env.observation_space.seed(3)
    return np.stack([env.observation_space.sample() for _ in range(n)])


@pytest.fixture
def trained(make_env, tiny_kwargs):
    """A SAC model trained for a few updates on the "box" env."""
    return SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=40)


def test_save_load_same_actions(trained, make_env, tmp_path):
    obs = observations(make_env("box"))
    actions, _ = trained.predict(obs, deterministic=True)
    single, _ = trained.predict(obs[0], deterministic=True)
    params = trained.get_parameters()

    trained.save(tmp_path / "model.zip")
    assert zipfile.is_zipfile(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    np.testing.assert_array_equal(loaded.predict(obs[0], deterministic=True)[0], single)
    assert_same_tree(loaded.get_parameters(), params)
    # Hyperparameters survive.
    for name in ("batch_size", "learning_starts", "gamma", "tau", "buffer_size", "ent_coef", "policy_kwargs", "num_timesteps"):
        assert getattr(loaded, name) == getattr(trained, name), name
    assert loaded.observation_space == trained.observation_space
    assert loaded.action_space == trained.action_space


def test_save_without_suffix_and_str_path(trained, tmp_path):
    trained.save(str(tmp_path / "model"))
    assert (tmp_path / "model.zip").exists()
    loaded = SAC.load(str(tmp_path / "model"))  # ".zip" is found, as SB3 does
    assert_same_tree(loaded.get_parameters(), trained.get_parameters())


def test_stochastic_predict_after_load_is_reproducible(trained, make_env, tmp_path):
    """The PRNG key is part of the state: the same sampled actions before and after a round trip."""
    obs = observations(make_env("box"))
    trained.save(tmp_path / "model.zip")
    expected = [trained.predict(obs, deterministic=False)[0] for _ in range(3)]
    loaded = SAC.load(tmp_path / "model.zip")
    got = [loaded.predict(obs, deterministic=False)[0] for _ in range(3)]
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(expected[0], expected[1])


def test_get_set_parameters_round_trip(make_env, tiny_kwargs):
    env = make_env("box")
    obs = observations(env)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs)
    initial = model.get_parameters()
    initial_actions = model.predict(obs, deterministic=True)[0]
    model.learn(total_timesteps=40)
    assert not np.array_equal(model.predict(obs, deterministic=True)[0], initial_actions)
    trained = model.get_parameters()

    model.set_parameters(initial)
    assert_same_tree(model.get_parameters(), initial)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], initial_actions)
    model.set_parameters(trained)
    assert_same_tree(model.get_parameters(), trained)

    # get_parameters returns a copy: editing it changes nothing.
    copy = model.get_parameters()
    jax.tree_util.tree_map(lambda x: x.fill(0) if x.flags.writeable else None, copy)
    assert_same_tree(model.get_parameters(), trained)


def test_set_parameters_errors(trained, make_env, tiny_kwargs, tmp_path):
    params = trained.get_parameters()
    broken = dict(params)
    broken.pop("critic_target")
    with pytest.raises(SbxFastInputError, match="critic_target"):
        trained.set_parameters(broken)
    # A missing entry keeps its value with exact_match=False.
    trained.set_parameters(broken, exact_match=False)
    assert_same_tree(trained.get_parameters(), params)
    # Parameters of another architecture: a shape error that names the entry.
    tiny_kwargs["policy_kwargs"] = dict(net_arch=[16])
    other = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    with pytest.raises(SbxFastInputError, match="shape"):
        trained.set_parameters(other.get_parameters())
    # From a model file.
    other.save(tmp_path / "other.zip")
    with pytest.raises(SbxFastInputError):
        trained.set_parameters(tmp_path / "other.zip")
    trained.save(tmp_path / "same.zip")
    other_same = SAC(
        "MlpPolicy",
        make_env("box"),
        seed=1,
        learning_starts=10,
        batch_size=32,
        buffer_size=1000,
        policy_kwargs=dict(net_arch=[32, 32]),
    )
    other_same.set_parameters(tmp_path / "same.zip")
    assert_same_tree(other_same.get_parameters(), params)


def test_continue_training_after_load(trained, make_env, tmp_path):
    trained.save(tmp_path / "model.zip")
    n_updates = int(trained.state.n_updates)
    loaded = SAC.load(tmp_path / "model.zip", env=make_env("box"))
    assert loaded.num_timesteps == 40
    loaded.learn(total_timesteps=30, reset_num_timesteps=False)
    assert loaded.num_timesteps == 70
    # The replay buffer is not saved with the model: 30 new transitions, trained on past learning_starts.
    assert loaded.replay_buffer.size() == 30
    assert int(loaded.state.n_updates) > n_updates
    # reset_num_timesteps=True restarts the count.
    loaded.learn(total_timesteps=20)
    assert loaded.num_timesteps == 20


def test_load_with_env_none_then_set_env(trained, make_env, tmp_path):
    trained.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", env=None)
    assert loaded.get_env() is None
    obs = observations(make_env("box"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], trained.predict(obs, deterministic=True)[0])
    with pytest.raises(SbxFastInputError, match="env"):
        loaded.learn(10)
    loaded.set_env(make_env("box"))
    loaded.learn(10, reset_num_timesteps=False)
    assert loaded.num_timesteps == 50


def test_load_with_vec_env_and_kwargs(trained, make_env, tmp_path):
    trained.save(tmp_path / "model.zip")
    env = DummyVecEnv([lambda: make_env("box"), lambda: make_env("box")])
    loaded = SAC.load(tmp_path / "model.zip", env=env, learning_starts=1000)
    assert loaded.n_envs == 2
    assert loaded.learning_starts == 1000
    n_updates = int(loaded.state.n_updates)
    loaded.learn(20)
    assert loaded.replay_buffer.observations.shape[1] == 2
    assert loaded.replay_buffer.pos == 10
    assert int(loaded.state.n_updates) == n_updates  # the overridden learning_starts holds training back


def test_load_mismatched_env_raises(trained, make_env, tmp_path):
    trained.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="[Oo]bservation spaces do not match"):
        SAC.load(tmp_path / "model.zip", env=make_env("box_2x3"))
    from gymnasium import spaces

    other_actions = make_env("box", action_space=spaces.Box(-1.0, 1.0, (3,), np.float32))
    with pytest.raises(ValueError, match="[Aa]ction spaces do not match"):
        SAC.load(tmp_path / "model.zip", env=other_actions)
    with pytest.raises(ValueError, match="[Oo]bservation spaces do not match"):
        trained.set_env(make_env("box_2x3"))


def test_load_policy_kwargs_mismatch_raises(trained, tmp_path):
    trained.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="policy kwargs"):
        SAC.load(tmp_path / "model.zip", policy_kwargs=dict(net_arch=[64]))


def test_save_to_file_object(trained, make_env):
    obs = observations(make_env("box"))
    buffer = io.BytesIO()
    trained.save(buffer)
    buffer.seek(0)
    loaded = SAC.load(buffer)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], trained.predict(obs, deterministic=True)[0])


def test_save_load_exclude_include_custom_objects(trained, tmp_path):
    trained.save(tmp_path / "model.zip", exclude=["learning_starts"])
    loaded = SAC.load(tmp_path / "model.zip")
    assert loaded.learning_starts == 100  # the default, since it was not saved
    trained.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", custom_objects={"learning_rate": 1e-3, "batch_size": 32})
    assert loaded.learning_rate == 1e-3
    assert loaded.lr_schedule(1.0) == pytest.approx(1e-3)


def test_save_load_schedule(make_env, tiny_kwargs, tmp_path):
    # A schedule sbx_fast stores as data (a lambda cannot be: see tests/test_loading_safety.py).
    from sbx_fast.common.utils import LinearSchedule

    tiny_kwargs["learning_rate"] = LinearSchedule(1e-3, 0.0, 1.0)
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=20)
    model.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", env=make_env("box"))
    assert loaded.lr_schedule(0.5) == pytest.approx(5e-4)
    loaded.learn(20, reset_num_timesteps=False)


def test_save_load_multi_input(make_env, tiny_kwargs, tmp_path):
    env = make_env("dict")
    model = SAC("MultiInputPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=30)
    obs, _ = env.reset(seed=5)
    model.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", env=make_env("dict"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.learn(10, reset_num_timesteps=False)


# -- replay buffer --------------------------------------------------------------------------------


def assert_same_buffer(a, b) -> None:
    assert (a.pos, a.full, a.size(), a.n_envs, a.buffer_size) == (b.pos, b.full, b.size(), b.n_envs, b.buffer_size)
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None
            continue
        assert_same_tree(x, y)


def test_save_load_replay_buffer(trained, make_env, tiny_kwargs, tmp_path):
    trained.save_replay_buffer(tmp_path / "buffer")
    assert (tmp_path / "buffer.pkl").exists()
    model = SAC("MlpPolicy", make_env("box"), seed=1, **tiny_kwargs)
    assert model.replay_buffer.size() == 0
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    assert_same_buffer(model.replay_buffer, trained.replay_buffer)
    assert model.replay_buffer.size() == 40
    # Stored rows are the env's transitions, not zeros.
    assert np.any(model.replay_buffer.observations[:40] != 0)
    # Training goes on with the loaded buffer: new transitions are appended after the loaded ones.
    model.learn(10)
    assert model.replay_buffer.pos == 50
    np.testing.assert_array_equal(model.replay_buffer.observations[:40], trained.replay_buffer.observations[:40])


def test_save_load_replay_buffer_memory_optimized_and_dict(make_env, tiny_kwargs, tmp_path):
    tiny_kwargs.update(
        learning_starts=1000, optimize_memory_usage=True, replay_buffer_kwargs=dict(handle_timeout_termination=False)
    )
    model = SAC("MultiInputPolicy", make_env("dict"), seed=0, **tiny_kwargs).learn(30)
    assert model.replay_buffer.next_observations is None
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = SAC("MultiInputPolicy", make_env("dict"), seed=0, **tiny_kwargs)
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert_same_buffer(other.replay_buffer, model.replay_buffer)


def test_load_replay_buffer_mismatch_raises(trained, tiny_kwargs, tmp_path):
    trained.save_replay_buffer(tmp_path / "buffer.pkl")
    other = SAC("MlpPolicy", "Pendulum-v1", seed=0, **tiny_kwargs)
    with pytest.raises(SbxFastInputError, match="spaces"):
        other.load_replay_buffer(tmp_path / "buffer.pkl")


# -- corrupt and foreign files --------------------------------------------------------------------


def test_corrupt_files_raise_save_file_error(trained, tmp_path):
    trained.save(tmp_path / "model.zip")
    payload = (tmp_path / "model.zip").read_bytes()

    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(payload[: len(payload) // 2])
    with pytest.raises(SaveFileError):
        SAC.load(truncated)

    random_bytes = tmp_path / "random.zip"
    random_bytes.write_bytes(np.random.default_rng(0).bytes(2048))
    with pytest.raises(SaveFileError):
        SAC.load(random_bytes)

    empty = tmp_path / "empty.zip"
    empty.write_bytes(b"")
    with pytest.raises(SaveFileError):
        SAC.load(empty)

    # An SB3 (PyTorch) model file: the message says so.
    sb3_file = tmp_path / "sb3_model.zip"
    with zipfile.ZipFile(sb3_file, "w") as archive:
        archive.writestr("data", "{}")
        archive.writestr("policy.pth", b"\x80\x02torch")
        archive.writestr("policy.optimizer.pth", b"\x80\x02torch")
        archive.writestr("_stable_baselines3_version", "2.3.0")
    with pytest.raises(SaveFileError, match="Stable-Baselines3"):
        SAC.load(sb3_file)

    # A zip without our entries.
    foreign = tmp_path / "foreign.zip"
    with zipfile.ZipFile(foreign, "w") as archive:
        archive.writestr("hello.txt", "hi")
    with pytest.raises(SaveFileError):
        SAC.load(foreign)


def test_corrupt_entries_raise_save_file_error(trained, tmp_path):
    trained.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data_name = next(name for name in entries if name == "data")
    state_name = next(name for name in entries if name != data_name and len(entries[name]) > 1000)

    def rewrite(path, **changes):
        with zipfile.ZipFile(path, "w") as archive:
            for name, content in {**entries, **changes}.items():
                archive.writestr(name, content)

    rewrite(tmp_path / "bad_json.zip", **{data_name: b"{not json"})
    with pytest.raises(SaveFileError):
        SAC.load(tmp_path / "bad_json.zip")

    rewrite(tmp_path / "bad_state.zip", **{state_name: b"\x00\x01garbage"})
    with pytest.raises(SaveFileError):
        SAC.load(tmp_path / "bad_state.zip")

    # The parameters of a model of another architecture.
    rewrite(tmp_path / "short_state.zip", **{state_name: entries[state_name][: len(entries[state_name]) // 2]})
    with pytest.raises(SaveFileError):
        SAC.load(tmp_path / "short_state.zip")


def test_missing_file_raises(tmp_path):
    with pytest.raises(FileNotFoundError):
        SAC.load(tmp_path / "does_not_exist.zip")


# -- atomic save ----------------------------------------------------------------------------------


class _FailingFile:
    """A binary file that writes the first half of what it is given, then fails as a full disk would."""

    def __init__(self, file) -> None:
        self._file = file

    def write(self, data) -> int:
        self._file.write(bytes(data)[: max(len(data) // 2, 1)])
        self._file.flush()
        raise OSError(28, "No space left on device (simulated)")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._file.close()

    def __getattr__(self, name):
        return getattr(self._file, name)


def fail_file_writes(monkeypatch) -> None:
    """From now on, every file opened for binary writing fails halfway through its first write."""
    real_open, real_fdopen = builtins.open, os.fdopen

    def failing_open(file, mode="r", *args, **kwargs):
        f = real_open(file, mode, *args, **kwargs)
        return _FailingFile(f) if any(m in mode for m in "wax") and "b" in mode else f

    def failing_fdopen(fd, mode="r", *args, **kwargs):
        f = real_fdopen(fd, mode, *args, **kwargs)
        return _FailingFile(f) if any(m in mode for m in "wax") and "b" in mode else f

    monkeypatch.setattr(builtins, "open", failing_open)
    monkeypatch.setattr(os, "fdopen", failing_fdopen)


def test_save_is_atomic(trained, make_env, tmp_path, monkeypatch):
    target = tmp_path / "model.zip"
    trained.save(target)
    before = target.read_bytes()
    before_listing = sorted(os.listdir(tmp_path))
    obs = observations(make_env("box"))
    expected = trained.predict(obs, deterministic=True)[0]

    # Change the model so that a successful save would change the file.
    trained.learn(20, reset_num_timesteps=False)

    fail_file_writes(monkeypatch)
    with pytest.raises(OSError, match="simulated"):
        trained.save(target)
    monkeypatch.undo()

    # The old file is untouched and still loads; no temporary file is left behind.
    assert target.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == before_listing
    np.testing.assert_array_equal(SAC.load(target).predict(obs, deterministic=True)[0], expected)


def test_save_fails_before_writing(trained, tmp_path, monkeypatch):
    """An error while serializing (before any byte is written) leaves the old file as it was."""
    target = tmp_path / "model.zip"
    trained.save(target)
    before = target.read_bytes()
    from flax import serialization

    def broken(*args, **kwargs):
        raise RuntimeError("serialization failed (simulated)")

    monkeypatch.setattr(serialization, "to_bytes", broken)
    with pytest.raises(RuntimeError, match="simulated"):
        trained.save(target)
    monkeypatch.undo()
    assert target.read_bytes() == before


def test_save_replay_buffer_is_atomic(trained, tmp_path, monkeypatch):
    target = tmp_path / "buffer.pkl"
    trained.save_replay_buffer(target)
    before = target.read_bytes()
    trained.learn(10, reset_num_timesteps=False)
    fail_file_writes(monkeypatch)
    with pytest.raises(OSError, match="simulated"):
        trained.save_replay_buffer(target)
    monkeypatch.undo()
    assert target.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["buffer.pkl"]
