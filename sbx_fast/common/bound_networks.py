"""What SB3 users reach through ``model.policy``, ``model.actor`` and ``model.critic``: views of a model's networks
bound to its current parameters (the parameters themselves live in ``model.state``)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["BoundNetwork", "Policy"]


class Policy:
    """What SB3 calls ``model.policy``: the networks plus action (un)scaling, reading parameters from the model.

    :param model: the algorithm that owns the parameters.
    """

    def __init__(self, model: Any) -> None:
        self._model = model
        self.observation_space = model.observation_space
        self.action_space = model.action_space
        self.squash_output = True

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False):
        """Same as ``model.predict``."""
        return self._model.predict(observation, state, episode_start, deterministic)

    def scale_action(self, action: np.ndarray) -> np.ndarray:
        """Map actions from [low, high] to [-1, 1] (a dimension with low == high, a constant, maps to 0).

        :param action: actions in the env's bounds.
        :return: scaled actions.
        """
        low, high = self.action_space.low, self.action_space.high
        span = high - low
        if np.all(span > 0):
            return 2.0 * ((action - low) / span) - 1.0
        return np.where(span > 0, 2.0 * ((action - low) / np.where(span > 0, span, 1.0)) - 1.0, 0.0)

    def unscale_action(self, scaled_action: np.ndarray) -> np.ndarray:
        """Map actions from [-1, 1] to [low, high].

        :param scaled_action: actions in [-1, 1].
        :return: actions in the env's bounds.
        """
        low, high = self.action_space.low, self.action_space.high
        return low + 0.5 * (scaled_action + 1.0) * (high - low)

    def reset_noise(self, n_envs: int = 1) -> None:
        """gSDE: draw new exploration matrices (SB3's ``policy.reset_noise``).

        Off-policy models draw them at the next stochastic action; on-policy models draw them inside the compiled
        rollout (at its start and every ``sde_sample_freq`` steps), so there is nothing to do for them.

        :param n_envs: accepted for SB3 compatibility (the matrices are drawn for the model's envs).
        """
        if getattr(self._model, "use_sde", False) and hasattr(self._model, "_sde_resample"):
            self._model._sde_resample = True

    def set_training_mode(self, mode: bool) -> None:
        """Kept for SB3 compatibility: modes are arguments of the compiled functions here."""

    def __repr__(self) -> str:
        return (
            f"{type(self._model).__name__}Policy(actor={self._model.actor!r}, critic={getattr(self._model, 'critic', None)!r})"
        )


class BoundNetwork:
    """A flax module with the model's current parameters, callable on a batch of preprocessed inputs
    (what ``model.actor`` / ``model.critic`` are in SB3).

    :param module: the flax module.
    :param get_params: returns its current parameters.
    """

    def __init__(self, module: Any, get_params: Any) -> None:
        self.module = module
        self._get_params = get_params

    @property
    def params(self) -> Any:
        return self._get_params()

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.module.apply(self._get_params(), *args, **kwargs)

    def __repr__(self) -> str:
        return repr(self.module)
