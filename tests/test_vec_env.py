"""The VecEnv layer: SB3's auto-reset, seeding, wrappers, normalization and subprocesses."""

import os
import pickle
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.env_util import is_wrapped, make_vec_env
from sbx_fast.common.monitor import Monitor
from sbx_fast.common.running_mean_std import RunningMeanStd
from sbx_fast.common.vec_env import (
    CloudpickleWrapper,
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecMonitor,
    VecNormalize,
    is_vec_env_like,
    is_vecenv_wrapped,
    sync_envs_normalization,
    unwrap_vec_normalize,
    unwrap_vec_wrapper,
)
from sbx_fast.common.vec_env import make_vec_env as make_vec_env_from_vec_env


class CounterEnv(gym.Env):
    """
    obs = [start + t]: ``start`` drawn from the env's generator at reset, ``t`` the step count.
    Terminates after ``ep_length`` steps; the reward is ``action + t``. Options given to reset
    are echoed in the reset info.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, ep_length: int = 3):
        self.ep_length = ep_length
        self.observation_space = spaces.Box(0.0, 1000.0, (1,), np.float32)
        self.action_space = spaces.Discrete(3)
        self.start = 0
        self.t = 0
        # One buffer, written in place, to check that terminal observations are copies
        self._obs = np.zeros(1, dtype=np.float32)

    def _get_obs(self) -> np.ndarray:
        self._obs[0] = self.start + self.t
        return self._obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.start = int(self.np_random.integers(0, 100))
        self.t = 0
        return self._get_obs(), {"options": options, "start": self.start}

    def step(self, action):
        self.t += 1
        reward = float(action) + self.t
        return self._get_obs(), reward, self.t >= self.ep_length, False, {"t": self.t}


class DictCounterEnv(CounterEnv):
    """CounterEnv with a Dict observation: a vector and a discrete key."""

    def __init__(self, ep_length: int = 3):
        super().__init__(ep_length)
        self.observation_space = spaces.Dict(
            {"vec": spaces.Box(0.0, 1000.0, (2,), np.float32), "count": spaces.Discrete(ep_length + 1)}
        )

    def _get_obs(self):
        return {"vec": np.array([self.start + self.t, -self.t], dtype=np.float32), "count": self.t}


class TupleCounterEnv(CounterEnv):
    def __init__(self, ep_length: int = 3):
        super().__init__(ep_length)
        self.observation_space = spaces.Tuple((spaces.Box(0.0, 1000.0, (1,), np.float32), spaces.Discrete(ep_length + 1)))

    def _get_obs(self):
        return (np.array([self.start + self.t], dtype=np.float32), self.t)


class ForeignVecEnv:
    """A VecEnv-like object from some other library: only the interface, no sbx_fast base class."""

    def __init__(self, num_envs: int = 2):
        self.num_envs = num_envs
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.render_mode = None
        self.t = np.zeros(num_envs)

    def reset(self):
        self.t[:] = 0
        return self.t[:, None].astype(np.float32)

    def step_async(self, actions):
        self.actions = actions

    def step_wait(self):
        self.t += 1
        dones = self.t >= 2
        infos = [{"terminal_observation": np.array([t], np.float32)} if d else {} for t, d in zip(self.t, dones, strict=True)]
        self.t[dones] = 0
        return self.t[:, None].astype(np.float32), np.ones(self.num_envs, np.float32), dones, infos

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def get_attr(self, name, indices=None):
        return [getattr(self, name)] * self.num_envs

    def close(self):
        pass


def _dummy(n_envs: int = 2, env_cls=CounterEnv, **kwargs) -> DummyVecEnv:
    return DummyVecEnv([lambda: env_cls(**kwargs) for _ in range(n_envs)])


# ---------------------------------------------------------------- DummyVecEnv semantics


def test_auto_reset_and_terminal_observation():
    venv = _dummy(2, ep_length=3)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (2, 1) and obs.dtype == np.float32
    starts = obs[:, 0].copy()
    assert [info["start"] for info in venv.reset_infos] == list(starts)
    for t in range(1, 3):
        obs, rewards, dones, infos = venv.step(np.array([1, 2]))
        np.testing.assert_array_equal(obs[:, 0], starts + t)
        np.testing.assert_array_equal(rewards, np.array([1 + t, 2 + t], dtype=np.float32))
        assert rewards.dtype == np.float32 and dones.dtype == bool
        assert not dones.any()
        assert all(info["TimeLimit.truncated"] is False and "terminal_observation" not in info for info in infos)

    obs, rewards, dones, infos = venv.step(np.array([0, 0]))
    assert dones.all()
    for i in range(2):
        # The last observation of the episode, kept intact although the env rewrote its buffer at reset
        np.testing.assert_array_equal(infos[i]["terminal_observation"], [starts[i] + 3])
        assert infos[i]["TimeLimit.truncated"] is False
        # The returned observation is the first one of the next episode
        assert obs[i, 0] == venv.reset_infos[i]["start"]
        assert infos[i]["t"] == 3


def test_step_results_are_copies():
    venv = _dummy(1)
    obs = venv.reset()
    obs_before = obs.copy()
    venv.step(np.array([0]))
    np.testing.assert_array_equal(obs, obs_before)


def test_time_limit_truncated():
    venv = DummyVecEnv(
        [
            lambda: gym.wrappers.TimeLimit(CounterEnv(ep_length=10), max_episode_steps=2),
            # terminates and hits the time limit at the same step: not a truncation
            lambda: gym.wrappers.TimeLimit(CounterEnv(ep_length=2), max_episode_steps=2),
        ]
    )
    venv.reset()
    _, _, dones, infos = venv.step(np.array([0, 0]))
    assert not dones.any()
    _, _, dones, infos = venv.step(np.array([0, 0]))
    assert dones.all()
    assert infos[0]["TimeLimit.truncated"] is True
    assert infos[1]["TimeLimit.truncated"] is False
    assert "terminal_observation" in infos[0] and "terminal_observation" in infos[1]


def test_seeding_reproducible_and_used_once():
    venv = _dummy(3)
    assert venv.seed(7) == [7, 8, 9]
    first = venv.reset()
    # env i is seeded with seed + i
    expected = [CounterEnv().reset(seed=7 + i)[0][0] for i in range(3)]
    np.testing.assert_array_equal(first[:, 0], expected)

    venv.seed(7)
    np.testing.assert_array_equal(venv.reset(), first)
    # The seeds were used once: the next reset goes on with each env's generator
    assert venv._seeds == [None, None, None]
    other = _dummy(3)
    other.seed(7)
    other.reset()
    np.testing.assert_array_equal(venv.reset(), other.reset())

    seeds = venv.seed()
    assert seeds[1] == seeds[0] + 1 and seeds[2] == seeds[0] + 2


def test_set_options_used_once():
    venv = _dummy(2)
    venv.set_options({"level": 3})
    venv.reset()
    assert [info["options"] for info in venv.reset_infos] == [{"level": 3}, {"level": 3}]
    venv.set_options([{"level": 1}, {"level": 2}])
    venv.reset()
    assert [info["options"] for info in venv.reset_infos] == [{"level": 1}, {"level": 2}]
    venv.reset()
    assert [info["options"] for info in venv.reset_infos] == [None, None]


def test_attributes_and_methods():
    venv = DummyVecEnv([lambda: Monitor(CounterEnv(ep_length=3)) for _ in range(3)])
    assert venv.get_attr("ep_length") == [3, 3, 3]
    # Set on the env that defines the attribute, below the Monitor wrapper
    venv.set_attr("ep_length", 5, indices=[0, 2])
    assert venv.get_attr("ep_length") == [5, 3, 5]
    assert venv.envs[0].unwrapped.ep_length == 5
    assert venv.get_attr("ep_length", indices=1) == [3]
    assert venv.env_method("reset", seed=3, indices=0)[0][1]["start"] == CounterEnv().reset(seed=3)[1]["start"]
    assert venv.env_is_wrapped(Monitor) == [True, True, True]
    assert venv.env_is_wrapped(gym.wrappers.TimeLimit, indices=0) == [False]
    assert venv.has_attr("ep_length") and not venv.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")
    assert venv.render_mode is None
    assert venv.unwrapped is venv


def test_dict_and_tuple_observations_stacked_per_key():
    venv = _dummy(2, env_cls=DictCounterEnv, ep_length=2)
    obs = venv.reset()
    assert set(obs) == {"vec", "count"}
    assert obs["vec"].shape == (2, 2) and obs["count"].shape == (2,)
    venv.step(np.array([0, 0]))
    obs, _, dones, infos = venv.step(np.array([0, 0]))
    assert dones.all()
    np.testing.assert_array_equal(obs["count"], [0, 0])
    assert infos[0]["terminal_observation"]["count"] == 2

    venv = _dummy(2, env_cls=TupleCounterEnv)
    obs = venv.reset()
    assert isinstance(obs, tuple) and obs[0].shape == (2, 1) and obs[1].shape == (2,)


def test_dummy_vec_env_rejects_shared_instances_and_env_objects():
    env = CounterEnv()
    with pytest.raises(ValueError, match="same instance"):
        DummyVecEnv([lambda: env] * 2)
    with pytest.raises(TypeError, match="functions that return environments"):
        DummyVecEnv([env])


# ---------------------------------------------------------------- wrappers and helpers


def test_running_mean_std_matches_numpy():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(n, 4)) for n in (1, 7, 50)]
    rms = RunningMeanStd(epsilon=0.0, shape=(4,))
    rms.count = 0.0
    for batch in batches:
        rms.update(batch)
    data = np.concatenate(batches)
    np.testing.assert_allclose(rms.mean, data.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(rms.var, data.var(axis=0), rtol=1e-12)
    assert rms.count == len(data) and rms.mean.dtype == np.float64

    other = RunningMeanStd(shape=(4,))
    other.update(batches[0])
    merged = other.copy()
    extra = RunningMeanStd(epsilon=0.0, shape=(4,))
    extra.count = 0.0
    extra.update(batches[1])
    merged.combine(extra)
    reference = other.copy()
    reference.update(batches[1])
    np.testing.assert_allclose(merged.mean, reference.mean)
    np.testing.assert_allclose(merged.var, reference.var)


def _rms_reference(samples: np.ndarray, epsilon: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the samples plus the prior pseudo-sample (mean 0, var 1, count epsilon)."""
    samples = np.asarray(samples, dtype=np.float64)
    n = len(samples)
    mean = samples.sum(axis=0) / (n + epsilon)
    m2 = ((samples - mean) ** 2).sum(axis=0) + epsilon * 1.0 + epsilon * mean**2
    return mean, m2 / (n + epsilon)


def test_vec_normalize_statistics_against_numpy():
    gamma = 0.9
    venv = VecNormalize(_dummy(2, ep_length=3), gamma=gamma, clip_obs=1e6, clip_reward=1e6)
    venv.seed(1)
    venv.reset()
    raw_obs = [venv.get_original_obs()]
    returns = np.zeros(2)
    all_returns = []
    rng = np.random.default_rng(0)
    for _ in range(10):
        actions = rng.integers(0, 3, size=2)
        obs, rewards, dones, infos = venv.step(actions)
        raw_rewards = venv.get_original_reward()
        raw_obs.append(venv.get_original_obs())
        returns = returns * gamma + raw_rewards
        all_returns.append(returns.copy())
        returns[dones] = 0

        # Normalized with the statistics that include this step
        obs_mean, obs_var = _rms_reference(np.concatenate(raw_obs))
        np.testing.assert_allclose(obs, (raw_obs[-1] - obs_mean) / np.sqrt(obs_var + 1e-8), rtol=1e-5)
        assert obs.dtype == np.float32
        ret_mean, ret_var = _rms_reference(np.concatenate(all_returns))
        np.testing.assert_allclose(venv.ret_rms.var, ret_var, rtol=1e-10)
        np.testing.assert_allclose(rewards, raw_rewards / np.sqrt(ret_var + 1e-8), rtol=1e-6)
        for i in np.flatnonzero(dones):
            # The raw terminal observation is the previous one plus one step; normalized like the others
            raw_terminal = raw_obs[-2][i] + 1
            expected = (raw_terminal - obs_mean) / np.sqrt(obs_var + 1e-8)
            np.testing.assert_allclose(infos[i]["terminal_observation"], expected, rtol=1e-5)
            np.testing.assert_allclose(venv.unnormalize_obs(infos[i]["terminal_observation"]), raw_terminal, rtol=1e-5)
        # The discounted return restarts at each episode end
        np.testing.assert_array_equal(venv.returns[dones], 0.0)
    obs_mean, obs_var = _rms_reference(np.concatenate(raw_obs))
    np.testing.assert_allclose(venv.obs_rms.mean, obs_mean, rtol=1e-10)
    np.testing.assert_allclose(venv.obs_rms.var, obs_var, rtol=1e-10)
    np.testing.assert_allclose(venv.ret_rms.mean, ret_mean, rtol=1e-10)


def test_vec_normalize_training_false_and_clipping():
    venv = VecNormalize(_dummy(2), training=False, clip_obs=0.5, norm_reward=False)
    obs = venv.reset()
    assert venv.obs_rms.count == pytest.approx(1e-4)
    np.testing.assert_allclose(obs, np.clip(venv.get_original_obs(), -0.5, 0.5))
    _, rewards, _, _ = venv.step(np.array([1, 2]))
    np.testing.assert_array_equal(rewards, venv.get_original_reward())
    assert venv.ret_rms.count == pytest.approx(1e-4)
    np.testing.assert_allclose(venv.normalize_reward(np.array([4.0])), [4.0])
    assert venv.unnormalize_reward(np.array([4.0]))[0] == 4.0


def test_vec_normalize_dict_keys_and_errors():
    venv = VecNormalize(_dummy(2, env_cls=DictCounterEnv), norm_obs_keys=["vec"])
    obs = venv.reset()
    assert set(venv.obs_rms) == {"vec"}
    np.testing.assert_array_equal(obs["count"], [0, 0])
    assert obs["vec"].dtype == np.float32
    with pytest.raises(ValueError, match="only supports `gym.spaces.Box`"):
        VecNormalize(_dummy(2, env_cls=DictCounterEnv))
    with pytest.raises(ValueError, match="only supports"):
        VecNormalize(_dummy(2, env_cls=TupleCounterEnv))
    with pytest.raises(ValueError, match="norm_obs_keys"):
        VecNormalize(_dummy(2), norm_obs_keys=["vec"])


def test_vec_normalize_save_load_round_trip(tmp_path):
    venv = VecNormalize(_dummy(2), gamma=0.95, clip_obs=7.0)
    venv.reset()
    for _ in range(5):
        venv.step(np.array([1, 0]))
    path = tmp_path / "sub" / "vecnormalize.pkl"
    venv.save(path)
    assert os.listdir(path.parent) == ["vecnormalize.pkl"]  # no temporary file left behind
    venv.save(str(path))  # overwrite in place

    loaded = VecNormalize.load(str(path), _dummy(2))
    np.testing.assert_array_equal(loaded.obs_rms.mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(loaded.obs_rms.var, venv.obs_rms.var)
    assert loaded.obs_rms.count == venv.obs_rms.count
    np.testing.assert_array_equal(loaded.ret_rms.var, venv.ret_rms.var)
    assert (loaded.gamma, loaded.clip_obs, loaded.training, loaded.num_envs) == (0.95, 7.0, True, 2)
    np.testing.assert_array_equal(loaded.returns, np.zeros(2))
    obs = np.array([[3.0], [40.0]], dtype=np.float32)
    np.testing.assert_array_equal(loaded.normalize_obs(obs), venv.normalize_obs(obs))
    loaded.reset()
    loaded.step(np.array([0, 0]))

    with pytest.raises(ValueError, match="same shape"):
        VecNormalize.load(path, DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    with pytest.raises(ValueError, match="already initialized"):
        loaded.set_venv(_dummy(2))


def test_vec_normalize_loads_stable_baselines3_files(tmp_path):
    # A file as SB3 writes it names SB3's classes; protocol 0 keeps the names as plain text lines
    venv = VecNormalize(_dummy(2))
    venv.reset()
    data = pickle.dumps(venv, protocol=0)
    data = data.replace(b"sbx_fast.common.vec_env.vec_normalize", b"stable_baselines3.common.vec_env.vec_normalize")
    data = data.replace(b"sbx_fast.common.running_mean_std", b"stable_baselines3.common.running_mean_std")
    assert b"sbx_fast" not in data
    path = tmp_path / "sb3_vecnormalize.pkl"
    path.write_bytes(data)
    with pytest.raises(ValueError, match="allow_pickle=True"):  # a pickle: only on request (tests/test_loading_safety.py)
        VecNormalize.load(path, _dummy(2))
    loaded = VecNormalize.load(path, _dummy(2), allow_pickle=True)
    assert isinstance(loaded.obs_rms, RunningMeanStd)
    np.testing.assert_array_equal(loaded.obs_rms.mean, venv.obs_rms.mean)


def test_wrapper_attribute_lookup_and_unwrapping():
    base = _dummy(2)
    monitor = VecMonitor(base)
    norm = VecNormalize(monitor)
    assert norm.envs is base.envs  # found in the DummyVecEnv below
    assert norm.episode_count == 0  # found in the VecMonitor
    assert norm.unwrapped is base
    assert unwrap_vec_normalize(norm) is norm
    assert unwrap_vec_wrapper(norm, VecMonitor) is monitor
    assert is_vecenv_wrapped(norm, VecMonitor) and not is_vecenv_wrapped(base, VecMonitor)
    assert unwrap_vec_normalize(base) is None
    with pytest.raises(AttributeError):
        _ = norm.no_such_attribute
    norm.seed(3)
    norm.reset()
    # The reset infos come from the env that did the resets
    assert norm.reset_infos is base.reset_infos
    assert norm.reset_infos[0]["start"] == CounterEnv().reset(seed=3)[1]["start"]
    with pytest.raises(TypeError, match="vectorized environment"):
        VecNormalize(CounterEnv())


def test_sync_envs_normalization():
    train_env = VecNormalize(_dummy(2))
    eval_env = VecNormalize(_dummy(2), training=False)
    train_env.reset()
    train_env.step(np.array([2, 2]))
    sync_envs_normalization(train_env, eval_env)
    np.testing.assert_array_equal(eval_env.obs_rms.mean, train_env.obs_rms.mean)
    assert eval_env.obs_rms is not train_env.obs_rms
    with pytest.raises(ValueError, match="eval env"):
        sync_envs_normalization(train_env, _dummy(2))


def test_vec_monitor(tmp_path):
    venv = VecMonitor(_dummy(2, ep_length=2), filename=str(tmp_path / "vec"), info_keywords=("t",))
    venv.reset()
    _, _, _, infos = venv.step(np.array([0, 1]))
    assert "episode" not in infos[0]
    _, _, dones, infos = venv.step(np.array([0, 1]))
    assert dones.all()
    assert infos[0]["episode"]["r"] == pytest.approx(1 + 2) and infos[1]["episode"]["r"] == pytest.approx(2 + 3)
    assert infos[0]["episode"]["l"] == 2 and infos[0]["episode"]["t"] >= 0
    assert venv.episode_count == 2
    venv.close()
    lines = (tmp_path / "vec.monitor.csv").read_text().splitlines()
    assert lines[0].startswith('#{"t_start": ') and lines[1] == "r,l,t,t"
    assert len(lines) == 4

    with pytest.warns(UserWarning, match="already wrapped with a `Monitor`"):
        VecMonitor(DummyVecEnv([lambda: Monitor(CounterEnv())]))


def test_is_vec_env_like_and_foreign_vec_envs():
    assert is_vec_env_like(_dummy(1))
    assert is_vec_env_like(ForeignVecEnv())
    assert not is_vec_env_like(CounterEnv())
    assert not is_vec_env_like(DummyVecEnv)
    assert not is_vec_env_like(object())
    # Our wrappers accept a foreign VecEnv through its interface alone
    norm = VecNormalize(VecMonitor(ForeignVecEnv()))
    obs = norm.reset()
    assert obs.shape == (2, 1)
    norm.step(np.array([0, 0]))
    _, _, dones, infos = norm.step(np.array([0, 0]))
    assert dones.all() and infos[0]["episode"]["l"] == 2
    assert "terminal_observation" in infos[0]
    assert isinstance(norm, VecEnv) and isinstance(norm, VecEnvWrapper)


def test_cloudpickle_wrapper_round_trip():
    wrapped = pickle.loads(pickle.dumps(CloudpickleWrapper(lambda x: x + 1)))
    assert wrapped.var(1) == 2


# ---------------------------------------------------------------- make_vec_env


def test_make_vec_env(tmp_path):
    assert make_vec_env_from_vec_env is make_vec_env
    venv = make_vec_env(
        "CartPole-v1",
        n_envs=2,
        seed=3,
        monitor_dir=str(tmp_path),
        wrapper_class=gym.wrappers.TimeLimit,
        wrapper_kwargs={"max_episode_steps": 5},
    )
    assert isinstance(venv, DummyVecEnv) and venv.num_envs == 2
    assert venv.env_is_wrapped(Monitor) == [True, True]
    assert all(is_wrapped(env, gym.wrappers.TimeLimit) for env in venv.envs)
    assert venv.render_mode == "rgb_array"
    first = venv.reset()
    same = make_vec_env("CartPole-v1", n_envs=2, seed=3).reset()
    np.testing.assert_array_equal(first, same)
    for _ in range(5):
        _, _, dones, infos = venv.step(np.array([1, 1]))
    # The wrapper is applied after (outside) the Monitor, as in SB3: the Monitor does not see this time-out
    assert dones.all() and all(info["TimeLimit.truncated"] and "episode" not in info for info in infos)
    venv.close()
    assert sorted(os.listdir(tmp_path)) == ["0.monitor.csv", "1.monitor.csv"]

    custom = make_vec_env(CounterEnv, n_envs=3, start_index=2, env_kwargs={"ep_length": 4})
    assert custom.get_attr("ep_length") == [4, 4, 4]
    with pytest.raises(TypeError, match="env id"):
        make_vec_env(3)


# ---------------------------------------------------------------- SubprocVecEnv


def _assert_same_step(dummy_result, subproc_result):
    (obs_d, rew_d, done_d, infos_d), (obs_s, rew_s, done_s, infos_s) = dummy_result, subproc_result
    np.testing.assert_array_equal(obs_d, obs_s)
    np.testing.assert_array_equal(rew_d, rew_s)
    np.testing.assert_array_equal(done_d, done_s)
    assert rew_s.dtype == rew_d.dtype == np.float32
    for info_d, info_s in zip(infos_d, infos_s, strict=True):
        assert info_d.keys() == info_s.keys()
        if "terminal_observation" in info_d:
            np.testing.assert_array_equal(info_d["terminal_observation"], info_s["terminal_observation"])


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
def test_subproc_vec_env_matches_dummy(env_id):
    dummy = make_vec_env(env_id, n_envs=2, seed=5)
    subproc = make_vec_env(env_id, n_envs=2, seed=5, vec_env_cls=SubprocVecEnv)
    try:
        assert subproc.observation_space == dummy.observation_space and subproc.action_space == dummy.action_space
        assert subproc.render_mode == "rgb_array"
        np.testing.assert_array_equal(dummy.reset(), subproc.reset())
        action_space = dummy.action_space
        action_space.seed(0)
        n_dones = 0
        for _ in range(40 if env_id == "CartPole-v1" else 5):
            actions = np.array([action_space.sample() for _ in range(2)])
            dummy_result = dummy.step(actions)
            subproc.step_async(actions)
            _assert_same_step(dummy_result, subproc.step_wait())
            n_dones += int(dummy_result[2].sum())
        if env_id == "CartPole-v1":
            assert n_dones > 0  # auto-resets happened, and matched
            assert subproc.env_is_wrapped(Monitor) == [True, True]
            assert subproc.get_attr("gravity") == [9.8, 9.8]
            subproc.set_attr("gravity", 5.0, indices=1)
            assert subproc.get_attr("gravity") == [9.8, 5.0]
            assert subproc.env_method("get_total_steps", indices=[0]) == [40]
            with pytest.raises(AttributeError):
                subproc.get_attr("no_such_attribute")
            # The pipes are still in sync after an error
            subproc.seed(11)
            dummy.seed(11)
            np.testing.assert_array_equal(dummy.reset(), subproc.reset())
            assert len(subproc.reset_infos) == 2
    finally:
        subproc.close()
        dummy.close()
    subproc.close()  # closing twice is fine
