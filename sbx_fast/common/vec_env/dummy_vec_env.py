"""Several environments stepped one after the other in the current process."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn
from sbx_fast.common.vec_env.util import (
    copy_obs,
    copy_obs_dict,
    dict_to_obs,
    get_env_attr,
    is_wrapped,
    obs_space_info,
    set_env_attr,
)


def _make_envs(env_fns: Sequence[Callable[[], gym.Env]], vec_env_name: str) -> list[gym.Env]:
    """Call each env function, with clear errors for the usual mistakes."""
    if not isinstance(env_fns, (list, tuple)):
        raise TypeError(f"{vec_env_name} expects a list of functions that return environments, got {type(env_fns).__name__}.")
    if len(env_fns) == 0:
        raise ValueError(f"{vec_env_name} needs at least one environment function, got an empty list.")
    envs = []
    for env_fn in env_fns:
        if isinstance(env_fn, gym.Env) or not callable(env_fn):
            raise TypeError(
                f"{vec_env_name} expects functions that return environments, got {type(env_fn).__name__}. "
                "Pass `lambda: env` or, better, a function that makes a new env at every call."
            )
        envs.append(env_fn())
    return envs


class DummyVecEnv(VecEnv):
    """
    Creates a simple vectorized wrapper for multiple environments, calling each environment in sequence on the current
    Python process. This is useful for computationally simple environment such as ``CartPole-v1``,
    as the overhead of multiprocess or multithread outweighs the environment computation time.
    This can also be used for RL methods that
    require a vectorized environment, but that you want a single environments to train with.

    :param env_fns: a list of functions
        that return environments to vectorize
    :raises ValueError: If the same environment instance is passed as the output of two or more different env_fn.
    """

    actions: np.ndarray

    def __init__(self, env_fns: list[Callable[[], gym.Env]]):
        self.envs = _make_envs(env_fns, "DummyVecEnv")
        if len({id(env.unwrapped) for env in self.envs}) != len(self.envs):
            raise ValueError(
                "You tried to create multiple environments, but the function to create them returned the same instance "
                "instead of creating different objects. "
                "You are probably using `make_vec_env(lambda: env)` or `DummyVecEnv([lambda: env] * n_envs)`. "
                "You should replace `lambda: env` by a `make_env` function that "
                "creates a new instance of the environment at every call "
                "(using `gym.make()` for instance)."
            )
        env = self.envs[0]
        super().__init__(len(env_fns), env.observation_space, env.action_space)
        self.keys, shapes, dtypes = obs_space_info(env.observation_space)

        self.buf_obs = {key: np.zeros((self.num_envs, *shapes[key]), dtype=dtypes[key]) for key in self.keys}
        self.buf_dones = np.zeros((self.num_envs,), dtype=bool)
        self.buf_rews = np.zeros((self.num_envs,), dtype=np.float32)
        self.buf_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self.metadata = env.metadata

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        for env_idx in range(self.num_envs):
            obs, self.buf_rews[env_idx], terminated, truncated, self.buf_infos[env_idx] = self.envs[env_idx].step(
                self.actions[env_idx]
            )
            # The SB3 VecEnv API has one `done`; a time-out that is not also a termination is flagged
            # so that algorithms can bootstrap from the final observation
            self.buf_dones[env_idx] = terminated or truncated
            self.buf_infos[env_idx]["TimeLimit.truncated"] = truncated and not terminated

            if self.buf_dones[env_idx]:
                # Copied before reset(), which may write into the env's own observation buffer
                self.buf_infos[env_idx]["terminal_observation"] = copy_obs(obs)
                obs, self.reset_infos[env_idx] = self.envs[env_idx].reset()
            self._save_obs(env_idx, obs)
        # Fresh dicts for the caller; the env made new ones at this step anyway
        infos = [dict(info) for info in self.buf_infos]
        return self._obs_from_buf(), np.copy(self.buf_rews), np.copy(self.buf_dones), infos

    def reset(self) -> VecEnvObs:
        for env_idx in range(self.num_envs):
            maybe_options = {"options": self._options[env_idx]} if self._options[env_idx] else {}
            obs, self.reset_infos[env_idx] = self.envs[env_idx].reset(seed=self._seeds[env_idx], **maybe_options)
            self._save_obs(env_idx, obs)
        # Seeds and options are used once
        self._reset_seeds()
        self._reset_options()
        return self._obs_from_buf()

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if not self._renders_images():
            return [None for _ in self.envs]
        return [env.render() for env in self.envs]  # type: ignore[misc]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """
        Gym environment rendering. If there are multiple environments then
        they are tiled together in one image via ``VecEnv.render()``.

        :param mode: The rendering type.
        """
        return super().render(mode=mode)

    def _save_obs(self, env_idx: int, obs: Any) -> None:
        for key in self.keys:
            value = obs if key is None else obs[key]
            expected = self.buf_obs[key].shape[1:]
            # numpy would silently broadcast e.g. a (1,) observation into a (3,) buffer: check first.
            if np.shape(value) != expected:
                where = "" if key is None else f" for key {key!r}"
                raise SbxFastInputError(
                    f"Env {env_idx} returned an observation of shape {np.shape(value)}{where}, but its observation_space "
                    f"{self.observation_space} has shape {expected}. Fix the env or its observation_space "
                    "(sbx_fast.common.env_checker.check_env finds such bugs)."
                )
            self.buf_obs[key][env_idx] = value

    def _obs_from_buf(self) -> VecEnvObs:
        return dict_to_obs(self.observation_space, copy_obs_dict(self.buf_obs))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Return attribute from vectorized environment (see base class)."""
        return [get_env_attr(env_i, attr_name) for env_i in self._get_target_envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set attribute inside vectorized environments (see base class)."""
        for env_i in self._get_target_envs(indices):
            set_env_attr(env_i, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call instance methods of vectorized environments."""
        return [get_env_attr(env_i, method_name)(*method_args, **method_kwargs) for env_i in self._get_target_envs(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Check if worker environments are wrapped with a given wrapper"""
        return [is_wrapped(env_i, wrapper_class) for env_i in self._get_target_envs(indices)]

    def _get_target_envs(self, indices: VecEnvIndices) -> list[gym.Env]:
        return [self.envs[i] for i in self._get_indices(indices)]
