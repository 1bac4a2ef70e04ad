"""CnnPolicy (NatureCNN in flax, SB3's image handling): the extractor's shapes and SB3's parameter count, and DQN
learning from pixels on a small image env, with a save/load round trip (issue 30)."""

from __future__ import annotations

import gymnasium as gym
import jax
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.nets.cnn import FeatureExtractor, NatureCNN, feature_layout


def _n_params(variables) -> int:
    return sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(variables))


def test_nature_cnn_has_sb3s_parameter_count() -> None:
    # SB3's NatureCNN on (4, 84, 84): conv 4->32 8x8, 32->64 4x4, 64->64 3x3, linear 3136->512 (torch counts)
    expected = (4 * 32 * 64 + 32) + (32 * 64 * 16 + 64) + (64 * 64 * 9 + 64) + (3136 * 512 + 512)
    variables = NatureCNN(512).init(jax.random.PRNGKey(0), np.zeros((1, 4, 84, 84), np.float32))
    assert _n_params(variables) == expected
    out = NatureCNN(512).apply(variables, np.ones((3, 4, 84, 84), np.float32))
    assert out.shape == (3, 512) and bool((out >= 0).all())


def test_layout_of_images_and_dicts() -> None:
    image = spaces.Box(0, 255, (3, 40, 40), np.uint8)
    assert feature_layout(image) == ((3 * 40 * 40, (3, 40, 40)),)
    mixed = spaces.Dict({"img": image, "vec": spaces.Box(-1, 1, (5,))})
    layout = feature_layout(mixed)
    assert layout == ((4800, (3, 40, 40)), (5, None))
    extractor = FeatureExtractor(layout, cnn_output_dim=16)
    variables = extractor.init(jax.random.PRNGKey(0), np.zeros((2, 4805), np.float32))
    assert extractor.apply(variables, np.zeros((2, 4805), np.float32)).shape == (2, 21) == (2, extractor.output_dim())
    with pytest.raises(AssertionError, match="only with images"):
        feature_layout(spaces.Box(-1, 1, (5,)))
    with pytest.raises(AssertionError, match="channel-first"):
        feature_layout(spaces.Box(0, 255, (40, 40, 3), np.uint8))
    assert feature_layout(spaces.Box(-1, 1, (1, 36, 36)), normalize_images=False) == ((1296, (1, 36, 36)),)


class PixelBandit(gym.Env):
    """One-step episodes: a 36x36 channel-last image, bright on the left or the right half; reward 1 for the action
    naming the bright half (a policy must read the pixels)."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0, 255, (36, 36, 1), np.uint8)
        self.action_space = spaces.Discrete(2)
        self.side = 0

    def _obs(self) -> np.ndarray:
        img = np.zeros((36, 36, 1), np.uint8)
        img[:, self.side * 18 : (self.side + 1) * 18] = 255
        return img

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.side = int(self.np_random.integers(2))
        return self._obs(), {}

    def step(self, action):
        return self._obs(), float(int(action) == self.side), True, False, {}


@pytest.mark.expensive
def test_dqn_cnn_learns_from_pixels_and_round_trips(tmp_path) -> None:
    from sbx_fast import DQN
    from sbx_fast.common.vec_env import VecTransposeImage, is_vecenv_wrapped

    kwargs = dict(learning_starts=100, buffer_size=2000, target_update_interval=100, exploration_fraction=0.3)
    policy_kwargs = dict(net_arch=[32], features_extractor_kwargs=dict(features_dim=32))
    model = DQN("CnnPolicy", PixelBandit(), seed=0, learning_rate=1e-3, policy_kwargs=policy_kwargs, **kwargs)
    assert is_vecenv_wrapped(model.get_env(), VecTransposeImage)
    assert model.observation_space.shape == (1, 36, 36)
    model.learn(1500)
    env = PixelBandit()
    env.reset(seed=1)
    images = []
    for side in (0, 1) * 10:
        env.side = side
        images.append(np.transpose(env._obs(), (2, 0, 1)))
    actions, _ = model.predict(np.stack(images), deterministic=True)
    assert (actions == np.array([0, 1] * 10)).mean() >= 0.9
    model.save(tmp_path / "dqn_cnn")
    loaded = DQN.load(tmp_path / "dqn_cnn")
    np.testing.assert_array_equal(loaded.predict(np.stack(images), deterministic=True)[0], actions)


def test_cnn_policy_refuses_non_images() -> None:
    from sbx_fast import DQN

    with pytest.raises(SbxFastInputError, match="only with images"):
        DQN("CnnPolicy", "CartPole-v1")
