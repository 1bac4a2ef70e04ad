"""Callbacks: SB3's call order, early stops, file names and logged keys, on a tiny fake model."""

import os
from collections import deque

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    ConvertCallback,
    EvalCallback,
    EveryNTimesteps,
    ProgressBarCallback,
    StopTrainingOnMaxEpisodes,
    StopTrainingOnNoModelImprovement,
    StopTrainingOnRewardThreshold,
)
from sbx_fast.common.logger import KVWriter, Logger
from sbx_fast.common.monitor import Monitor
from sbx_fast.common.vec_env import DummyVecEnv, VecNormalize


class FixedLengthEnv(gym.Env):
    """Episodes of ``ep_length`` steps; the reward of a step is the action's first entry."""

    def __init__(self, ep_length: int = 3):
        self.ep_length = ep_length
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Box(-10.0, 10.0, (1,), np.float32)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.full(2, self.t, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        done = self.t >= self.ep_length
        info = {"is_success": True} if done else {}
        return np.full(2, self.t, dtype=np.float32), float(np.asarray(action).reshape(-1)[0]), done, False, info


class RecordingWriter(KVWriter):
    """Keeps what each dump wrote."""

    def __init__(self):
        self.dumps: list[tuple[int, dict, dict]] = []

    def write(self, key_values, key_excluded, step=0):
        self.dumps.append((step, dict(key_values), dict(key_excluded)))

    def close(self):
        pass


class FakeModel:
    """The part of BaseAlgorithm that callbacks use, with a learn loop shaped like SB3's."""

    def __init__(self, env, n_steps: int = 4, replay_buffer: bool = True):
        self.env = env
        self.n_steps = n_steps  # steps per rollout
        self.num_timesteps = 0
        self._total_timesteps = 0
        self._num_timesteps_at_start = 0
        self.writer = RecordingWriter()
        self.logger = Logger(folder=None, output_formats=[self.writer])
        self.verbose = 0
        self.ep_info_buffer = deque(maxlen=100)
        self.replay_buffer = object() if replay_buffer else None
        self.action_value = 1.0  # what predict plays: the eval return per step
        self.saved: list[tuple[int, str]] = []

    def get_env(self):
        return self.env

    def get_vec_normalize_env(self):
        return self.env if isinstance(self.env, VecNormalize) else None

    def save(self, path: str) -> None:
        path = str(path)
        if not path.endswith(".zip"):  # as SB3's save_to_zip_file
            path += ".zip"
        with open(path, "w") as file:
            file.write("model")
        self.saved.append((self.num_timesteps, path))

    def save_replay_buffer(self, path: str) -> None:
        with open(path, "w") as file:
            file.write("buffer")

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return np.full((len(obs), 1), self.action_value, dtype=np.float32), state

    def learn(self, total_timesteps: int, callback: BaseCallback, reset_num_timesteps: bool = True) -> "FakeModel":
        if reset_num_timesteps:
            self.num_timesteps = 0
        else:
            total_timesteps += self.num_timesteps
        self._total_timesteps = total_timesteps
        self._num_timesteps_at_start = self.num_timesteps
        tb_log_name = "Fake"  # noqa: F841 (read by StopTrainingOnMaxEpisodes through locals)
        callback.init_callback(self)
        callback.on_training_start(locals(), globals())
        obs = self.env.reset()
        continue_training = True
        while continue_training and self.num_timesteps < total_timesteps:
            callback.on_rollout_start()
            for _ in range(self.n_steps):
                actions, _ = self.predict(obs)
                new_obs, rewards, dones, infos = self.env.step(actions)
                self.num_timesteps += self.env.num_envs
                callback.update_locals(locals())
                if not callback.on_step():
                    continue_training = False
                    break
                obs = new_obs
            else:
                callback.on_rollout_end()
        callback.on_training_end()
        return self


def _vec_env(n_envs: int = 1, ep_length: int = 3) -> DummyVecEnv:
    return DummyVecEnv([lambda: Monitor(FixedLengthEnv(ep_length)) for _ in range(n_envs)])


class Recorder(BaseCallback):
    """Appends (name, event) to a shared list; stops at call ``stop_at``."""

    def __init__(self, name: str, events: list, stop_at: int | None = None):
        super().__init__()
        self.name, self.events, self.stop_at = name, events, stop_at

    def _init_callback(self):
        self.events.append((self.name, "init"))

    def _on_training_start(self):
        self.events.append((self.name, "training_start"))

    def _on_rollout_start(self):
        self.events.append((self.name, "rollout_start"))

    def _on_step(self):
        self.events.append((self.name, f"step{self.n_calls}"))
        return self.stop_at is None or self.n_calls < self.stop_at

    def _on_rollout_end(self):
        self.events.append((self.name, "rollout_end"))

    def _on_training_end(self):
        self.events.append((self.name, "training_end"))


def test_callback_list_order_and_early_stop():
    events = []
    model = FakeModel(_vec_env(), n_steps=2)
    first, second = Recorder("a", events, stop_at=3), Recorder("b", events)
    model.learn(100, CallbackList([first, second]))
    assert events == [
        ("a", "init"), ("b", "init"),
        ("a", "training_start"), ("b", "training_start"),
        ("a", "rollout_start"), ("b", "rollout_start"),
        ("a", "step1"), ("b", "step1"), ("a", "step2"), ("b", "step2"),
        ("a", "rollout_end"), ("b", "rollout_end"),
        ("a", "rollout_start"), ("b", "rollout_start"),
        ("a", "step3"), ("b", "step3"),  # b still runs on the step where a asks to stop
        ("a", "training_end"), ("b", "training_end"),
    ]  # fmt: skip
    assert model.num_timesteps == 3
    assert first.num_timesteps == 3 and second.n_calls == 3
    # the loop's locals reach every callback
    assert "dones" in second.locals and second.locals["self"] is model
    assert first.training_env is model.env and first.logger is model.logger


def test_convert_callback():
    seen = []

    def stop_at_five(locals_, globals_):
        seen.append(locals_["self"].num_timesteps)
        return locals_["self"].num_timesteps < 5

    model = FakeModel(_vec_env(), n_steps=3)
    model.learn(100, ConvertCallback(stop_at_five))
    assert seen == [1, 2, 3, 4, 5] and model.num_timesteps == 5
    model.learn(6, ConvertCallback(None))
    assert model.num_timesteps == 6


def test_checkpoint_file_names(tmp_path):
    env = VecNormalize(_vec_env(n_envs=2))
    model = FakeModel(env, n_steps=2)
    callback = CheckpointCallback(
        save_freq=2, save_path=str(tmp_path / "ckpt"), name_prefix="sac", save_replay_buffer=True, save_vecnormalize=True
    )
    model.learn(8, callback)
    assert sorted(os.listdir(tmp_path / "ckpt")) == [
        "sac_4_steps.zip",
        "sac_8_steps.zip",
        "sac_replay_buffer_4_steps.pkl",
        "sac_replay_buffer_8_steps.pkl",
        "sac_vecnormalize_4_steps.pkl",
        "sac_vecnormalize_8_steps.pkl",
    ]
    # defaults: model only, prefix rl_model; no replay buffer, no VecNormalize: nothing else
    model = FakeModel(_vec_env(), n_steps=3, replay_buffer=False)
    model.learn(3, CheckpointCallback(save_freq=3, save_path=str(tmp_path / "plain"), save_replay_buffer=True))
    assert os.listdir(tmp_path / "plain") == ["rl_model_3_steps.zip"]


def test_eval_callback_writes_evaluations_and_best_model(tmp_path, capsys):
    model = FakeModel(_vec_env(), n_steps=5)
    eval_env = Monitor(FixedLengthEnv(ep_length=4))  # a plain env: wrapped in a DummyVecEnv
    callback = EvalCallback(
        eval_env, n_eval_episodes=3, eval_freq=5, log_path=str(tmp_path / "logs"), best_model_save_path=str(tmp_path / "best")
    )

    class ChangePolicy(BaseCallback):
        # eval returns per step: 1, 3, 2 -> new bests at evals 1 and 2 only
        def _on_step(self):
            self.model.action_value = {5: 3.0, 10: 2.0}.get(self.num_timesteps, self.model.action_value)
            return True

    model.learn(15, CallbackList([callback, ChangePolicy()]))

    data = np.load(tmp_path / "logs" / "evaluations.npz")
    np.testing.assert_array_equal(data["timesteps"], [5, 10, 15])
    assert data["results"].shape == (3, 3) and data["ep_lengths"].shape == (3, 3)
    np.testing.assert_allclose(data["results"][:, 0], [4.0, 12.0, 8.0])
    np.testing.assert_array_equal(data["ep_lengths"], np.full((3, 3), 4))
    assert data["successes"].shape == (3, 3) and data["successes"].all()

    assert os.listdir(tmp_path / "best") == ["best_model.zip"]
    assert [timestep for timestep, _ in model.saved] == [5, 10]
    assert callback.best_mean_reward == 12.0 and callback.last_mean_reward == 8.0
    assert "New best mean reward!" in capsys.readouterr().out

    # each evaluation is dumped at its timestep with SB3's keys
    assert [step for step, _, _ in model.writer.dumps] == [5, 10, 15]
    step, values, excluded = model.writer.dumps[1]
    assert values["eval/mean_reward"] == 12.0 and values["eval/mean_ep_length"] == 4.0
    assert values["eval/success_rate"] == 1.0 and values["time/total_timesteps"] == 10
    assert "tensorboard" in excluded["time/total_timesteps"]


def test_eval_callback_syncs_vec_normalize():
    train_env = VecNormalize(_vec_env())
    eval_env = VecNormalize(_vec_env(), training=False)
    model = FakeModel(train_env, n_steps=6)
    model.learn(6, EvalCallback(eval_env, n_eval_episodes=1, eval_freq=6, verbose=0))
    np.testing.assert_allclose(eval_env.obs_rms.mean, train_env.obs_rms.mean)
    assert train_env.obs_rms.count > 1


def test_stop_on_reward_threshold():
    model = FakeModel(_vec_env(), n_steps=2)

    class Improve(BaseCallback):
        def _on_step(self):
            self.model.action_value = self.n_calls / 2
            return True

    stop = StopTrainingOnRewardThreshold(reward_threshold=6.0, verbose=1)
    evaluation = EvalCallback(Monitor(FixedLengthEnv(4)), callback_on_new_best=stop, n_eval_episodes=1, eval_freq=2, verbose=0)
    assert stop.parent is evaluation
    # evals at calls 2, 4 see action values 1, 2: returns 4 (< 6), then 8 -> stop
    model.learn(100, CallbackList([Improve(), evaluation]))
    assert model.num_timesteps == 4
    assert evaluation.best_mean_reward == 8.0


def test_stop_on_no_model_improvement():
    model = FakeModel(_vec_env(), n_steps=3)
    stop = StopTrainingOnNoModelImprovement(max_no_improvement_evals=2, min_evals=1)
    evaluation = EvalCallback(Monitor(FixedLengthEnv(2)), callback_after_eval=stop, n_eval_episodes=1, eval_freq=3, verbose=0)
    # constant returns: eval 1 is the best; evals 2, 3 do not improve; eval 4 is one too many
    model.learn(100, evaluation)
    assert model.num_timesteps == 12
    assert stop.no_improvement_evals == 3 and stop.n_calls == 4


def test_stop_on_max_episodes():
    # 2 envs, episodes of 3 steps: 2 episodes every 3 calls; 3 per env -> 6 in all, at call 9
    model = FakeModel(_vec_env(n_envs=2, ep_length=3), n_steps=4)
    callback = StopTrainingOnMaxEpisodes(max_episodes=3, verbose=1)
    model.learn(1000, callback)
    assert callback.n_episodes == 6 and callback.n_calls == 9
    assert model.num_timesteps == 18


def test_every_n_timesteps_and_parent():
    events = []
    child = Recorder("child", events)
    callback = EveryNTimesteps(n_steps=4, callback=child)
    assert child.parent is callback
    model = FakeModel(_vec_env(n_envs=2), n_steps=5)
    model.learn(20, callback)
    # 2 timesteps per call: triggers at 4, 8, 12, 16, 20
    assert [event for _, event in events if event.startswith("step")] == [f"step{i}" for i in range(1, 6)]
    assert child.num_timesteps == 20 and callback.n_calls == 10


def test_progress_bar_total_counts_this_learn_only():
    pytest.importorskip("rich")

    class Watched(ProgressBarCallback):
        def _on_training_end(self):
            self.seen = (self.pbar.total, self.pbar.n)
            super()._on_training_end()

    model = FakeModel(_vec_env(n_envs=2), n_steps=3)
    model.learn(6, CallbackList([]))
    callback = Watched()
    model.learn(12, callback, reset_num_timesteps=False)
    assert model.num_timesteps == 18
    assert callback.seen == (12, 12)


def test_callback_before_init_fails_loudly():
    with pytest.raises(AttributeError):
        _ = Recorder("x", []).training_env
    with pytest.raises(AssertionError, match="list"):
        CallbackList((Recorder("x", []),))  # type: ignore[arg-type]
