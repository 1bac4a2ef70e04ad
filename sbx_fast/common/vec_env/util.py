"""Helpers the vec envs share: storing the observations of several envs, whatever their space (Box, Dict,
Tuple...), and reaching through an env's gymnasium wrappers (``is_wrapped``, attributes)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbx_fast.common.vec_env.base_vec_env import VecEnvObs

WrapperT = TypeVar("WrapperT", bound=gym.Wrapper)


def unwrap_wrapper(env: gym.Env, wrapper_class: type[WrapperT]) -> WrapperT | None:
    """
    Retrieve a ``gym.Wrapper`` object by recursively searching (SB3's ``common.env_util.unwrap_wrapper``).

    :param env: Environment to unwrap
    :param wrapper_class: Wrapper to look for
    :return: Environment unwrapped till ``wrapper_class`` if it has been wrapped with it
    """
    env_tmp = env
    while isinstance(env_tmp, gym.Wrapper):
        if isinstance(env_tmp, wrapper_class):
            return env_tmp
        env_tmp = env_tmp.env
    return None


def is_wrapped(env: gym.Env, wrapper_class: type[gym.Wrapper]) -> bool:
    """
    Check if a given environment has been wrapped with a given wrapper (SB3's ``common.env_util.is_wrapped``).

    :param env: Environment to check
    :param wrapper_class: Wrapper class to look for
    :return: True if environment has been wrapped with ``wrapper_class``.
    """
    return unwrap_wrapper(env, wrapper_class) is not None


def get_env_attr(env: gym.Env, attr_name: str) -> Any:
    """Read an attribute through the wrappers (gymnasium >= 1.0 no longer forwards them).

    :param env: the (wrapped) env
    :param attr_name: the attribute
    :return: its value
    """
    if hasattr(env, "get_wrapper_attr"):
        return env.get_wrapper_attr(attr_name)
    return getattr(env, attr_name)


def set_env_attr(env: gym.Env, attr_name: str, value: Any) -> None:
    """Set an attribute on the outermost wrapper or env that defines it (else on the outermost one).

    :param env: the (wrapped) env
    :param attr_name: the attribute
    :param value: its new value
    """
    if hasattr(env, "set_wrapper_attr"):
        env.set_wrapper_attr(attr_name, value)
    else:
        setattr(env, attr_name, value)


def check_for_nested_spaces(obs_space: spaces.Space) -> None:
    """
    Raise an error if a Dict or Tuple space holds another Dict or Tuple space:
    the vectorized envs store one array per sub-space and cannot nest them.

    :param obs_space: an observation space
    """
    if isinstance(obs_space, (spaces.Dict, spaces.Tuple)):
        sub_spaces = obs_space.spaces.values() if isinstance(obs_space, spaces.Dict) else obs_space.spaces
        for sub_space in sub_spaces:
            if isinstance(sub_space, (spaces.Dict, spaces.Tuple)):
                raise NotImplementedError(
                    "Nested observation spaces are not supported (Tuple/Dict space inside Tuple/Dict space)."
                )


def obs_space_info(obs_space: spaces.Space) -> tuple[list[Any], dict[Any, tuple[int, ...]], dict[Any, np.dtype]]:
    """
    Describe an observation space as a flat set of arrays.

    A Dict space gives one array per key, a Tuple space one per index, any other space one
    array under the key ``None``.

    :param obs_space: an observation space
    :return: the keys, the shape of each key and the dtype of each key
    """
    check_for_nested_spaces(obs_space)
    if isinstance(obs_space, spaces.Dict):
        subspaces: dict[Any, spaces.Space] = dict(obs_space.spaces)
    elif isinstance(obs_space, spaces.Tuple):
        subspaces = dict(enumerate(obs_space.spaces))
    else:
        subspaces = {None: obs_space}
    keys = list(subspaces)
    shapes = {key: tuple(space.shape) for key, space in subspaces.items()}  # type: ignore[arg-type]
    dtypes = {key: space.dtype for key, space in subspaces.items()}
    return keys, shapes, dtypes


def copy_obs_dict(obs: dict[Any, np.ndarray]) -> dict[Any, np.ndarray]:
    """
    :param obs: a dict of arrays
    :return: a dict of copies of those arrays
    """
    assert isinstance(obs, dict), f"unexpected type for observations '{type(obs)}'"
    return {key: np.copy(value) for key, value in obs.items()}


def dict_to_obs(obs_space: spaces.Space, obs_dict: dict[Any, np.ndarray]) -> VecEnvObs:
    """
    Turn the flat dict made with :func:`obs_space_info`'s keys back into the observation type.

    :param obs_space: the observation space
    :param obs_dict: the arrays, by key
    :return: a dict for a Dict space, a tuple for a Tuple space, else the array under ``None``
    """
    if isinstance(obs_space, spaces.Dict):
        return obs_dict
    if isinstance(obs_space, spaces.Tuple):
        assert len(obs_dict) == len(obs_space.spaces), "size of observation does not match size of observation space"
        return tuple(obs_dict[i] for i in range(len(obs_space.spaces)))
    assert set(obs_dict.keys()) == {None}, "multiple observation keys for unstructured observation space"
    return obs_dict[None]


def stack_obs(obs_list: Sequence[Any], obs_space: spaces.Space) -> VecEnvObs:
    """
    Stack the observations of several envs along a new first axis, per key for Dict and
    Tuple spaces.

    :param obs_list: one observation per env
    :param obs_space: the observation space of one env
    :return: the stacked observations
    """
    assert isinstance(obs_list, (list, tuple)), "expected list or tuple of observations per environment"
    assert len(obs_list) > 0, "need observations from at least one environment"
    if isinstance(obs_space, spaces.Dict):
        return {key: np.stack([obs[key] for obs in obs_list]) for key in obs_space.spaces}
    if isinstance(obs_space, spaces.Tuple):
        return tuple(np.stack([obs[i] for obs in obs_list]) for i in range(len(obs_space.spaces)))
    return np.stack(obs_list)


def copy_obs(obs: Any) -> Any:
    """
    Copy one env's observation (array, scalar, dict or tuple of them), so that an env that
    later writes into its own buffers cannot change it.

    :param obs: an observation
    :return: a copy
    """
    if isinstance(obs, dict):
        return {key: copy_obs(value) for key, value in obs.items()}
    if isinstance(obs, tuple):
        return tuple(copy_obs(value) for value in obs)
    if isinstance(obs, np.ndarray):
        return obs.copy()
    return obs


def is_image_space(observation_space: spaces.Space) -> bool:
    """
    Whether a space looks like the one of images: a 3-dimensional uint8 Box in [0, 255].

    :param observation_space: an observation space
    :return: True for an image space
    """
    return (
        isinstance(observation_space, spaces.Box)
        and len(observation_space.shape) == 3
        and observation_space.dtype == np.uint8
        and bool(np.all(observation_space.low == 0))
        and bool(np.all(observation_space.high == 255))
    )


def is_image_space_channels_first(observation_space: spaces.Box) -> bool:
    """
    Whether an image space is channel-first (C, H, W): its smallest dimension comes first (SB3's heuristic; a
    smallest dimension in the middle warns and counts as channel-last).

    :param observation_space: an image space (see :func:`is_image_space`)
    :return: True for channel-first, False for channel-last (H, W, C)
    """
    smallest = int(np.argmin(observation_space.shape))
    if smallest == 1:
        warnings.warn("Treating image space as channels-last, while second dimension was smallest of the three.", stacklevel=2)
    return smallest == 0
