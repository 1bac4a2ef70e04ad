"""Observations in, features out: space checks on the host, preprocessing inside compiled code."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError, UnsupportedSpaceError

# Defined with the vec envs, which need it without importing JAX
from sbx_fast.common.vec_env.util import check_for_nested_spaces  # noqa: F401 (SB3 has it here)

SUPPORTED_OBS_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary, spaces.Dict)


def is_image_space(space: gym.Space, check_channels: bool = False, normalized_image: bool = False) -> bool:
    """A uint8 Box of rank 3 with values in [0, 255] (channel-first or channel-last), as SB3 defines it.

    :param space: the observation space.
    :param check_channels: also require 1, 3 or 4 channels (grayscale, RGB, RGBD).
    :param normalized_image: the image is already normalized: only the rank is checked (no dtype or bounds).
    :return: whether it is an image space.
    """
    if not (isinstance(space, spaces.Box) and len(space.shape) == 3):
        return False
    if not normalized_image and not (
        space.dtype == np.uint8 and bool(np.all(space.low == 0)) and bool(np.all(space.high == 255))
    ):
        return False
    if not check_channels:
        return True
    n_channels = space.shape[0] if is_image_space_channels_first(space) else space.shape[-1]
    return n_channels in (1, 3, 4)


def check_observation_space(space: gym.Space, policy: str) -> None:
    """Reject observation spaces the MLP policies cannot read, naming the fix.

    :param space: the observation space.
    :param policy: the policy name the user chose ("MlpPolicy", "MultiInputPolicy").
    """
    if policy == "MultiInputPolicy" and not isinstance(space, spaces.Dict):
        raise UnsupportedSpaceError(  # SB3 fails later with an AttributeError
            f"policy='MultiInputPolicy' is for Dict observation spaces; use policy='MlpPolicy' for {space}"
        )
    if isinstance(space, spaces.Dict):
        if policy != "MultiInputPolicy":
            raise UnsupportedSpaceError(
                f"Dict observation spaces need policy='MultiInputPolicy', got policy={policy!r} for {space}"
            )
        for key, subspace in space.spaces.items():
            if isinstance(subspace, spaces.Dict):
                raise UnsupportedSpaceError(f"Nested Dict observation spaces are not supported (key {key!r})")
            check_observation_space(subspace, "MlpPolicy")
        return
    if not isinstance(space, SUPPORTED_OBS_SPACES):
        raise UnsupportedSpaceError(
            f"Observation space {space} is not supported: use Box, Discrete, MultiDiscrete, MultiBinary or Dict "
            "(wrap Tuple spaces into a Dict, e.g. with a gymnasium.ObservationWrapper)"
        )


def flat_obs_dim(space: gym.Space) -> int:
    """Size of the flat feature vector an observation becomes.

    :param space: the observation space.
    :return: the feature dimension.
    """
    if isinstance(space, spaces.Dict):
        return sum(flat_obs_dim(sub) for sub in space.spaces.values())
    if not isinstance(space, SUPPORTED_OBS_SPACES):
        raise UnsupportedSpaceError(f"Observation space {space} is not supported")
    return get_flattened_obs_dim(space)


def preprocess_obs(obs: Any, space: gym.Space, normalize_images: bool = True) -> jax.Array:
    """Turn a batch of observations into float32 features of shape (batch, flat_obs_dim(space)).

    Box values are cast (images divided by 255), Discrete and MultiDiscrete become one-hot,
    MultiBinary is cast, Dict entries are flattened and concatenated in the space's key order.
    Runs inside compiled code.

    :param obs: a batch of observations (an array, or a dict of arrays for Dict spaces).
    :param space: the observation space.
    :param normalize_images: divide image observations by 255.
    :return: the features.
    """
    if isinstance(space, spaces.Dict):
        return jnp.concatenate([preprocess_obs(obs[key], sub, normalize_images) for key, sub in space.spaces.items()], axis=-1)
    if isinstance(space, spaces.Box):
        x = obs.astype(jnp.float32)
        if normalize_images and is_image_space(space):
            x = x / 255.0
        return x.reshape(x.shape[0], -1)
    if isinstance(space, spaces.Discrete):
        return jax.nn.one_hot(obs.reshape(-1) - space.start, int(space.n), dtype=jnp.float32)
    if isinstance(space, spaces.MultiDiscrete):
        flat = obs.reshape(obs.shape[0], -1)
        nvec = np.asarray(space.nvec).reshape(-1)
        return jnp.concatenate([jax.nn.one_hot(flat[:, i], int(n), dtype=jnp.float32) for i, n in enumerate(nvec)], axis=-1)
    if isinstance(space, spaces.MultiBinary):
        return obs.astype(jnp.float32).reshape(obs.shape[0], -1)
    raise UnsupportedSpaceError(f"Observation space {space} is not supported")


def _single_shape(space: gym.Space) -> tuple[int, ...]:
    if isinstance(space, spaces.Discrete):
        return ()
    return tuple(space.shape)


def _storage_dtype(space: gym.Space) -> np.dtype:
    # float64 observations are cast once here, so that compiled code always sees float32.
    if isinstance(space, spaces.Box) and np.issubdtype(space.dtype, np.floating):
        return np.dtype(np.float32)
    if isinstance(space, spaces.Discrete):
        return np.dtype(np.int32)
    return np.dtype(space.dtype)


def obs_storage_spec(space: gym.Space) -> Any:
    """(shape, dtype) of one stored observation, or a dict of them for Dict spaces.

    :param space: the observation space.
    :return: the storage spec.
    """
    if isinstance(space, spaces.Dict):
        return {key: obs_storage_spec(sub) for key, sub in space.spaces.items()}
    return _single_shape(space), _storage_dtype(space)


def zero_observations(space: gym.Space, zeros: Callable[..., Any] = np.zeros) -> Any:
    """A batch of one zero observation as the buffers store it (what a model's networks are shaped with).

    :param space: the observation space.
    :param zeros: the array constructor, ``zeros(shape, dtype)`` (``jax.numpy.zeros`` inside compiled code).
    :return: an array of shape (1, *obs_shape), or a dict of them for Dict spaces.
    """

    def make(spec: Any) -> Any:
        if isinstance(spec, dict):
            return {key: make(sub) for key, sub in spec.items()}
        shape, dtype = spec
        return zeros((1, *shape), dtype)

    return make(obs_storage_spec(space))


def _check_discrete_values(arr: np.ndarray, space: gym.Space, where: str) -> None:
    """Refuse Discrete / MultiDiscrete / MultiBinary observations that are not whole numbers within the space
    (their one-hot encoding would silently be wrong): one vectorized comparison, Box observations skip it."""
    if isinstance(space, spaces.Discrete):
        low, high = int(space.start), int(space.start) + int(space.n) - 1
    elif isinstance(space, spaces.MultiDiscrete):
        low, high = space.start, space.start + space.nvec - 1
    elif isinstance(space, spaces.MultiBinary):
        low, high = 0, 1
    else:
        return
    if arr.dtype.kind in "iub" and np.all(arr >= low) and np.all(arr <= high):
        return
    if arr.dtype.kind in "iubf" and np.all(arr >= low) and np.all(arr <= high) and np.all(np.floor(arr) == arr):
        return
    raise SbxFastInputError(
        f"Observation{where} {arr.tolist()!r} is not in {space}: values must be whole numbers in [{low}, {high}]"
        if np.isscalar(low)
        else f"Observation{where} {arr.tolist()!r} is not in {space}: values must be whole numbers in [start, start + nvec)"
    )


def maybe_transpose(observation: np.ndarray, observation_space: gym.Space) -> np.ndarray:
    """A channel-last image observation (one, or a batch) transposed to channel-first where the space is the
    channel-first one (the model's env was wrapped in ``VecTransposeImage``), as SB3's ``predict`` does.

    :param observation: the observation(s).
    :param observation_space: the model's observation space.
    :return: the observation, transposed where that makes it fit the space.
    """
    shape = getattr(observation_space, "shape", None)
    if not is_image_space(observation_space) or observation.shape in (shape, observation.shape[:1] + tuple(shape)):
        return observation
    if observation.ndim not in (3, 4):
        return observation
    transposed = np.transpose(observation, (2, 0, 1) if observation.ndim == 3 else (0, 3, 1, 2))
    fits = transposed.shape == shape or transposed.shape[1:] == shape
    return transposed if fits else observation


def _batch_one(obs: Any, space: gym.Space, key: str | None = None) -> tuple[np.ndarray, bool]:
    arr = np.asarray(obs)
    shape = _single_shape(space)
    if arr.shape != shape and arr.shape[1:] != shape:  # only then look for a channel-last image
        arr = maybe_transpose(arr, space)
    where = f" for key {key!r}" if key is not None else ""
    if arr.shape == shape:
        _check_discrete_values(arr, space, where)
        return arr.reshape((1, *shape)).astype(_storage_dtype(space), copy=False), False
    if arr.ndim == len(shape) + 1 and arr.shape[1:] == shape:
        _check_discrete_values(arr, space, where)
        return arr.astype(_storage_dtype(space), copy=False), True
    name = type(space).__name__
    raise SbxFastInputError(
        f"Error: Unexpected observation shape {arr.shape}{where} for {name} environment, "
        f"please use {shape} or (n_env, {', '.join(map(str, shape))}) for the observation shape."
    )


def batch_observation(obs: Any, space: gym.Space) -> tuple[Any, bool]:
    """Validate one observation or a batch against ``space`` and return a batch (numpy, storage dtype).

    :param obs: one observation or a batch of them (a dict for Dict spaces).
    :param space: the observation space.
    :return: (the batch, whether the input was already a batch).
    """
    if isinstance(space, spaces.Dict):
        if not isinstance(obs, dict):
            raise SbxFastInputError(
                f"The observation must be a dict with keys {list(space.spaces)} for a Dict space, got {type(obs)}"
            )
        missing = set(space.spaces) - set(obs)
        if missing:
            raise SbxFastInputError(f"The observation is missing the keys {sorted(missing)} of its Dict space")
        batched = {key: _batch_one(obs[key], sub, key) for key, sub in space.spaces.items()}
        flags = {flag for _, flag in batched.values()}
        if len(flags) != 1:
            raise SbxFastInputError("Dict observation mixes batched and unbatched entries")
        return {key: value for key, (value, _) in batched.items()}, flags.pop()
    return _batch_one(obs, space)


def action_dim(space: gym.Space) -> int:
    """Number of action dimensions, as SB3's ``get_action_dim``: a Box's flat size; 1 for Discrete (one index).

    :param space: the action space.
    :return: the width of one stored action.
    """
    return int(np.prod(space.shape))


# SB3's helpers of the same names, for code written against them.


def is_image_space_channels_first(observation_space: spaces.Box) -> bool:
    """Whether an image space is channel-first (C, H, W): its smallest dimension comes first.

    :param observation_space: an image space (see :func:`is_image_space`).
    :return: True for channel-first, False for channel-last (H, W, C).
    """
    return int(np.argmin(observation_space.shape)) == 0


def get_obs_shape(observation_space: gym.Space) -> tuple[int, ...] | dict[str, tuple[int, ...]]:
    """Shape of one observation as SB3's buffers store it: a Discrete one is (1,), a MultiDiscrete one (len(nvec),).

    :param observation_space: the observation space.
    :return: the shape, or a dict of shapes for a Dict space.
    """
    if isinstance(observation_space, (spaces.Box, spaces.MultiBinary)):
        return tuple(observation_space.shape)
    if isinstance(observation_space, spaces.Discrete):
        return (1,)
    if isinstance(observation_space, spaces.MultiDiscrete):
        return (len(observation_space.nvec),)
    if isinstance(observation_space, spaces.Dict):
        return {key: get_obs_shape(sub) for key, sub in observation_space.spaces.items()}  # type: ignore[misc]
    raise UnsupportedSpaceError(f"Observation space {observation_space} is not supported")


def get_flattened_obs_dim(observation_space: gym.Space) -> int:
    """Size of a flattened observation: one-hot for Discrete and MultiDiscrete entries (gymnasium's ``flatdim``).

    :param observation_space: the observation space.
    :return: the flat size.
    """
    if isinstance(observation_space, spaces.MultiDiscrete):
        return int(np.sum(observation_space.nvec))
    return int(spaces.flatdim(observation_space))


def get_action_dim(action_space: gym.Space) -> int:
    """Number of numbers in one action: a Box's flat size, 1 for Discrete, len(nvec) for MultiDiscrete, n for MultiBinary.

    :param action_space: the action space.
    :return: the action dimension.
    """
    if isinstance(action_space, spaces.Box):
        return int(np.prod(action_space.shape))
    if isinstance(action_space, spaces.Discrete):
        return 1
    if isinstance(action_space, spaces.MultiDiscrete):
        return len(action_space.nvec)
    if isinstance(action_space, spaces.MultiBinary):
        if not isinstance(action_space.n, (int, np.integer)):
            raise UnsupportedSpaceError(f"Multi-dimensional MultiBinary({action_space.n}) action spaces are not supported")
        return int(action_space.n)
    raise UnsupportedSpaceError(f"Action space {action_space} is not supported")
