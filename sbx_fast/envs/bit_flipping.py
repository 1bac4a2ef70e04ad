"""The bit-flipping goal environment of the HER paper, with Stable-Baselines3's ``BitFlippingEnv`` signature.

The state is ``n_bits`` bits; the goal is all ones. An action flips one bit (discrete) or every bit whose action
component is positive (continuous). The reward is 0 when the achieved goal equals the desired goal and -1 otherwise
(sparse: without relabelling an agent almost never sees a 0), so it is the standard test that Hindsight Experience
Replay works. ``compute_reward`` is vectorized: a batch of goals gives a batch of rewards, as HER calls it.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np
from gymnasium import Env, spaces
from gymnasium.envs.registration import EnvSpec

from sbx_fast.common.errors import SbxFastInputError

__all__ = ["BitFlippingEnv"]


class BitFlippingEnv(Env):
    """Flip bits until they are all ones (SB3's ``BitFlippingEnv``: same spaces, dynamics, rewards and options).

    :param n_bits: number of bits.
    :param continuous: Box actions in [-1, 1]^n_bits (a positive component flips its bit) instead of Discrete(n_bits).
    :param max_steps: episode length before the time-out (``truncated``); ``n_bits`` if None.
    :param discrete_obs_space: observations as one integer (the bits in binary, bit i worth 2**i), Discrete(2**n_bits).
    :param image_obs_space: observations as a greyscale uint8 image of 36x36 pixels (bit i is pixel i: 0 or 255).
    :param channel_first: image shape (1, 36, 36) instead of (36, 36, 1).
    :param render_mode: "human" prints the state, "rgb_array" returns it.
    """

    spec = EnvSpec("BitFlippingEnv-v0", "no-entry-point")
    state: np.ndarray

    def __init__(
        self,
        n_bits: int = 10,
        continuous: bool = False,
        max_steps: int | None = None,
        discrete_obs_space: bool = False,
        image_obs_space: bool = False,
        channel_first: bool = True,
        render_mode: str = "human",
    ) -> None:
        super().__init__()
        if discrete_obs_space and image_obs_space:
            raise ValueError("Cannot use both discrete and image observation spaces")
        if int(n_bits) < 1:
            raise SbxFastInputError(f"n_bits must be >= 1, got {n_bits}")
        n_bits = int(n_bits)
        if image_obs_space and n_bits > 36 * 36:
            raise SbxFastInputError(f"image_obs_space holds at most 1296 bits, got n_bits={n_bits}")
        self.render_mode = render_mode
        self.image_shape = (1, 36, 36) if channel_first else (36, 36, 1)
        self.observation_space = self._make_observation_space(discrete_obs_space, image_obs_space, n_bits)
        self._obs_space = spaces.MultiBinary(n_bits)  # draws the initial state
        self.action_space = spaces.Box(-1, 1, shape=(n_bits,), dtype=np.float32) if continuous else spaces.Discrete(n_bits)
        self.continuous = continuous
        self.discrete_obs_space = discrete_obs_space
        self.image_obs_space = image_obs_space
        self.desired_goal = np.ones((n_bits,), dtype=np.int8)
        self.max_steps = n_bits if max_steps is None else int(max_steps)
        self.current_step = 0
        self.state = np.zeros((n_bits,), dtype=np.int8)

    def seed(self, seed: int) -> None:
        """Seed the initial-state generator (SB3's method; ``reset(seed=...)`` does the same).

        :param seed: the seed.
        """
        self._obs_space.seed(seed)

    def _make_observation_space(self, discrete_obs_space: bool, image_obs_space: bool, n_bits: int) -> spaces.Dict:
        if discrete_obs_space:
            one = spaces.Discrete(2**n_bits)
            return spaces.Dict({"observation": one, "achieved_goal": one, "desired_goal": one})
        if image_obs_space:
            image = spaces.Box(low=0, high=255, shape=self.image_shape, dtype=np.uint8)
            return spaces.Dict({"observation": image, "achieved_goal": image, "desired_goal": image})
        bits = spaces.MultiBinary(n_bits)
        return spaces.Dict({"observation": bits, "achieved_goal": bits, "desired_goal": bits})

    def convert_if_needed(self, state: np.ndarray) -> int | np.ndarray:
        """The bits as this env's observations show them: the bits, one integer, or an image.

        :param state: the bits, shape (n_bits,).
        :return: the observation entry.
        """
        if self.discrete_obs_space:
            return int(np.sum(state.astype(np.int64) << np.arange(len(state), dtype=np.int64)))
        if self.image_obs_space:
            size = int(np.prod(self.image_shape))
            image = np.concatenate((state.astype(np.uint8) * 255, np.zeros(size - len(state), dtype=np.uint8)))
            return image.reshape(self.image_shape)
        return state

    def convert_to_bit_vector(self, state: int | np.ndarray, batch_size: int) -> np.ndarray:
        """Observation entries (one or a batch) back to bits, shape (batch_size, n_bits).

        :param state: integers, images or bit vectors, as :meth:`convert_if_needed` makes them.
        :param batch_size: the number of entries.
        :return: the bits.
        """
        n_bits = len(self.state)
        if self.discrete_obs_space:
            values = np.asarray(state, dtype=np.int64).reshape(batch_size, 1)
            return ((values & (1 << np.arange(n_bits, dtype=np.int64))) > 0).astype(np.int64)
        if self.image_obs_space:
            return np.asarray(state).reshape(batch_size, -1)[:, :n_bits] / 255
        return np.asarray(state).reshape(batch_size, -1)

    def _get_obs(self) -> dict[str, int | np.ndarray]:
        return OrderedDict(
            [
                ("observation", self.convert_if_needed(self.state.copy())),
                ("achieved_goal", self.convert_if_needed(self.state.copy())),
                ("desired_goal", self.convert_if_needed(self.desired_goal.copy())),
            ]
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, Any], dict]:
        """Start an episode from random bits.

        :param seed: seeds the initial-state generator.
        :param options: unused.
        :return: (observation, info).
        """
        if seed is not None:
            self._obs_space.seed(seed)
        self.current_step = 0
        self.state = self._obs_space.sample()
        return self._get_obs(), {}

    def step(self, action: np.ndarray | int) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Flip bits; the episode terminates on the goal and is truncated after ``max_steps``.

        :param action: a bit index (discrete) or a vector whose positive components flip their bits.
        :return: (observation, reward, terminated, truncated, info with ``is_success``).
        """
        if self.continuous:
            flip = np.asarray(action).reshape(-1) > 0
            self.state[flip] = 1 - self.state[flip]
        else:
            index = int(np.asarray(action).reshape(-1)[0])
            self.state[index] = 1 - self.state[index]
        obs = self._get_obs()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None).item())
        terminated = reward == 0
        self.current_step += 1
        truncated = self.current_step >= self.max_steps
        return obs, reward, terminated, truncated, {"is_success": terminated}

    def compute_reward(self, achieved_goal: int | np.ndarray, desired_goal: int | np.ndarray, _info: Any) -> np.ndarray:
        """0 where the achieved goal is the desired one, -1 elsewhere (vectorized over a leading batch axis).

        :param achieved_goal: one goal or a batch of them.
        :param desired_goal: the same number of goals.
        :param _info: unused (HER passes the stored infos).
        :return: float32 rewards, shape (batch,).
        """
        if isinstance(achieved_goal, (int, np.integer)):
            batch_size = 1
        elif self.image_obs_space:
            batch_size = achieved_goal.shape[0] if len(achieved_goal.shape) > 3 else 1
        elif self.discrete_obs_space:
            batch_size = int(np.asarray(achieved_goal).size)
        else:
            batch_size = achieved_goal.shape[0] if len(achieved_goal.shape) > 1 else 1
        desired = self.convert_to_bit_vector(desired_goal, batch_size)
        achieved = self.convert_to_bit_vector(achieved_goal, batch_size)
        distance = np.linalg.norm(achieved - desired, axis=-1)
        return -(distance > 0).astype(np.float32)

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """Print the bits ("human") or return them ("rgb_array")."""
        if self.render_mode == "rgb_array":
            return self.state.copy()
        print(self.state)
        return None

    def close(self) -> None:
        """Nothing to release."""
