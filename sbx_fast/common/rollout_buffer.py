"""The on-policy rollout buffer: host numpy storage for one rollout of ``n_steps`` vec-env steps.

Unlike Stable-Baselines3's ``RolloutBuffer`` it stores only what the envs produced (observations,
actions, rewards, episode starts, and the terminal observations of truncated episodes). The values,
log-probabilities, GAE advantages and returns are computed from them inside PPO's compiled training
call, with the parameters that collected the rollout, in one batched pass: the per-step policy call
then returns the actions alone.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.preprocessing import obs_storage_spec


class RolloutData(NamedTuple):
    """One rollout, time-major: every array has leading axes (n_steps, n_envs).

    :param observations: observations the actions were taken at (a dict of arrays for Dict spaces).
    :param actions: actions as sampled (Box: unclipped), shape (n_steps, n_envs, *action_shape).
    :param rewards: rewards, float32.
    :param episode_starts: 1.0 where the observation is the first of an episode.
    :param timeout_observations: terminal observation where an episode was truncated at that step (zeros elsewhere).
    :param timeouts: 1.0 where an episode was truncated at that step (its reward gets gamma * V(terminal obs)).
    """

    observations: Any
    actions: np.ndarray
    rewards: np.ndarray
    episode_starts: np.ndarray
    timeout_observations: Any
    timeouts: np.ndarray


def _zeros(spec: Any, lead: tuple[int, ...]) -> Any:
    if isinstance(spec, dict):
        return {key: _zeros(sub, lead) for key, sub in spec.items()}
    shape, dtype = spec
    return np.zeros((*lead, *shape), dtype)


def action_storage(action_space: gym.Space) -> tuple[tuple[int, ...], np.dtype]:
    """(shape, dtype) of one stored action: float32 for Box, int32 for the discrete spaces.

    :param action_space: the action space.
    :return: shape and dtype.
    """
    if isinstance(action_space, spaces.Box):
        return tuple(action_space.shape), np.dtype(np.float32)
    if isinstance(action_space, spaces.Discrete):
        return (), np.dtype(np.int32)
    return tuple(np.atleast_1d(action_space.shape)), np.dtype(np.int32)


class RolloutBuffer:
    """Storage for one rollout (SB3's constructor arguments).

    :param buffer_size: steps per env (``n_steps``).
    :param observation_space: the observation space.
    :param action_space: the action space.
    :param device: accepted for SB3 compatibility.
    :param gae_lambda: GAE's lambda (used by the algorithm's compiled call).
    :param gamma: discount (used by the algorithm's compiled call).
    :param n_envs: number of parallel envs.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: gym.Space,
        action_space: gym.Space,
        device: str = "auto",
        gae_lambda: float = 1.0,
        gamma: float = 0.99,
        n_envs: int = 1,
    ) -> None:
        if buffer_size < 1:
            raise SbxFastInputError(f"The rollout buffer needs buffer_size >= 1, got {buffer_size}")
        self.buffer_size = int(buffer_size)
        self.observation_space = observation_space
        self.action_space = action_space
        self.device = device
        self.gae_lambda = gae_lambda
        self.gamma = gamma
        self.n_envs = int(n_envs)
        self._obs_spec = obs_storage_spec(observation_space)
        self._action_spec = action_storage(action_space)
        self.reset()

    def reset(self) -> None:
        """Empty the buffer (the arrays are reused)."""
        lead = (self.buffer_size, self.n_envs)
        if not hasattr(self, "observations"):
            self.observations = _zeros(self._obs_spec, lead)
            self.timeout_observations = _zeros(self._obs_spec, lead)
            shape, dtype = self._action_spec
            self.actions = np.zeros((*lead, *shape), dtype)
            self.rewards = np.zeros(lead, np.float32)
            self.episode_starts = np.zeros(lead, np.float32)
        self.timeouts = np.zeros(lead, np.float32)
        self.pos = 0
        self.full = False

    def size(self) -> int:
        """:return: the number of steps (per env) stored."""
        return self.buffer_size if self.full else self.pos

    def add(
        self,
        obs: Any,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: Any = None,
        log_prob: Any = None,
    ) -> None:
        """Store one vec-env step.

        :param obs: observations the actions were taken at, shape (n_envs, ...) (a dict for Dict spaces).
        :param action: actions, shape (n_envs, *action_shape).
        :param reward: rewards (already including time-out bootstrapping if the caller did it), shape (n_envs,).
        :param episode_start: whether ``obs`` starts an episode, shape (n_envs,).
        :param value: ignored (computed in the training call); accepted for SB3 compatibility.
        :param log_prob: ignored (computed in the training call); accepted for SB3 compatibility.
        """
        if self.full:
            raise SbxFastInputError("The rollout buffer is full: call reset() before adding a new rollout")
        pos = self.pos
        if isinstance(self.observations, dict):
            for key, store in self.observations.items():
                store[pos] = obs[key]
        else:
            self.observations[pos] = obs
        self.actions[pos] = np.asarray(action).reshape(self.actions.shape[1:])
        self.rewards[pos] = reward
        self.episode_starts[pos] = episode_start
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def add_timeout(self, env_index: int, terminal_obs: Any) -> None:
        """Mark the last added step of env ``env_index`` as truncated, with its terminal observation.

        :param env_index: which env.
        :param terminal_obs: the observation the episode ended in (before the automatic reset).
        """
        pos = self.pos - 1
        self.timeouts[pos, env_index] = 1.0
        if isinstance(self.timeout_observations, dict):
            for key, store in self.timeout_observations.items():
                store[pos, env_index] = terminal_obs[key]
        else:
            self.timeout_observations[pos, env_index] = terminal_obs

    def data(self) -> RolloutData:
        """:return: the full rollout (arrays are views, valid until the next rollout)."""
        if not self.full:
            raise SbxFastInputError(f"The rollout is incomplete: {self.pos} of {self.buffer_size} steps stored")
        return RolloutData(
            self.observations, self.actions, self.rewards, self.episode_starts, self.timeout_observations, self.timeouts
        )


class DictRolloutBuffer(RolloutBuffer):
    """:class:`RolloutBuffer` for Dict observation spaces (SB3's name; the base class handles both)."""

    def __init__(self, buffer_size: int, observation_space: spaces.Dict, action_space: gym.Space, *args, **kwargs) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise SbxFastInputError(f"DictRolloutBuffer needs a Dict observation space, got {observation_space}")
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)
