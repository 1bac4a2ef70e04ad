"""SB3's ``common.vec_env.vec_transpose``: channel-last images (H, W, C) become channel-first (C, H, W).

The algorithms wrap an env with channel-last image observations (or Dict ones with such entries) in it, as SB3
does, so that the CNN policies always read channel-first images (``skip=True`` turns it into a no-op).
"""

from __future__ import annotations

from copy import deepcopy
from typing import Any

import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn, VecEnvWrapper
from sbx_fast.common.vec_env.util import is_image_space, is_image_space_channels_first

__all__ = ["VecTransposeImage"]


class VecTransposeImage(VecEnvWrapper):
    """Re-order the channels of image observations from HxWxC to CxHxW.

    :param venv: the vectorized environment (image or Dict observations).
    :param skip: do nothing (the channel heuristic can be wrong, e.g. for a 3x3 image with 4 channels).
    """

    def __init__(self, venv: VecEnv, skip: bool = False) -> None:
        space = venv.observation_space
        if not (is_image_space(space) or isinstance(space, spaces.Dict)):
            raise SbxFastInputError(f"The observation space must be an image or dictionary observation space, got {space}")
        self.skip = skip
        if skip:
            super().__init__(venv)
            return
        if isinstance(space, spaces.Dict):
            self.image_space_keys: list[str] = []
            observation_space: spaces.Space = deepcopy(space)
            for key, sub in observation_space.spaces.items():  # type: ignore[attr-defined]
                if is_image_space(sub):
                    self.image_space_keys.append(key)
                    observation_space.spaces[key] = self.transpose_space(sub, key)  # type: ignore[attr-defined]
        else:
            observation_space = self.transpose_space(space)  # type: ignore[arg-type]
        super().__init__(venv, observation_space=observation_space)

    @staticmethod
    def transpose_space(observation_space: spaces.Box, key: str = "") -> spaces.Box:
        """The channel-first form of a channel-last image space.

        :param observation_space: a channel-last image space.
        :param key: its key in a Dict space (for the error message).
        :return: the transposed space.
        """
        if not is_image_space(observation_space):
            raise SbxFastInputError("The observation space must be an image")
        if is_image_space_channels_first(observation_space):
            raise SbxFastInputError(f"The observation space {key} must follow the channel last convention")
        height, width, channels = observation_space.shape
        return spaces.Box(low=0, high=255, shape=(channels, height, width), dtype=observation_space.dtype)  # type: ignore[arg-type]

    @staticmethod
    def transpose_image(image: np.ndarray) -> np.ndarray:
        """HxWxC -> CxHxW, for one image or a batch (N, H, W, C).

        :param image: the image(s).
        :return: the transposed image(s) (a view).
        """
        if len(image.shape) == 3:
            return np.transpose(image, (2, 0, 1))
        return np.transpose(image, (0, 3, 1, 2))

    def transpose_observations(self, observations: np.ndarray | dict[str, Any]) -> np.ndarray | dict[str, Any]:
        """The observations with their images transposed (a Dict observation is copied, not changed in place).

        :param observations: a batch of observations, or one terminal observation.
        :return: the transposed observations.
        """
        if self.skip:
            return observations
        if isinstance(observations, dict):
            observations = deepcopy(observations)
            for key in self.image_space_keys:
                observations[key] = self.transpose_image(observations[key])
            return observations
        return self.transpose_image(observations)

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        for idx in np.flatnonzero(dones):
            if "terminal_observation" in infos[idx]:
                infos[idx]["terminal_observation"] = self.transpose_observations(infos[idx]["terminal_observation"])
        return self.transpose_observations(observations), rewards, dones, infos  # type: ignore[arg-type]

    def reset(self) -> np.ndarray | dict[str, Any]:
        """Reset all environments.

        :return: the transposed reset observations.
        """
        return self.transpose_observations(self.venv.reset())  # type: ignore[arg-type]

    def close(self) -> None:
        self.venv.close()


def maybe_transpose_env(env: VecEnv, verbose: int = 0) -> VecEnv:
    """``env`` wrapped in :class:`VecTransposeImage` where its images (or Dict entries) are channel-last and it is
    not wrapped yet, as SB3's algorithms do.

    :param env: the (vectorized) environment.
    :param verbose: 1 prints that the env was wrapped.
    :return: the env, wrapped where needed.
    """
    wrapper: Any = env
    while isinstance(wrapper, VecEnvWrapper):
        if isinstance(wrapper, VecTransposeImage):
            return env
        wrapper = wrapper.venv
    space = env.observation_space
    subspaces = space.spaces.values() if isinstance(space, spaces.Dict) else [space]
    if any(is_image_space(sub) and not is_image_space_channels_first(sub) for sub in subspaces):
        if verbose >= 1:
            print("Wrapping the env in a VecTransposeImage.")
        return VecTransposeImage(env)
    return env
