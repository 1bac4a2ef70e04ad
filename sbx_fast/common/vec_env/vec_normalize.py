"""Running normalization of observations and rewards of a VecEnv."""

from __future__ import annotations

import inspect
import os
import pickle
from copy import deepcopy
from typing import Any

import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SaveFileError, SbxFastInputError
from sbx_fast.common.running_mean_std import RunningMeanStd
from sbx_fast.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn, VecEnvWrapper
from sbx_fast.common.vec_env.util import is_image_space

# Files written by Stable-Baselines3's VecNormalize.save() name its classes; they load as ours.
_SB3_MODULES = {
    "stable_baselines3.common.vec_env.vec_normalize": "sbx_fast.common.vec_env.vec_normalize",
    "stable_baselines3.common.running_mean_std": "sbx_fast.common.running_mean_std",
}


class _Unpickler(pickle.Unpickler):
    """Unpickler that maps Stable-Baselines3's VecNormalize and RunningMeanStd to sbx_fast's."""

    def find_class(self, module: str, name: str) -> Any:
        if name in ("VecNormalize", "RunningMeanStd"):
            module = _SB3_MODULES.get(module, module)
        return super().find_class(module, name)


def _check_shape_equal(space1: spaces.Space, space2: spaces.Space) -> None:
    """Raise an error (AssertionError and ValueError, as SB3 asserts) if two spaces differ in their keys or Box shapes."""
    if isinstance(space1, spaces.Dict):
        if not isinstance(space2, spaces.Dict):
            raise SbxFastInputError(f"The observation spaces must be of the same type, got {space1} and {space2}")
        if space1.spaces.keys() != space2.spaces.keys():
            raise SbxFastInputError(
                f"The observation spaces must have the same keys, got {list(space1.spaces)} and {list(space2.spaces)}"
            )
        for key in space1.spaces:
            _check_shape_equal(space1.spaces[key], space2.spaces[key])
    elif isinstance(space1, spaces.Box) and space1.shape != space2.shape:
        raise SbxFastInputError(f"The observation spaces must have the same shape, got {space1.shape} and {space2.shape}")


class VecNormalize(VecEnvWrapper):
    """
    A moving average, normalizing wrapper for vectorized environment.
    has support for saving/loading moving average,

    Observations become ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` with
    the running statistics ``obs_rms``; rewards are divided by the running standard deviation
    (``ret_rms``) of the discounted return ``R_t = gamma * R_{t-1} + r_t`` (reset to 0 when an
    episode ends), then clipped to ``clip_reward``. Statistics are updated only when
    ``training`` is True.

    :param venv: the vectorized environment to wrap
    :param training: Whether to update or not the moving average
    :param norm_obs: Whether to normalize observation or not (default: True)
    :param norm_reward: Whether to normalize rewards or not (default: True)
    :param clip_obs: Max absolute value for observation
    :param clip_reward: Max value absolute for discounted reward
    :param gamma: discount factor
    :param epsilon: To avoid division by zero
    :param norm_obs_keys: Which keys from observation dict to normalize.
        If not specified, all keys will be normalized.
    """

    obs_spaces: dict[str, spaces.Space]
    old_obs: np.ndarray | dict[str, np.ndarray]

    def __init__(
        self,
        venv: VecEnv,
        training: bool = True,
        norm_obs: bool = True,
        norm_reward: bool = True,
        clip_obs: float = 10.0,
        clip_reward: float = 10.0,
        gamma: float = 0.99,
        epsilon: float = 1e-8,
        norm_obs_keys: list[str] | None = None,
    ):
        VecEnvWrapper.__init__(self, venv)

        self.norm_obs = norm_obs
        self.norm_obs_keys = norm_obs_keys
        if self.norm_obs:
            self._sanity_checks()

            if isinstance(self.observation_space, spaces.Dict):
                # A copy: the wrapped env's own space is left as it is
                self.observation_space = deepcopy(self.observation_space)
                self.obs_spaces = self.observation_space.spaces
                self.obs_rms = {key: RunningMeanStd(shape=self.obs_spaces[key].shape) for key in self.norm_obs_keys}  # type: ignore[union-attr]
                # Normalized images are no longer uint8 images: policies must not rescale them by 255
                for key in self.obs_rms:
                    if is_image_space(self.obs_spaces[key]):
                        self.observation_space.spaces[key] = spaces.Box(
                            low=-clip_obs, high=clip_obs, shape=self.obs_spaces[key].shape, dtype=np.float32
                        )
            else:
                self.obs_rms = RunningMeanStd(shape=self.observation_space.shape)
                if is_image_space(self.observation_space):
                    self.observation_space = spaces.Box(
                        low=-clip_obs, high=clip_obs, shape=self.observation_space.shape, dtype=np.float32
                    )

        self.ret_rms = RunningMeanStd(shape=())
        self.clip_obs = clip_obs
        self.clip_reward = clip_reward
        # Returns: discounted rewards
        self.returns = np.zeros(self.num_envs)
        self.gamma = gamma
        self.epsilon = epsilon
        self.training = training
        self.norm_reward = norm_reward
        self.old_obs = np.array([])
        self.old_reward = np.array([])

    def _sanity_checks(self) -> None:
        """
        Check the observations that are going to be normalized are of the correct type (spaces.Box).
        """
        if isinstance(self.observation_space, spaces.Dict):
            # By default, we normalize all keys
            if self.norm_obs_keys is None:
                self.norm_obs_keys = list(self.observation_space.spaces.keys())
            for obs_key in self.norm_obs_keys:
                if obs_key not in self.observation_space.spaces:
                    raise ValueError(
                        f"norm_obs_keys has the key {obs_key!r}, which is not in the observation space "
                        f"(keys: {list(self.observation_space.spaces)})."
                    )
                if not isinstance(self.observation_space.spaces[obs_key], spaces.Box):
                    raise ValueError(
                        f"VecNormalize only supports `gym.spaces.Box` observation spaces but {obs_key} "
                        f"is of type {self.observation_space.spaces[obs_key]}. "
                        "You should probably explicitly pass the observation keys "
                        " that should be normalized via the `norm_obs_keys` parameter."
                    )

        elif isinstance(self.observation_space, spaces.Box):
            if self.norm_obs_keys is not None:
                raise ValueError("`norm_obs_keys` param is applicable only with `gym.spaces.Dict` observation spaces")

        else:
            raise ValueError(
                "VecNormalize only supports `gym.spaces.Box` and `gym.spaces.Dict` observation spaces, "
                f"not {self.observation_space}"
            )

    def __getstate__(self) -> dict[str, Any]:
        """
        Gets state for pickling.

        Excludes self.venv, as in general VecEnv's may not be pickleable."""
        state = self.__dict__.copy()
        # these attributes are not pickleable
        del state["venv"]
        del state["class_attributes"]
        # these attributes depend on the above and so we would prefer not to pickle
        del state["returns"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """
        Restores pickled state.

        User must call set_venv() after unpickling before using.

        :param state:"""
        # Backward compatibility
        if "norm_obs_keys" not in state and isinstance(state["observation_space"], spaces.Dict):
            state["norm_obs_keys"] = list(state["observation_space"].spaces.keys())
        # Files from SB3 hold the reset infos as a plain attribute
        if "reset_infos" in state:
            state["_own_reset_infos"] = state.pop("reset_infos")
        self.__dict__.update(state)
        assert "venv" not in state
        self.venv = None  # type: ignore[assignment]

    def set_venv(self, venv: VecEnv) -> None:
        """
        Sets the vector environment to wrap to venv.

        Also sets attributes derived from this such as `num_env`.

        :param venv:
        """
        if self.venv is not None:
            raise ValueError("Trying to set venv of already initialized VecNormalize wrapper.")
        self.venv = venv
        self.num_envs = venv.num_envs
        self.class_attributes = dict(inspect.getmembers(self.__class__))
        self.render_mode = getattr(venv, "render_mode", None)

        # Check that the observation_space shape match
        _check_shape_equal(self.observation_space, venv.observation_space)
        self.returns = np.zeros(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        """
        Apply sequence of actions to sequence of environments
        actions -> (observations, rewards, dones)

        where ``dones`` is a boolean vector indicating whether each element is new.
        """
        obs, rewards, dones, infos = self.venv.step_wait()
        assert isinstance(obs, (np.ndarray, dict))  # for mypy
        self.old_obs = obs
        self.old_reward = rewards

        if self.training and self.norm_obs:
            self._update_obs_rms(obs)

        obs = self.normalize_obs(obs)

        if self.training:
            self._update_reward(rewards)
        rewards = self.normalize_reward(rewards)

        # Normalize the terminal observations
        for idx, done in enumerate(dones):
            if not done:
                continue
            if "terminal_observation" in infos[idx]:
                # Kept raw too: clipping makes the normalized one impossible to undo exactly.
                infos[idx]["original_terminal_observation"] = infos[idx]["terminal_observation"]
                infos[idx]["terminal_observation"] = self.normalize_obs(infos[idx]["terminal_observation"])

        self.returns[dones] = 0
        return obs, rewards, dones, infos

    def _update_obs_rms(self, obs: np.ndarray | dict[str, np.ndarray]) -> None:
        """Update the observation statistics with a batch of observations."""
        if isinstance(obs, dict) and isinstance(self.obs_rms, dict):
            for key in self.obs_rms:
                self.obs_rms[key].update(obs[key])
        else:
            self.obs_rms.update(obs)

    def _update_reward(self, reward: np.ndarray) -> None:
        """Update reward normalization statistics."""
        self.returns = self.returns * self.gamma + reward
        self.ret_rms.update(self.returns)

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        """
        Helper to normalize observation.
        :param obs:
        :param obs_rms: associated statistics
        :return: normalized observation
        """
        return np.clip((obs - obs_rms.mean) / np.sqrt(obs_rms.var + self.epsilon), -self.clip_obs, self.clip_obs)

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        """
        Helper to unnormalize observation.
        :param obs:
        :param obs_rms: associated statistics
        :return: unnormalized observation
        """
        return (obs * np.sqrt(obs_rms.var + self.epsilon)) + obs_rms.mean

    def normalize_obs(self, obs: np.ndarray | dict[str, np.ndarray]) -> np.ndarray | dict[str, np.ndarray]:
        """
        Normalize observations using this VecNormalize's observations statistics.
        Calling this method does not update statistics.

        :param obs: a batch of observations (or one observation), array or dict of arrays
        :return: the normalized observations, in float32
        """
        # Avoid modifying by reference the original object
        obs_ = deepcopy(obs)
        if self.norm_obs:
            if isinstance(obs, dict) and isinstance(self.obs_rms, dict):
                # Only normalize the specified keys
                for key in self.obs_rms:
                    obs_[key] = self._normalize_obs(obs[key], self.obs_rms[key]).astype(np.float32)  # type: ignore[index]
            else:
                assert isinstance(self.obs_rms, RunningMeanStd)
                obs_ = self._normalize_obs(obs, self.obs_rms).astype(np.float32)  # type: ignore[arg-type]
        return obs_

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        """
        Normalize rewards using this VecNormalize's rewards statistics.
        Calling this method does not update statistics.

        :param reward: the rewards
        :return: the normalized rewards
        """
        if self.norm_reward:
            reward = np.clip(reward / np.sqrt(self.ret_rms.var + self.epsilon), -self.clip_reward, self.clip_reward)
        return np.asarray(reward).astype(np.float32)  # float32 as SB3's (the statistics are float64)

    def unnormalize_obs(self, obs: np.ndarray | dict[str, np.ndarray]) -> np.ndarray | dict[str, np.ndarray]:
        """
        Undo :meth:`normalize_obs` (exactly, for values that were not clipped).

        :param obs: normalized observations
        :return: the observations in the env's scale
        """
        # Avoid modifying by reference the original object
        obs_ = deepcopy(obs)
        if self.norm_obs:
            if isinstance(obs, dict) and isinstance(self.obs_rms, dict):
                for key in self.obs_rms:
                    obs_[key] = self._unnormalize_obs(obs[key], self.obs_rms[key])  # type: ignore[index]
            else:
                assert isinstance(self.obs_rms, RunningMeanStd)
                obs_ = self._unnormalize_obs(obs, self.obs_rms)  # type: ignore[arg-type]
        return obs_

    def unnormalize_reward(self, reward: np.ndarray) -> np.ndarray:
        """
        Undo :meth:`normalize_reward` (exactly, for values that were not clipped).

        :param reward: normalized rewards
        :return: the rewards in the env's scale
        """
        if self.norm_reward:
            return reward * np.sqrt(self.ret_rms.var + self.epsilon)
        return reward

    def get_original_obs(self) -> np.ndarray | dict[str, np.ndarray]:
        """
        Returns an unnormalized version of the observations from the most recent
        step or reset.
        """
        return deepcopy(self.old_obs)

    def get_original_reward(self) -> np.ndarray:
        """
        Returns an unnormalized version of the rewards from the most recent step.
        """
        return self.old_reward.copy()

    def reset(self) -> VecEnvObs:
        """
        Reset all environments
        :return: first observation of the episode
        """
        obs = self.venv.reset()
        assert isinstance(obs, (np.ndarray, dict))
        self.old_obs = obs
        self.returns = np.zeros(self.num_envs)
        if self.training and self.norm_obs:
            self._update_obs_rms(obs)
        return self.normalize_obs(obs)

    @staticmethod
    def load(load_path: str | os.PathLike, venv: VecEnv, allow_pickle: bool = False) -> VecNormalize:
        """
        Loads a saved VecNormalize object.

        Files written by :meth:`save` hold data only. Pickled files (sbx_fast 0.1's, and
        Stable-Baselines3's ``VecNormalize.save()``, which load without stable_baselines3 installed)
        load only with ``allow_pickle=True``: unpickling runs code stored in the file.

        :param load_path: the path to load from.
        :param venv: the VecEnv to wrap.
        :param allow_pickle: also load pickled files (trusted files only; see SECURITY.md).
        :return: the VecNormalize, wrapping ``venv``
        """
        from sbx_fast.common.vec_env.vec_normalize_file import is_pickle, load_vec_normalize, pickle_refused

        with open(load_path, "rb") as file_handler:
            try:
                pickled = is_pickle(file_handler)
            except SbxFastInputError as e:
                raise type(e)(f"{load_path}: {e}") from None
            if not pickled:
                return load_vec_normalize(file_handler, os.fspath(load_path), venv, VecNormalize, _check_shape_equal)
            if not allow_pickle:
                raise pickle_refused(os.fspath(load_path))
            try:
                vec_normalize = _Unpickler(file_handler).load()
            except Exception as e:
                raise SaveFileError(f"{load_path} is damaged (truncated or corrupt pickle): {type(e).__name__}: {e}") from None
        if not isinstance(vec_normalize, VecNormalize):
            raise TypeError(f"{load_path} does not hold a VecNormalize object, but a {type(vec_normalize).__name__}.")
        vec_normalize.set_venv(venv)
        return vec_normalize

    def save(self, save_path: str | os.PathLike) -> None:
        """
        Save current VecNormalize object with
        all running statistics and settings (e.g. clip_obs), as data (JSON in a zip, never a pickle).

        The file is written to a temporary file first, then moved in place, so that a crash
        never leaves a truncated file behind.

        :param save_path: The path to save to
        """
        from sbx_fast.common.vec_env.vec_normalize_file import save_vec_normalize

        save_vec_normalize(self, save_path)
