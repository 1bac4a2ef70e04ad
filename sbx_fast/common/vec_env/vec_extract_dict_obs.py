"""SB3's ``common.vec_env.vec_extract_dict_obs``: a VecEnv wrapper that keeps one entry of Dict observations."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn, VecEnvWrapper

__all__ = ["VecExtractDictObs"]


class VecExtractDictObs(VecEnvWrapper):
    """The observations (and terminal observations) become their entry ``key``.

    :param venv: the vectorized environment (Dict observations).
    :param key: the entry kept.
    """

    def __init__(self, venv: VecEnv, key: str) -> None:
        if not isinstance(venv.observation_space, spaces.Dict):
            raise SbxFastInputError(f"VecExtractDictObs can only be used with Dict obs space, not {venv.observation_space}")
        if key not in venv.observation_space.spaces:
            raise SbxFastInputError(f"VecExtractDictObs: key {key!r} is not one of {list(venv.observation_space.spaces)}")
        self.key = key
        super().__init__(venv=venv, observation_space=venv.observation_space.spaces[key])

    def reset(self) -> np.ndarray:
        """Reset all environments.

        :return: the entry ``key`` of the reset observations.
        """
        return self.venv.reset()[self.key]  # type: ignore[index]

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = info["terminal_observation"][self.key]
        return obs[self.key], reward, done, infos  # type: ignore[index]
