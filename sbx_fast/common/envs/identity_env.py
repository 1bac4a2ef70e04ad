"""SB3's ``common.envs.identity_env``: small test environments whose optimal policy is known.

``IdentityEnv`` and its variants reward repeating the observation as the action (1 for a match, else 0); their
episodes end by truncation after ``ep_length`` steps. ``FakeImageEnv`` returns random uint8 images and reward 0
(a shape check for image pipelines). All are plain gymnasium envs, usable with any algorithm.
"""

from __future__ import annotations

from typing import Any, Generic, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

T = TypeVar("T", int, np.ndarray)

__all__ = ["FakeImageEnv", "IdentityEnv", "IdentityEnvBox", "IdentityEnvMultiBinary", "IdentityEnvMultiDiscrete", "T"]


class IdentityEnv(gym.Env, Generic[T]):
    """Observation and action spaces are the same; reward 1 when the action equals the observation.

    :param dim: size of the Discrete space (when ``space`` is not given).
    :param space: the observation and action space (overrides ``dim``).
    :param ep_length: steps per episode (then truncated).
    """

    def __init__(self, dim: int | None = None, space: spaces.Space | None = None, ep_length: int = 100) -> None:
        if space is None:
            if dim is None:
                dim = 1
            space = spaces.Discrete(dim)
        else:
            assert dim is None, "arguments for both 'dim' and 'space' provided: at most one allowed"
        self.action_space = self.observation_space = space
        self.ep_length = ep_length
        self.current_step = 0
        self.num_resets = -1  # becomes 0 with the reset below (as SB3's: a state exists before the first reset())
        self.state: Any = None
        self.reset()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[T, dict]:
        if seed is not None:
            super().reset(seed=seed)
            self.action_space.seed(seed)
        self.current_step = 0
        self.num_resets += 1
        self._choose_next_state()
        return self.state, {}

    def step(self, action: T) -> tuple[T, float, bool, bool, dict[str, Any]]:
        reward = self._get_reward(action)
        self._choose_next_state()
        self.current_step += 1
        return self.state, reward, False, self.current_step >= self.ep_length, {}

    def _choose_next_state(self) -> None:
        self.state = self.action_space.sample()

    def _get_reward(self, action: T) -> float:
        return 1.0 if np.all(self.state == action) else 0.0

    def render(self, mode: str = "human") -> None:
        pass


class IdentityEnvBox(IdentityEnv[np.ndarray]):
    """A Box(low, high, (1,)) identity: reward 1 when the action is within ``eps`` of the observation.

    :param low: lower bound.
    :param high: upper bound.
    :param eps: tolerance of a match.
    :param ep_length: steps per episode.
    """

    def __init__(self, low: float = -1.0, high: float = 1.0, eps: float = 0.05, ep_length: int = 100) -> None:
        super().__init__(ep_length=ep_length, space=spaces.Box(low=low, high=high, shape=(1,), dtype=np.float32))
        self.eps = eps

    def _get_reward(self, action: np.ndarray) -> float:
        return 1.0 if np.all(np.abs(np.asarray(action) - self.state) <= self.eps) else 0.0


class IdentityEnvMultiDiscrete(IdentityEnv[np.ndarray]):
    """A MultiDiscrete([dim, dim]) identity.

    :param dim: size of each of the two discrete dimensions.
    :param ep_length: steps per episode.
    """

    def __init__(self, dim: int = 1, ep_length: int = 100) -> None:
        super().__init__(ep_length=ep_length, space=spaces.MultiDiscrete([dim, dim]))


class IdentityEnvMultiBinary(IdentityEnv[np.ndarray]):
    """A MultiBinary(dim) identity.

    :param dim: number of binary dimensions.
    :param ep_length: steps per episode.
    """

    def __init__(self, dim: int = 1, ep_length: int = 100) -> None:
        super().__init__(ep_length=ep_length, space=spaces.MultiBinary(dim))


class FakeImageEnv(gym.Env):
    """Random uint8 images as observations, reward 0, episodes of 10 steps (truncated).

    :param action_dim: number of discrete actions.
    :param screen_height: image height.
    :param screen_width: image width.
    :param n_channels: number of channels.
    :param discrete: Discrete(action_dim) actions, or a Box(-1, 1, (5,)) otherwise (as SB3's).
    :param channel_first: images shaped (C, H, W) instead of (H, W, C).
    """

    def __init__(
        self,
        action_dim: int = 6,
        screen_height: int = 84,
        screen_width: int = 84,
        n_channels: int = 1,
        discrete: bool = True,
        channel_first: bool = False,
    ) -> None:
        shape = (n_channels, screen_height, screen_width) if channel_first else (screen_height, screen_width, n_channels)
        self.observation_shape = shape
        self.observation_space = spaces.Box(low=0, high=255, shape=shape, dtype=np.uint8)
        self.action_space = spaces.Discrete(action_dim) if discrete else spaces.Box(-1, 1, shape=(5,), dtype=np.float32)
        self.ep_length = 10
        self.current_step = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            super().reset(seed=seed)
            self.observation_space.seed(seed)
        self.current_step = 0
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.current_step += 1
        return self.observation_space.sample(), 0.0, False, self.current_step >= self.ep_length, {}

    def render(self, mode: str = "human") -> None:
        pass
