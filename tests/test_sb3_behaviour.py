"""SB3's behaviour where sbx_fast differed (issue 30, items 1-17): one test each, so that they stay fixed even if
the vendored copy of SB3's tests (tests/sb3) changes. The SB3 test each item came from is named in its docstring."""

from __future__ import annotations

import glob
import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import PPO, SAC
from sbx_fast.common.buffers import DictRolloutBuffer, ReplayBuffer, RolloutBuffer
from sbx_fast.common.callbacks import CallbackList, EvalCallback, StopTrainingOnRewardThreshold
from sbx_fast.common.env_checker import check_env
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.logger import configure
from sbx_fast.common.monitor import Monitor, load_results
from sbx_fast.common.noise import NormalActionNoise, VectorizedActionNoise
from sbx_fast.common.preprocessing import is_image_space
from sbx_fast.common.type_aliases import TrainFreq
from sbx_fast.common.vec_env import DummyVecEnv, VecNormalize


class _Env(gym.Env):
    """Zeros for observations, reward 1; asserts the action it gets has the action space's shape."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self.observation_space.sample() * 0, {}

    def step(self, action):
        assert np.shape(action) == self.action_space.shape, np.shape(action)
        return self.observation_space.sample() * 0, 1.0, False, False, {}


def _sac(env: gym.Env, **kwargs) -> SAC:
    return SAC("MlpPolicy", env, learning_starts=5, batch_size=8, buffer_size=100, policy_kwargs=dict(net_arch=[8]), **kwargs)


def test_multi_dim_box_actions():
    """Item 1 (test_spaces::test_action_spaces): a Box action of shape (2, 2) trains and predicts in that shape."""
    model = _sac(_Env(spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (2, 2), np.float32)))
    model.learn(20)
    assert model.predict(np.zeros(3, np.float32))[0].shape == (2, 2)
    assert model.predict(np.zeros((4, 3), np.float32))[0].shape == (4, 2, 2)


def test_load_converts_train_freq_and_batch_larger_than_buffer(make_env, tmp_path):
    """Items 2 and 3 (test_run::test_train_freq, test_run::test_sac): load(train_freq=4) converts the int;
    batch_size > buffer_size is accepted (sampling draws with replacement), as in SB3."""
    model = SAC(
        "MlpPolicy", make_env("box"), learning_starts=5, batch_size=64, buffer_size=32, policy_kwargs=dict(net_arch=[8])
    )
    model.learn(40)
    model.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", train_freq=4, env=make_env("box"))
    assert isinstance(loaded.train_freq, TrainFreq) and loaded.train_freq.frequency == 4
    loaded.learn(10)


def test_set_env_with_other_n_envs_raises(make_env):
    """Item 4 (test_save_load::test_set_env): set_env requires the same number of envs (AssertionError)."""
    model = _sac(make_env("box"))
    with pytest.raises(AssertionError, match="number of environments"):
        model.set_env(make_vec_env(lambda: make_env("box"), n_envs=2))


def test_set_parameters_unknown_names_raise(make_env):
    """Item 10: set_parameters(exact_match=False) with a name the model does not have raises ValueError."""
    model = _sac(make_env("box"))
    params = model.get_parameters()
    model.set_parameters(params, exact_match=False)
    with pytest.raises(ValueError):
        model.set_parameters({**params, "not_a_name": {}}, exact_match=False)


def test_callback_list_passes_parent(make_env):
    """Item 6 (test_callbacks::test_eval_callback_chaining): a StopTrainingOn* inside a CallbackList used as
    callback_on_new_best finds its parent."""
    stop = StopTrainingOnRewardThreshold(reward_threshold=-1e9)
    eval_callback = EvalCallback(make_env("box"), callback_on_new_best=CallbackList([stop]), eval_freq=10, n_eval_episodes=1)
    model = _sac(make_env("box"))
    model.learn(40, callback=eval_callback)
    assert stop.parent is eval_callback
    assert model.num_timesteps < 40  # the threshold stopped training


def test_tensorboard_write_reaches_disk(tmp_path):
    """Item 7 (test_logger::test_log_histogram): events are on disk after dump(), before close()."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    logger = configure(str(tmp_path), ["tensorboard"])
    logger.record("scalar", 1.0)
    logger.record("hist", np.ones(3))
    logger.dump(step=1)
    accumulator = EventAccumulator(str(tmp_path))
    accumulator.Reload()
    assert accumulator.Tags()["scalars"] == ["scalar"] and accumulator.Tags()["histograms"] == ["hist"]
    logger.close()


def test_vec_normalize_rewards_are_float32():
    """Item 8 (test_vec_normalize::test_get_original): normalized and original rewards are float32."""
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    venv.reset()
    _, rewards, _, _ = venv.step([venv.action_space.sample()])
    assert rewards.dtype == np.float32
    assert venv.get_original_reward().dtype == rewards.dtype


def test_predict_discrete_single_obs_gives_ndarray():
    """Item 9 (test_predict::test_predict): one observation with a Discrete action space gives an ndarray."""
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, policy_kwargs=dict(net_arch=[8]))
    action, _ = model.predict(np.zeros(4, np.float32))
    assert isinstance(action, np.ndarray) and action.shape == ()


def test_predict_gym_tuple_message(make_env):
    """Item 12: predict((obs, info)) says that the Gym and VecEnv APIs are mixed."""
    env = make_env("box")
    model = _sac(env)
    with pytest.raises(ValueError, match="mixing Gym API"):
        model.predict(env.reset())


@pytest.mark.parametrize(
    "observation_space, pattern",
    [
        (spaces.Dict({"g": spaces.Graph(spaces.Box(0, 1, (2,)), spaces.Box(0, 1, (3,)))}), "Graph.*not supported"),
        (spaces.Dict({"s": spaces.Sequence(spaces.Box(-1, 1, (1,), np.float32))}), "Sequence.*not supported"),
        (spaces.Tuple((spaces.Sequence(spaces.Box(-1, 1, (1,), np.float32)),)), "Sequence.*not supported"),
        (spaces.OneOf((spaces.Discrete(2), spaces.Discrete(3))), "OneOf.*not supported"),
    ],
)
def test_check_env_warns_for_unsupported_inner_spaces(observation_space, pattern):
    """Item 11 (test_env_checker::test_check_env_graph_space, _sequence_obs, _sequence_tuple, _oneof)."""

    class Env(gym.Env):
        action_space = spaces.Discrete(2)

        def __init__(self):
            self.observation_space = observation_space

        def reset(self, seed=None, options=None):
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, False, False, {}

    with pytest.warns(UserWarning, match=pattern):
        check_env(Env(), warn=True)


def test_check_env_lists_every_out_of_bounds_index():
    """Item 17 (test_env_checker::test_check_env_detailed_error): all invalid indices are listed, not 10."""

    class Env(gym.Env):
        observation_space = spaces.Box(-1.0, 2.0, (2, 3, 3, 1), np.float32)
        action_space = spaces.Discrete(2)

        def reset(self, seed=None, options=None):
            return np.full(self.observation_space.shape, 3.0, np.float32), {}

        def step(self, action):
            return self.reset()[0], 0.0, False, False, {}

    with pytest.raises(AssertionError, match=r"obs\[1,2,2,0\]"):
        check_env(Env())


def test_buffers_at_sb3_paths_and_extend():
    """Item 13 (test_buffers): RolloutBuffer, DictRolloutBuffer at common.buffers; ReplayBuffer.extend adds a batch."""
    assert RolloutBuffer is not None and DictRolloutBuffer is not None
    buffer = ReplayBuffer(16, spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (1,), np.float32))
    obs = np.zeros((4, 1, 3), np.float32)
    actions, rewards, dones = np.zeros((4, 1, 1), np.float32), np.ones((4, 1), np.float32), np.zeros((4, 1))
    buffer.extend(obs, obs, actions, rewards, dones, [[{}]] * 4)
    assert buffer.size() == 4


def test_load_results_of_empty_monitor_files(tmp_path):
    """Item 14 (test_monitor): monitor files without rows give the columns index, r, l, t."""
    pytest.importorskip("pandas")
    env = Monitor(gym.make("CartPole-v1"), str(tmp_path / "run"))
    env.close()
    assert list(load_results(str(tmp_path)).columns) == ["index", "r", "l", "t"]
    assert glob.glob(os.path.join(str(tmp_path), "*monitor.csv"))


def test_reset_noise_for_gsde(make_env):
    """Item 15 (test_sde::test_state_dependent_noise): policy.reset_noise() exists and asks for new matrices."""
    model = _sac(make_env("box"), use_sde=True)
    model.learn(10)
    model._sde_resample = False
    model.policy.reset_noise()
    assert model._sde_resample


def test_vectorized_action_noise_wrong_n_envs():
    """Item 17 (test_utils::test_vec_noise): VectorizedActionNoise(base, None) raises ValueError."""
    base = NormalActionNoise(np.zeros(1), np.ones(1))
    for n_envs in (None, 0, -1, "a"):
        with pytest.raises(ValueError):
            VectorizedActionNoise(base, n_envs)
    with pytest.raises(ValueError):
        VectorizedActionNoise(None, 2)
    with pytest.raises(TypeError):
        VectorizedActionNoise(12, 2)
    vec = VectorizedActionNoise(base, 2)
    with pytest.raises(ValueError):
        vec.noises = [None, None]
    with pytest.raises(AssertionError):
        vec.noises = [base]


def test_is_image_space_options():
    """Item 17 (test_preprocessing / test_cnn): is_image_space's check_channels and normalized_image."""
    image = spaces.Box(0, 255, (8, 8, 3), np.uint8)
    assert is_image_space(image, check_channels=True)
    assert not is_image_space(spaces.Box(0, 255, (8, 8, 5), np.uint8), check_channels=True)
    assert is_image_space(spaces.Box(0, 255, (8, 8, 5), np.uint8))
    normalized = spaces.Box(0.0, 1.0, (8, 8, 3), np.float32)
    assert not is_image_space(normalized) and is_image_space(normalized, normalized_image=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not is_image_space(spaces.Box(-1, 1, (3,), np.float32))


def test_log_every_n_timesteps(make_env, tmp_path):
    """Feature (test_callbacks::test_callbacks): LogEveryNTimesteps dumps the logs every n_steps timesteps."""
    from sbx_fast.common.callbacks import LogEveryNTimesteps

    model = _sac(make_env("box"))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(30, callback=LogEveryNTimesteps(n_steps=10))
    with open(tmp_path / "progress.csv") as file:
        assert len(file.read().splitlines()) >= 1 + 3  # a header and one row per 10 steps


def test_sb3_test_envs():
    """Feature (test_envs, test_identity): SB3's identity envs and FakeImageEnv pass check_env, reward a match."""
    from sbx_fast.common.envs import (
        FakeImageEnv,
        IdentityEnv,
        IdentityEnvBox,
        IdentityEnvMultiBinary,
        IdentityEnvMultiDiscrete,
    )

    for env in (IdentityEnv(5), IdentityEnvBox(), IdentityEnvMultiBinary(3), IdentityEnvMultiDiscrete(4), FakeImageEnv()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(env)
    env = IdentityEnv(5, ep_length=3)
    obs, _ = env.reset(seed=0)
    assert env.step(obs)[1] == 1.0
    assert FakeImageEnv(n_channels=3, channel_first=True).observation_space.shape == (3, 84, 84)


def test_load_with_one_undecodable_entry_warns_and_loads_the_rest(make_env, tmp_path):
    """Item 5 (test_save_load::test_load_invalid_object): one entry that cannot be decoded (here a class sbx_fast does
    not restore from a file; in SB3's test a damaged pickle) gives a warning that points at custom_objects, and the
    rest of the model loads; with custom_objects for that entry there is no warning."""
    import json
    import zipfile

    path = tmp_path / "sac.zip"
    model = _sac(make_env("box"), gamma=0.9)
    model.save(path)
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["gamma"] = {":codec:": "ref", "name": "os.system"}  # not a name sbx_fast restores from a file
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, raw in members.items():
            archive.writestr(name, raw)
    with pytest.warns(UserWarning, match=r"custom_objects"):
        loaded = SAC.load(path)
    obs = np.zeros(3, np.float32)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert SAC.load(path, custom_objects=dict(gamma=0.9)).gamma == 0.9


def test_schedules_as_sb3():
    """Item 16 (test_utils::test_deprecated_schedules, test_save_load::test_save_load_clip_range_portable): the
    learning rate and PPO's clip range are FloatSchedules returning Python floats; ConstantSchedule keeps ``val``;
    the deprecated helpers warn."""
    from sbx_fast.common.utils import ConstantSchedule, FloatSchedule, constant_fn, get_linear_fn, get_schedule_fn

    model = PPO("MlpPolicy", "Pendulum-v1", learning_rate=lambda p: np.float64(p * 1e-3), n_steps=64, batch_size=64)
    assert isinstance(model.lr_schedule, FloatSchedule) and type(model.lr_schedule(0.5)) is float
    assert isinstance(model.clip_range, FloatSchedule) and model.clip_range.value_schedule.val == 0.2
    inner = FloatSchedule(0.3)
    assert FloatSchedule(inner).value_schedule is inner.value_schedule
    assert ConstantSchedule(2.0)(0.1) == 2.0
    for deprecated in (lambda: get_schedule_fn(0.1), lambda: get_linear_fn(1.0, 0.0, 0.5), lambda: constant_fn(1.0)):
        with pytest.warns(UserWarning, match="deprecated"):
            deprecated()
