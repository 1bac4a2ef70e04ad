"""VecFrameStack / StackedObservations, VecTransposeImage, VecExtractDictObs and SimpleMultiObsEnv: SB3's behaviour
(issue 30), checked against hand-computed stacks (and against SB3 itself where it is installed, ``-m bench``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.envs import FakeImageEnv, SimpleMultiObsEnv
from sbx_fast.common.vec_env import (
    DummyVecEnv,
    StackedObservations,
    VecExtractDictObs,
    VecFrameStack,
    VecTransposeImage,
)


class CountingEnv(gym.Env):
    """Observation = [t, t] (float32), episodes of ``length`` steps (terminated)."""

    def __init__(self, length: int = 3) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.length, self.t = length, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.full(2, self.t, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.full(2, self.t, np.float32), 0.0, self.t >= self.length, False, {}


def test_frame_stack_shifts_and_clears_on_done() -> None:
    env = VecFrameStack(DummyVecEnv([CountingEnv]), n_stack=3)
    assert env.observation_space.shape == (6,)
    np.testing.assert_array_equal(env.reset(), [[0, 0, 0, 0, 0, 0]])
    obs, _, _, _ = env.step(np.zeros(1, int))
    np.testing.assert_array_equal(obs, [[0, 0, 0, 0, 1, 1]])
    obs, _, _, _ = env.step(np.zeros(1, int))
    np.testing.assert_array_equal(obs, [[0, 0, 1, 1, 2, 2]])
    obs, _, dones, infos = env.step(np.zeros(1, int))  # t=3 ends the episode; the new one starts at 0
    assert dones[0]
    np.testing.assert_array_equal(infos[0]["terminal_observation"], [1, 1, 2, 2, 3, 3])
    np.testing.assert_array_equal(obs, [[0, 0, 0, 0, 0, 0]])


def test_frame_stack_images_channel_axis() -> None:
    first = FakeImageEnv(screen_height=8, screen_width=8, n_channels=1, channel_first=True)
    last = FakeImageEnv(screen_height=8, screen_width=8, n_channels=3, channel_first=False)
    assert VecFrameStack(DummyVecEnv([lambda: first]), 4).observation_space.shape == (4, 8, 8)
    assert VecFrameStack(DummyVecEnv([lambda: last]), 4).observation_space.shape == (8, 8, 12)
    assert VecFrameStack(DummyVecEnv([lambda: last]), 2, channels_order="first").observation_space.shape == (16, 8, 3)
    with pytest.raises(AssertionError, match="channels_order"):
        VecFrameStack(DummyVecEnv([lambda: last]), 2, channels_order="middle")
    with pytest.raises(TypeError, match="can't be a dict"):
        StackedObservations(1, 2, last.observation_space, {"a": "first"})


def test_frame_stack_dict_and_extract() -> None:
    env = DummyVecEnv([lambda: SimpleMultiObsEnv(random_start=False)])
    stacked = VecFrameStack(env, 2, channels_order={"vec": "last", "img": "last"})
    assert stacked.observation_space["vec"].shape == (10,) and stacked.observation_space["img"].shape == (64, 64, 2)
    obs = stacked.reset()
    assert obs["img"].shape == (1, 64, 64, 2) and not obs["img"][..., 0].any()
    vec_only = VecExtractDictObs(DummyVecEnv([lambda: SimpleMultiObsEnv(random_start=False)]), "vec")
    assert vec_only.observation_space == spaces.Box(0, 1, (5,), np.float64)
    assert vec_only.reset().shape == (1, 5)
    with pytest.raises(AssertionError, match="not one of"):
        VecExtractDictObs(DummyVecEnv([lambda: SimpleMultiObsEnv()]), "rgb")


def test_transpose_image_dict_and_box() -> None:
    env = VecTransposeImage(DummyVecEnv([lambda: SimpleMultiObsEnv(random_start=False)]))
    assert env.observation_space["img"].shape == (1, 64, 64) and env.image_space_keys == ["img"]
    raw = DummyVecEnv([lambda: SimpleMultiObsEnv(random_start=False)])
    np.random.seed(0)
    a = VecTransposeImage(raw).reset()
    np.testing.assert_array_equal(a["img"][0, 0], raw.reset()["img"][0, ..., 0])
    box = VecTransposeImage(DummyVecEnv([lambda: FakeImageEnv(screen_height=6, screen_width=5, n_channels=3)]))
    assert box.observation_space.shape == (3, 6, 5) and box.reset().shape == (1, 3, 6, 5)
    with pytest.raises(AssertionError, match="channel last"):
        VecTransposeImage(box)


def test_simple_multi_obs_env_walks_to_the_goal() -> None:
    np.random.seed(3)
    env = SimpleMultiObsEnv(random_start=False)
    obs, _ = env.reset()
    assert env.observation_space.contains(obs)
    # 0 -> right 1 -> right 2 -> right 3 -> down 7 -> down 11 -> down 15 (the goal)
    rewards = []
    for action in (2, 2, 2, 1, 1, 1):
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
    assert terminated and not truncated and info["got_to_end"] and env.state == 15
    assert rewards == [-0.1] * 5 + [1.0]
    env.reset()
    env.step(3)  # up from 0: a wall, no move
    assert env.state == 0
    continuous = SimpleMultiObsEnv(random_start=False, discrete_actions=False, channel_last=False)
    continuous.reset()
    continuous.step(np.array([0.0, 0.9, 0.1, 0.0]))  # argmax 1: down
    assert continuous.state == 4 and continuous.observation_space["img"].shape == (1, 64, 64)


@pytest.mark.bench
def test_frame_stack_matches_sb3() -> None:
    sb3_vec = pytest.importorskip("stable_baselines3.common.vec_env")
    ours = VecFrameStack(DummyVecEnv([lambda: CountingEnv(4), lambda: CountingEnv(2)]), 3)
    theirs = sb3_vec.VecFrameStack(sb3_vec.DummyVecEnv([lambda: CountingEnv(4), lambda: CountingEnv(2)]), 3)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    for _ in range(6):
        a, _, da, ia = ours.step(np.zeros(2, int))
        b, _, db, ib = theirs.step(np.zeros(2, int))
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            if "terminal_observation" in y:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
