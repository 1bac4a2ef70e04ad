"""Small shared types, with Stable-Baselines3's names."""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum
from typing import Any, NamedTuple, Protocol, SupportsFloat, Union

import gymnasium as gym
import numpy as np

from sbx_fast.common._compat import TORCH_TENSORS, missing_names

GymEnv = Union[gym.Env, "VecEnv"]  # noqa: F821  (a VecEnv from sbx_fast.common.vec_env, or SB3's)
GymObs = tuple | dict[str, Any] | np.ndarray | int
GymResetReturn = tuple[GymObs, dict]
GymStepReturn = tuple[GymObs, float, bool, bool, dict]
AtariResetReturn = tuple[np.ndarray, dict[str, Any]]
AtariStepReturn = tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]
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


class PolicyPredictor(Protocol):
    """Anything with SB3's ``predict`` (a model or its policy), e.g. what ``evaluate_policy`` takes."""

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Get the policy action from an observation (and optional hidden state).

        :param observation: the input observation
        :param state: the last hidden states (None for policies without memory)
        :param episode_start: which envs start a new episode (resets the hidden states)
        :param deterministic: return deterministic actions
        :return: the model's action and the next hidden state
        """


_REPLAY_SAMPLES = (
    "it is a named tuple of torch tensors; sbx_fast samples its minibatches inside the compiled training step, "
    "as sbx_fast.common.buffers.Transitions of JAX arrays"
)
_ROLLOUT_SAMPLES = (
    "it is a named tuple of torch tensors; PPO's minibatches are made inside its compiled training step from "
    "sbx_fast.common.rollout_buffer.RolloutData"
)

__getattr__ = missing_names(
    __name__,
    {
        "ReplayBufferSamples": _REPLAY_SAMPLES,
        "DictReplayBufferSamples": _REPLAY_SAMPLES,
        "RolloutBufferSamples": _ROLLOUT_SAMPLES,
        "DictRolloutBufferSamples": _ROLLOUT_SAMPLES,
        "OptimizerStateDict": (
            "it is a torch optimizer's state_dict; sbx_fast's optimizer states are optax pytrees, saved with the model"
        ),
        "PyTorchObs": TORCH_TENSORS,
        "TensorDict": TORCH_TENSORS,
    },
)
