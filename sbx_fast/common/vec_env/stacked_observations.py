"""SB3's ``common.vec_env.stacked_observations``: the last ``n_stack`` observations of each env, concatenated.

The stack is concatenated along the channel axis: the first axis of a channel-first image, else the last axis
(``channels_order`` overrides the detection). The newest observation is at the end; after a reset the older
slots are zeros. A Dict space stacks each entry on its own (``channels_order`` may then be a dict per key).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any, Generic, TypeVar

import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.util import is_image_space, is_image_space_channels_first

TObs = TypeVar("TObs", np.ndarray, dict[str, np.ndarray])

__all__ = ["StackedObservations", "TObs"]


class StackedObservations(Generic[TObs]):
    """The frame stack of ``num_envs`` envs.

    :param num_envs: number of environments.
    :param n_stack: number of observations stacked.
    :param observation_space: the space of one observation (Box or Dict of Box).
    :param channels_order: "first" or "last" (the axis stacked over); None detects it: channel-first images stack
        on their first axis, everything else on its last. For a Dict space, a dict of these per key.
    """

    def __init__(
        self,
        num_envs: int,
        n_stack: int,
        observation_space: spaces.Box | spaces.Dict,
        channels_order: str | Mapping[str, str | None] | None = None,
    ) -> None:
        self.n_stack = n_stack
        self.observation_space = observation_space
        self.stacked_observation_space: spaces.Box | spaces.Dict
        if isinstance(observation_space, spaces.Dict):
            orders = channels_order
            if not isinstance(orders, Mapping):
                orders = dict.fromkeys(observation_space.spaces, channels_order)
            self.sub_stacked_observations = {
                key: StackedObservations(num_envs, n_stack, sub, orders[key])  # type: ignore[arg-type]
                for key, sub in observation_space.spaces.items()
            }
            self.stacked_observation_space = spaces.Dict(
                {key: sub.stacked_observation_space for key, sub in self.sub_stacked_observations.items()}
            )
            return
        if not isinstance(observation_space, spaces.Box):
            raise TypeError(
                f"StackedObservations only supports Box and Dict as observation spaces. {observation_space} was provided."
            )
        if isinstance(channels_order, Mapping):
            raise TypeError("When the observation space is Box, channels_order can't be a dict.")
        self.channels_first, self.stack_dimension, self.stacked_shape, self.repeat_axis = self.compute_stacking(
            n_stack, observation_space, channels_order
        )
        self.stacked_observation_space = spaces.Box(
            low=np.repeat(observation_space.low, n_stack, axis=self.repeat_axis),
            high=np.repeat(observation_space.high, n_stack, axis=self.repeat_axis),
            dtype=observation_space.dtype,  # type: ignore[arg-type]
        )
        self.stacked_obs = np.zeros((num_envs, *self.stacked_shape), dtype=observation_space.dtype)

    @staticmethod
    def compute_stacking(
        n_stack: int, observation_space: spaces.Box, channels_order: str | None = None
    ) -> tuple[bool, int, tuple[int, ...], int]:
        """Where to stack.

        :param n_stack: number of observations stacked.
        :param observation_space: the space of one observation.
        :param channels_order: "first", "last" or None (detect: channel-first images stack first).
        :return: (channels_first, the stacked axis of a batch, the stacked shape of one observation, the stacked
            axis of one observation).
        """
        if channels_order is None:
            channels_first = is_image_space(observation_space) and is_image_space_channels_first(observation_space)
        else:
            if channels_order not in ("first", "last"):
                raise SbxFastInputError(f"`channels_order` must be one of following: 'last', 'first', got {channels_order!r}")
            channels_first = channels_order == "first"
        stack_dimension = 1 if channels_first else -1  # of a batch (the env axis comes first)
        repeat_axis = 0 if channels_first else -1
        stacked_shape = list(observation_space.shape)
        stacked_shape[repeat_axis] *= n_stack
        return channels_first, stack_dimension, tuple(stacked_shape), repeat_axis

    def _write_newest(self, observations: np.ndarray) -> None:
        width = observations.shape[self.stack_dimension]
        if self.channels_first:
            self.stacked_obs[:, -width:, ...] = observations
        else:
            self.stacked_obs[..., -width:] = observations

    def reset(self, observation: TObs) -> TObs:
        """Clear the stack and put the reset observations at its end.

        :param observation: the batch of reset observations.
        :return: the stacked observations.
        """
        if isinstance(observation, dict):
            return {key: self.sub_stacked_observations[key].reset(obs) for key, obs in observation.items()}  # type: ignore[return-value]
        self.stacked_obs[...] = 0
        self._write_newest(observation)
        return self.stacked_obs  # type: ignore[return-value]

    def update(self, observations: TObs, dones: np.ndarray, infos: list[dict[str, Any]]) -> tuple[TObs, list[dict[str, Any]]]:
        """Push the observations of a step; an env that finished gets its terminal observation stacked (in its info)
        and a cleared stack.

        :param observations: the batch of observations of the step.
        :param dones: which envs finished.
        :param infos: the step's infos (``terminal_observation`` replaced by its stacked form, in place).
        :return: (the stacked observations, the infos).
        """
        if isinstance(observations, dict):
            return self._update_dict(observations, dones, infos)  # type: ignore[return-value]
        width = observations.shape[self.stack_dimension]
        self.stacked_obs = np.roll(self.stacked_obs, -width, axis=self.stack_dimension)
        for env_idx in np.flatnonzero(dones):
            info = infos[env_idx]
            if "terminal_observation" in info:
                stack = self.stacked_obs[env_idx]
                previous = stack[:-width, ...] if self.channels_first else stack[..., :-width]
                info["terminal_observation"] = np.concatenate((previous, info["terminal_observation"]), axis=self.repeat_axis)
            else:
                warnings.warn("VecFrameStack wrapping a VecEnv without terminal_observation info", stacklevel=2)
            self.stacked_obs[env_idx] = 0
        self._write_newest(observations)
        return self.stacked_obs, infos  # type: ignore[return-value]

    def _update_dict(
        self, observations: dict[str, np.ndarray], dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
        stacked: dict[str, np.ndarray] = {}
        for key, obs in observations.items():
            sub_infos = [
                {"terminal_observation": info["terminal_observation"][key]} if "terminal_observation" in info else {}
                for info in infos
            ]
            stacked[key], sub_infos = self.sub_stacked_observations[key].update(obs, dones, sub_infos)
            for info, sub_info in zip(infos, sub_infos, strict=True):
                if "terminal_observation" in info:
                    info["terminal_observation"][key] = sub_info["terminal_observation"]
        return stacked, infos
