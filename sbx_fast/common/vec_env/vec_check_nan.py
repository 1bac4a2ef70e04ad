"""``VecCheckNan``: stop (or warn) at the first NaN or infinity going into or coming out of a VecEnv, saying
whether the env or the model produced it (SB3's wrapper, same signature and messages)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from gymnasium import spaces

from sbx_fast.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn, VecEnvWrapper

__all__ = ["VecCheckNan"]

_ORIGIN = {
    "reset": "environment observation (at reset)",
    "step_wait": "environment, Last given value was: \r\n\taction={actions}",
    "step_async": "RL model, Last given value was: \r\n\tobservations={observations}",
}


class VecCheckNan(VecEnvWrapper):
    """
    NaN and inf checking wrapper for vectorized environment, will raise a warning by default,
    allowing you to know from what the NaN of inf originated from.

    :param venv: the vectorized environment to wrap
    :param raise_exception: Whether to raise a ValueError, instead of a UserWarning
    :param warn_once: Whether to only warn once.
    :param check_inf: Whether to check for +inf or -inf as well
    """

    def __init__(self, venv: VecEnv, raise_exception: bool = False, warn_once: bool = True, check_inf: bool = True) -> None:
        super().__init__(venv)
        self.raise_exception = raise_exception
        self.warn_once = warn_once
        self.check_inf = check_inf
        self._user_warned = False
        self._actions: np.ndarray | None = None
        self._observations: VecEnvObs | None = None
        if isinstance(venv.action_space, spaces.Dict):
            raise NotImplementedError("VecCheckNan doesn't support dict action spaces")

    def step_async(self, actions: np.ndarray) -> None:
        self._check_val(event="step_async", actions=actions)
        self._actions = actions
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        self._check_val(event="step_wait", observations=observations, rewards=rewards, dones=dones)
        self._observations = observations
        return observations, rewards, dones, infos

    def reset(self) -> VecEnvObs:
        observations = self.venv.reset()
        self._check_val(event="reset", observations=observations)
        self._observations = observations
        return observations

    def check_array_value(self, name: str, value: np.ndarray) -> list[tuple[str, str]]:
        """
        Check for inf and NaN for a single numpy array.

        :param name: Name of the value being check
        :param value: Value (numpy array) to check
        :return: A list of issues found.
        """
        value = np.asarray(value)
        if value.dtype.kind not in "fc":  # integers and booleans are always finite
            return []
        issues = []
        if self.check_inf and np.isinf(value).any():
            issues.append((name, "inf"))
        if np.isnan(value).any():
            issues.append((name, "nan"))
        return issues

    def _issues(self, values: dict[str, Any]) -> list[tuple[str, str]]:
        issues: list[tuple[str, str]] = []
        for name, value in values.items():
            if isinstance(value, (np.ndarray, list)):
                issues.extend(self.check_array_value(name, np.asarray(value)))
            elif isinstance(value, dict):
                for key, inner in value.items():
                    issues.extend(self.check_array_value(f"{name}.{key}", inner))
            elif isinstance(value, tuple):
                for index, inner in enumerate(value):
                    issues.extend(self.check_array_value(f"{name}.{index}", inner))
            else:
                raise TypeError(f"Unsupported observation type {type(value)}.")
        return issues

    def _check_val(self, event: str, **kwargs: Any) -> None:
        if self.warn_once and self._user_warned and not self.raise_exception:
            return  # warned already
        issues = self._issues(kwargs)
        if not issues:
            return
        self._user_warned = True
        found = ", ".join(f"found {kind} in {name}" for name, kind in issues)
        if event not in _ORIGIN:
            raise ValueError("Internal error.")
        message = f"{found}.\r\nOriginated from the " + _ORIGIN[event].format(
            actions=self._actions, observations=self._observations
        )
        if self.raise_exception:
            raise ValueError(message)
        warnings.warn(message, UserWarning, stacklevel=3)
