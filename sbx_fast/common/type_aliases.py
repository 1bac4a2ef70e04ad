"""Small shared types, with Stable-Baselines3's names."""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum
from typing import Any, NamedTuple, Union

import gymnasium as gym
import numpy as np

GymEnv = Union[gym.Env, "VecEnv"]  # noqa: F821  (a VecEnv from sbx_fast.common.vec_env, or SB3's)
GymObs = tuple | dict[str, Any] | np.ndarray | int
Schedule = Callable[[float], float]
MaybeCallback = Any  # None, a callback, a list of callbacks, or a function(locals, globals) -> bool


class TrainFrequencyUnit(Enum):
    """Unit of ``train_freq``: train every n env steps or every n episodes."""

    STEP = "step"
    EPISODE = "episode"


class TrainFreq(NamedTuple):
    """How often to train: every ``frequency`` units."""

    frequency: int
    unit: TrainFrequencyUnit


class RolloutReturn(NamedTuple):
    """What one call of ``collect_rollouts`` gathered."""

    episode_timesteps: int
    n_episodes: int
    continue_training: bool
