"""Residual reinforcement learning as a gymnasium wrapper: the agent acts as a correction of a base controller.

The base controller (a feedforward model, open-loop oscillators, a PD law, ...) proposes an action from the
current observation and env; the agent's action is a *delta* on top of it, and ``compose`` maps the two to
the action the wrapped env receives (by default ``clip(base + delta_scale * delta, low, high)`` over the
env's action bounds). The base action is appended to the observation, so the policy sees what it corrects.

With a zero delta the wrapped env runs the base controller alone, so an agent starts from the base
controller's performance (thesis 5.2.2: the neck's feedforward + SAC; chapter 6: oscillators + SAC).

A base controller is any callable ``base(observation, env) -> action`` (``env`` is the wrapped env, so it
can read ``env.unwrapped``'s state, e.g. a clock for oscillators). If it has a ``reset(observation, env)``
method, that is called at every episode start (to reset a phase, a filter, ...), before the first base
action is asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["ResidualAction", "clipped_sum", "BASE_ACTION_KEY"]

BaseController = Callable[[Any, gym.Env], np.ndarray]
Compose = Callable[[np.ndarray, np.ndarray], np.ndarray]
BASE_ACTION_KEY = "base_action"


def clipped_sum(base: Any, delta: Any, scale: Any, low: Any, high: Any, xp: Any = np) -> Any:
    """
    ``clip(base + scale * delta, low, high)``: the default composition of a base action and a residual.

    :param base: the base controller's action, in the env's action units
    :param delta: the agent's action (usually in [-1, 1])
    :param scale: factor from the agent's action to env action units (scalar or per dimension)
    :param low: lower bound of the env's action (scalar or per dimension)
    :param high: upper bound of the env's action
    :param xp: ``numpy`` or ``jax.numpy`` (a pure function of arrays in both)
    :return: the env action, within [low, high]
    """
    return xp.clip(base + scale * delta, low, high)


class ResidualAction(gym.Wrapper):
    """
    The agent's action is a delta on a base controller's action; the base action is appended to the
    observation.

    ``step(delta)`` sends ``compose(base, delta)`` to the wrapped env, where ``base`` is the base
    controller's action for the observation the agent saw (the one returned by the previous ``reset`` or
    ``step``, which carries that base action). ``info`` gets ``"base_action"`` and ``"env_action"`` (what
    the wrapped env received).

    :param env: the env to control; its action space must be a bounded ``Box``
    :param base_controller: ``base(observation, env) -> action`` in the wrapped env's action units (an
        action outside the env's bounds is clipped to them before it is observed or composed); an optional
        ``reset(observation, env)`` method is called at every ``reset``
    :param compose: ``compose(base_action, delta) -> env_action``; default ``clip(base + delta_scale *
        delta, low, high)`` with the env's action bounds. A custom one must return an action of the wrapped
        env's space (it is checked against its shape)
    :param delta_scale: the agent's action +-1 moves the env action by this much (scalar or one per
        dimension); only the default ``compose`` uses it
    :param delta_space: the agent's action space; default ``Box(-1, 1)`` of the env action's shape
    :param observe_base: append the base action to the observation: a ``Box`` observation (1-D) gets it
        concatenated at its end, a ``Dict`` observation gets a ``"base_action"`` entry; ``False`` leaves
        the observation as it is
    """

    def __init__(
        self,
        env: gym.Env,
        base_controller: BaseController,
        compose: Compose | None = None,
        delta_scale: float | np.ndarray = 1.0,
        delta_space: spaces.Box | None = None,
        observe_base: bool = True,
    ):
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Box) or not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
            raise ValueError(f"ResidualAction needs an env with a bounded Box action space, got {space}")
        if not callable(base_controller):
            raise TypeError(f"base_controller must be callable as base(observation, env), got {type(base_controller)}")
        scale = np.asarray(delta_scale, dtype=np.float64)
        if scale.shape not in ((), space.shape) or not np.all(np.isfinite(scale)) or np.any(scale < 0):
            raise ValueError(
                f"delta_scale must be a non-negative scalar or one per action dimension {space.shape}, got {delta_scale}"
            )
        self.base_controller = base_controller
        self.delta_scale = scale
        self._compose = compose
        self.observe_base = observe_base
        self.action_space = delta_space if delta_space is not None else spaces.Box(-1.0, 1.0, space.shape, np.float32)
        if not isinstance(self.action_space, spaces.Box) or self.action_space.shape != space.shape:
            raise ValueError(f"delta_space must be a Box of shape {space.shape}, got {self.action_space}")
        if observe_base:
            self.observation_space = _with_base_space(env.observation_space, space)
        self.base_action = np.zeros(space.shape)

    def compose(self, base_action: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The env action for a base action and the agent's delta (``compose`` or the clipped sum)."""
        if self._compose is not None:
            return np.asarray(self._compose(base_action, delta), dtype=np.float64)
        space = self.env.action_space
        return clipped_sum(base_action, delta, self.delta_scale, space.low.astype(np.float64), space.high.astype(np.float64))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        reset = getattr(self.base_controller, "reset", None)
        if callable(reset):
            reset(obs, self.env)
        self.base_action = self._ask_base(obs)
        info = {**info, BASE_ACTION_KEY: self.base_action.copy()}
        return self._observe(obs), info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        delta = np.asarray(action, dtype=np.float64).reshape(self.env.action_space.shape)
        env_action = self.compose(self.base_action, delta)
        if env_action.shape != self.env.action_space.shape:
            shape = self.env.action_space.shape
            raise ValueError(f"compose returned an action of shape {env_action.shape}, the env needs {shape}")
        obs, reward, terminated, truncated, info = self.env.step(env_action.astype(self.env.action_space.dtype))
        info = {**info, BASE_ACTION_KEY: self.base_action.copy(), "env_action": env_action}
        self.base_action = self._ask_base(obs)
        return self._observe(obs), reward, terminated, truncated, info

    def _ask_base(self, obs: Any) -> np.ndarray:
        base = np.asarray(self.base_controller(obs, self.env), dtype=np.float64)
        shape = self.env.action_space.shape
        if base.shape != shape:
            raise ValueError(f"the base controller returned an action of shape {base.shape}, the env's actions have {shape}")
        # within the env's bounds, so that every delta the agent can choose changes the env action
        return np.clip(base, self.env.action_space.low, self.env.action_space.high)

    def _observe(self, obs: Any) -> Any:
        if not self.observe_base:
            return obs
        return append_base(obs, self.base_action)


def append_base(obs: Any, base_action: np.ndarray) -> Any:
    """
    An observation with the base action added: concatenated to a 1-D array, or as the ``"base_action"``
    entry of a dict observation.

    :param obs: the wrapped env's observation (1-D array or dict of arrays)
    :param base_action: the base controller's action
    """
    if isinstance(obs, dict):
        return {**obs, BASE_ACTION_KEY: base_action.astype(np.float32)}
    obs = np.asarray(obs)
    return np.concatenate([obs, base_action.ravel().astype(obs.dtype)])


def _with_base_space(observation_space: spaces.Space, action_space: spaces.Box) -> spaces.Space:
    base = spaces.Box(action_space.low.astype(np.float32), action_space.high.astype(np.float32), dtype=np.float32)
    if isinstance(observation_space, spaces.Dict):
        if BASE_ACTION_KEY in observation_space.spaces:
            raise ValueError(f"the observation space already has a {BASE_ACTION_KEY!r} entry")
        return spaces.Dict({**observation_space.spaces, BASE_ACTION_KEY: base})
    if isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1:
        dtype = observation_space.dtype
        low = np.concatenate([observation_space.low, base.low.ravel()]).astype(dtype)
        high = np.concatenate([observation_space.high, base.high.ravel()]).astype(dtype)
        return spaces.Box(low, high, dtype=dtype)
    raise ValueError(
        f"observe_base=True needs a 1-D Box or a Dict observation space, got {observation_space}; "
        "pass observe_base=False or flatten the observation first"
    )
