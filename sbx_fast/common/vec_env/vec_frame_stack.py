"""SB3's ``common.vec_env.vec_frame_stack``: a VecEnv wrapper that stacks the last observations of each env."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper
from sbx_fast.common.vec_env.stacked_observations import StackedObservations

__all__ = ["VecFrameStack"]


class VecFrameStack(VecEnvWrapper):
    """Frame stacking of a vectorized environment (designed for images; see :class:`StackedObservations`).

    :param venv: the vectorized environment to wrap (Box or Dict observations).
    :param n_stack: number of observations stacked.
    :param channels_order: "first" or "last" (the axis stacked over); None stacks channel-first images on their first
        axis and everything else on its last. For a Dict space, a dict of these per key.
    """

    def __init__(self, venv: VecEnv, n_stack: int, channels_order: str | Mapping[str, str] | None = None) -> None:
        if not isinstance(venv.observation_space, (spaces.Box, spaces.Dict)):
            raise SbxFastInputError(
                "VecFrameStack only works with gym.spaces.Box and gym.spaces.Dict observation spaces, "
                f"got {venv.observation_space}"
            )
        self.stacked_obs = StackedObservations(venv.num_envs, n_stack, venv.observation_space, channels_order)
        super().__init__(venv, observation_space=self.stacked_obs.stacked_observation_space)

    def step_wait(self) -> tuple[np.ndarray | dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict[str, Any]]]:
        observations, rewards, dones, infos = self.venv.step_wait()
        observations, infos = self.stacked_obs.update(observations, dones, infos)  # type: ignore[arg-type]
        return observations, rewards, dones, infos

    def reset(self) -> np.ndarray | dict[str, np.ndarray]:
        """Reset all environments and clear the stacks.

        :return: the stacked reset observations.
        """
        return self.stacked_obs.reset(self.venv.reset())  # type: ignore[arg-type]
