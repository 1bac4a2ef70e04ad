"""Bad input gets a clear error (SB3's exception types) instead of silent nonsense or a raw exception (issue 25,
items 4-6)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import PPO, SAC
from sbx_fast.common.callbacks import CheckpointCallback
from sbx_fast.common.monitor import Monitor
from sbx_fast.common.utils import as_schedule, check_learning_rate

PPO_TINY = dict(n_steps=16, batch_size=16, n_epochs=1, policy_kwargs=dict(net_arch=[8]))


class SpacesEnv(gym.Env):
    def __init__(self, observation_space=None, action_space=None, reward_shape=()) -> None:
        self.observation_space = observation_space or spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = action_space or spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.reward_shape = reward_shape
        self.actions: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        self.actions.append(np.asarray(action))
        reward = np.zeros(self.reward_shape) if self.reward_shape else 0.0
        return self.observation_space.sample(), reward, False, len(self.actions) % 20 == 0, {}


# -- item 4: an action dimension with low == high ---------------------------------------------------------


def test_constant_action_dimension_is_the_constant(tiny_kwargs):
    space = spaces.Box(np.array([-1.0, 0.5], np.float32), np.array([1.0, 0.5], np.float32))
    env = SpacesEnv(action_space=space)
    with np.errstate(all="raise"):  # no 0 / 0 anywhere
        model = SAC("MlpPolicy", env, **tiny_kwargs).learn(40)
        action, _ = model.predict(np.zeros(3, np.float32), deterministic=True)
        scaled = model.policy.scale_action(np.array([[0.3, 0.5]], np.float32))
    assert np.all(np.isfinite(action)) and action[1] == 0.5 and -1.0 <= action[0] <= 1.0
    np.testing.assert_allclose(scaled, [[0.3, 0.0]], atol=1e-6)
    assert all(np.isfinite(a).all() and a.ravel()[1] == 0.5 for a in env.actions)


# -- item 5: silent errors ----------------------------------------------------------------------------------


def test_learning_rate_schedule_negative_between_its_ends_is_refused(tiny_kwargs):
    def dips(progress: float) -> float:
        return 1e-3 * (abs(progress - 0.5) * 2) - 1e-4  # 1e-3 at both ends, negative around the middle

    with pytest.raises(ValueError, match=r"learning_rate .*>= 0.*progress_remaining=0\.5"):
        SAC("MlpPolicy", SpacesEnv(), learning_rate=dips, **tiny_kwargs)
    with pytest.raises(AssertionError, match="learning_rate"):
        check_learning_rate(as_schedule(lambda p: float("nan")))
    check_learning_rate(as_schedule(lambda p: 3e-4 * p))  # reaches 0 at the end: allowed


@pytest.mark.parametrize("kwargs", [dict(clip_range=-0.2), dict(clip_range=0.0), dict(clip_range=lambda p: p - 0.5)])
def test_ppo_clip_range_must_be_positive(kwargs):
    with pytest.raises(ValueError, match="clip_range must be a finite number > 0"):
        PPO("MlpPolicy", SpacesEnv(), **kwargs, **PPO_TINY)


@pytest.mark.parametrize("value", [7, -1, 2.7, 4])
def test_discrete_observation_out_of_range_in_a_dict(tiny_kwargs, value):
    space = spaces.Dict({"a": spaces.Discrete(4), "b": spaces.Box(-1.0, 1.0, (2,), np.float32)})
    model = SAC("MultiInputPolicy", SpacesEnv(observation_space=space), **tiny_kwargs)
    model.predict({"a": 3, "b": np.zeros(2, np.float32)})  # in range
    with pytest.raises(ValueError, match=r"key 'a'.*not in Discrete\(4\)"):
        model.predict({"a": value, "b": np.zeros(2, np.float32)})


def test_discrete_and_multidiscrete_observations_out_of_range(tiny_kwargs):
    model = PPO("MlpPolicy", SpacesEnv(observation_space=spaces.MultiDiscrete([3, 4])), **PPO_TINY)
    model.predict(np.array([2, 3]))
    with pytest.raises(ValueError, match="MultiDiscrete"):
        model.predict(np.array([3, 0]))
    model = PPO("MlpPolicy", SpacesEnv(observation_space=spaces.Discrete(3, start=1)), **PPO_TINY)
    model.predict(3)
    with pytest.raises(ValueError, match="Discrete"):
        model.predict(0)


def test_multi_input_policy_with_a_box_observation_is_refused(tiny_kwargs):
    with pytest.raises(ValueError, match="MultiInputPolicy.*MlpPolicy"):
        SAC("MultiInputPolicy", SpacesEnv(), **tiny_kwargs)


# -- item 6: raw exceptions -----------------------------------------------------------------------------------


def test_predict_on_an_empty_batch_gives_an_empty_action_array(tiny_kwargs):
    model = SAC("MlpPolicy", SpacesEnv(), **tiny_kwargs)
    actions, state = model.predict(np.zeros((0, 3), np.float32))
    assert actions.shape == (0, 1) and actions.dtype == np.float32 and state is None


def test_checkpoint_callback_save_freq_zero(tmp_path):
    with pytest.raises(ValueError, match="save_freq must be an int >= 1"):
        CheckpointCallback(save_freq=0, save_path=str(tmp_path))


def test_monitor_reward_of_shape_2():
    env = Monitor(SpacesEnv(reward_shape=(2,)))
    env.reset()
    with pytest.raises(ValueError, match=r"reward must be one number.*shape \(2,\)"):
        env.step(np.zeros(1, np.float32))


@pytest.mark.parametrize("cls", [SAC, PPO])
def test_model_without_env(cls):
    with pytest.raises(ValueError, match="needs an environment.*env=None is only for load"):
        cls("MlpPolicy", None)


@pytest.mark.filterwarnings("ignore:os.fork")
def test_subproc_worker_killed_while_idle():
    from sbx_fast.common.vec_env import SubprocVecEnv

    env = SubprocVecEnv([SpacesEnv, SpacesEnv], start_method="fork")
    try:
        env.reset()
        env.processes[0].kill()
        env.processes[0].join()
        time.sleep(0.1)
        with pytest.raises(RuntimeError, match="worker process died"):
            for _ in range(3):  # the first send may still reach the pipe's buffer; the answer never comes
                env.step(np.zeros((2, 1), np.float32))
    finally:
        env.close()


def test_cli_log_folder_is_a_file(tmp_path):
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("x")
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "sbx_fast",
            "train",
            "--algo",
            "sac",
            "--env",
            "Pendulum-v1",
            "--timesteps",
            "10",
            "--log-folder",
            str(not_a_folder),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "--log-folder" in result.stderr


def test_clip_range_may_reach_zero_at_the_end_only():
    """rl-zoo3's ``lin_0.2`` clip range is 0 at progress_remaining 0 (SB3 accepts it); 0 before the end is refused."""
    from sbx_fast.common.utils import LinearSchedule, check_schedule

    check_schedule(LinearSchedule(0.2, 0.0, 1.0), "clip_range", strictly_positive=True)
    with pytest.raises(ValueError, match="clip_range must be a finite number > 0"):
        check_schedule(LinearSchedule(0.2, 0.0, 0.5), "clip_range", strictly_positive=True)
