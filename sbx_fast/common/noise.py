"""Action noise for off-policy exploration (added in the policy's [-1, 1] action space), as in SB3."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Iterable

import numpy as np


class ActionNoise(ABC):
    """Base class: ``noise()`` returns one sample; ``reset()`` is called at each episode's end."""

    def reset(self) -> None:
        """Reset the noise process (stateless noises do nothing)."""

    @abstractmethod
    def __call__(self) -> np.ndarray: ...


class NormalActionNoise(ActionNoise):
    """Independent Gaussian noise.

    :param mean: mean of the noise, one value per action dimension.
    :param sigma: standard deviation, one value per action dimension.
    :param dtype: dtype of the samples.
    """

    def __init__(self, mean: np.ndarray, sigma: np.ndarray, dtype: type = np.float32) -> None:
        self._mu, self._sigma, self._dtype = np.asarray(mean), np.asarray(sigma), dtype

    def __call__(self) -> np.ndarray:
        return np.random.normal(self._mu, self._sigma).astype(self._dtype)

    def __repr__(self) -> str:
        return f"NormalActionNoise(mu={self._mu}, sigma={self._sigma})"


class OrnsteinUhlenbeckActionNoise(ActionNoise):
    """Temporally correlated noise: x += theta (mu - x) dt + sigma sqrt(dt) N(0, 1).

    :param mean: the mean the process reverts to.
    :param sigma: scale of the noise.
    :param theta: rate of mean reversion.
    :param dt: time step of the process.
    :param initial_noise: the starting value (zeros by default).
    :param dtype: dtype of the samples.
    """

    def __init__(
        self,
        mean: np.ndarray,
        sigma: np.ndarray,
        theta: float = 0.15,
        dt: float = 1e-2,
        initial_noise: np.ndarray | None = None,
        dtype: type = np.float32,
    ) -> None:
        self._theta, self._mu, self._sigma, self._dt, self._dtype = theta, np.asarray(mean), np.asarray(sigma), dt, dtype
        self.initial_noise = initial_noise
        self.noise_prev = np.zeros_like(self._mu)
        self.reset()

    def __call__(self) -> np.ndarray:
        noise = (
            self.noise_prev
            + self._theta * (self._mu - self.noise_prev) * self._dt
            + self._sigma * np.sqrt(self._dt) * np.random.normal(size=self._mu.shape)
        )
        self.noise_prev = noise
        return noise.astype(self._dtype)

    def reset(self) -> None:
        self.noise_prev = self.initial_noise if self.initial_noise is not None else np.zeros_like(self._mu)

    def __repr__(self) -> str:
        return f"OrnsteinUhlenbeckActionNoise(mu={self._mu}, sigma={self._sigma})"


class VectorizedActionNoise(ActionNoise):
    """One independent copy of ``base_noise`` per environment.

    :param base_noise: the noise to copy.
    :param n_envs: number of environments.
    """

    def __init__(self, base_noise: ActionNoise, n_envs: int) -> None:
        try:  # a ValueError for any wrong n_envs (None included), as SB3
            self.n_envs = int(n_envs)
        except (TypeError, ValueError) as e:
            raise ValueError(f"Expected n_envs=int > 0, got {n_envs!r}") from e
        if self.n_envs <= 0:
            raise ValueError(f"Expected n_envs=int > 0, got {n_envs!r}")
        if base_noise is None:  # SB3's errors: ValueError for None, TypeError for anything else that is no noise
            raise ValueError("Expected base_noise to be an ActionNoise, got None")
        if not isinstance(base_noise, ActionNoise):
            raise TypeError(f"Expected base_noise to be an ActionNoise, got {type(base_noise).__name__}")
        self.base_noise = base_noise
        self.noises = [copy.deepcopy(base_noise) for _ in range(self.n_envs)]

    @property
    def noises(self) -> list[ActionNoise]:
        """The per-env noises (settable with a list of ``n_envs`` noises of the base noise's type)."""
        return self._noises

    @noises.setter
    def noises(self, noises: list[ActionNoise]) -> None:
        noises = list(noises)  # TypeError for None, as SB3
        assert len(noises) == self.n_envs, f"Expected a list of {self.n_envs} ActionNoises, found {len(noises)}."
        wrong = [i for i, noise in enumerate(noises) if not isinstance(noise, type(self.base_noise))]
        if wrong:
            raise ValueError(f"Noises must all be of type {type(self.base_noise).__name__}; not so at indices {wrong}")
        self._noises = noises

    def reset(self, indices: Iterable[int] | None = None) -> None:
        """Reset the noise of the given envs (all by default).

        :param indices: env indices to reset.
        """
        for index in range(self.n_envs) if indices is None else indices:
            self.noises[index].reset()

    def __call__(self) -> np.ndarray:
        return np.stack([noise() for noise in self.noises])
