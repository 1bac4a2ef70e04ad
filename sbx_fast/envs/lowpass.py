"""A second-order Butterworth low-pass filter on the actions: the hand-tuned action smoothing of thesis 4.5.3
(SAC with a 2 Hz low-pass filter on the neck, against gSDE).

The filter is the bilinear transform of the analog second-order Butterworth prototype, with the cutoff
prewarped so that the digital filter is exactly -3 dB at ``cutoff_hz`` (the coefficients of
``scipy.signal.butter(2, cutoff_hz, fs=sample_hz)``, written out here: scipy is not a dependency). It runs
in transposed direct form II, one step per control step, per action dimension. The pure functions take
``xp`` (``numpy`` or ``jax.numpy``) so a JAX env can use them too.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["Butterworth2", "butterworth2", "filter_init", "filter_step", "frequency_response", "LowPassAction"]


class Butterworth2(NamedTuple):
    """
    Coefficients of ``y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2]``.

    :param b: (b0, b1, b2), the numerator
    :param a: (a1, a2), the denominator (a0 = 1)
    """

    b: tuple[float, float, float]
    a: tuple[float, float]


def butterworth2(cutoff_hz: float, sample_hz: float) -> Butterworth2:
    """
    A second-order Butterworth low-pass filter.

    :param cutoff_hz: the -3 dB frequency (Hz), below the Nyquist frequency ``sample_hz / 2``
    :param sample_hz: the rate the filter is stepped at (Hz), e.g. the control frequency
    """
    if not (sample_hz > 0 and 0 < cutoff_hz < 0.5 * sample_hz):
        raise ValueError(
            f"a low-pass filter needs 0 < cutoff_hz < sample_hz / 2 (the Nyquist frequency), got cutoff_hz={cutoff_hz}, "
            f"sample_hz={sample_hz}"
        )
    k = np.tan(np.pi * cutoff_hz / sample_hz)  # prewarped analog cutoff
    norm = 1.0 / (1.0 + np.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    return Butterworth2(
        b=(float(b0), float(2.0 * b0), float(b0)),
        a=(float(2.0 * (k * k - 1.0) * norm), float((1.0 - np.sqrt(2.0) * k + k * k) * norm)),
    )


def filter_init(coefficients: Butterworth2, value: Any, xp: Any = np) -> Any:
    """
    The filter's state at rest on a constant input ``value`` (the output then stays ``value``).

    :param coefficients: from ``butterworth2``
    :param value: (...,) the constant input, one entry per filtered channel
    :return: (2, ...) the state
    """
    (b0, _, b2), (_, a2) = coefficients
    value = xp.asarray(value)
    return xp.stack([(1.0 - b0) * value, (b2 - a2) * value])


def filter_step(coefficients: Butterworth2, state: Any, x: Any, xp: Any = np) -> tuple[Any, Any]:
    """
    One step of the filter (transposed direct form II), for every channel at once.

    :param coefficients: from ``butterworth2``
    :param state: (2, ...) the state (``filter_init``)
    :param x: (...,) this step's input
    :param xp: ``numpy`` or ``jax.numpy``
    :return: the output and the new state
    """
    (b0, b1, b2), (a1, a2) = coefficients
    y = b0 * x + state[0]
    return y, xp.stack([b1 * x - a1 * y + state[1], b2 * x - a2 * y])


def frequency_response(coefficients: Butterworth2, frequency_hz: Any, sample_hz: float) -> Any:
    """The filter's complex gain at ``frequency_hz``: ``H(e^{j w}) = B(z) / A(z)`` with ``z = e^{j 2 pi f / fs}``."""
    (b0, b1, b2), (a1, a2) = coefficients
    z = np.exp(-1j * 2 * np.pi * np.asarray(frequency_hz, dtype=np.float64) / sample_hz)  # z^-1
    return (b0 + b1 * z + b2 * z * z) / (1.0 + a1 * z + a2 * z * z)


class LowPassAction(gym.ActionWrapper):
    """
    Low-pass filter the agent's actions before the env receives them (a second-order Butterworth filter,
    one per action dimension, stepped once per ``step``).

    At every ``reset`` the filter starts at rest on ``initial_action``, so a policy that keeps sending it
    changes nothing. The agent's action space is the env's; the filtered action is clipped to its bounds
    (a Butterworth filter overshoots a step by about 4%). ``info["filtered_action"]`` holds what the env
    received.

    :param env: the env; its action space must be a ``Box``
    :param cutoff_hz: the filter's -3 dB frequency (Hz); the thesis' neck used 2 Hz
    :param sample_hz: the rate of ``step`` calls (Hz); default the env's control frequency
        (``env.unwrapped.task.config.control_frequency``, as the elastic robots have it), else its
        ``metadata["render_fps"]``
    :param initial_action: the action the filter rests on at reset; default 0 where the bounds allow it (for
        the neck, no change of tensions), else the middle of the bounds
    """

    def __init__(
        self,
        env: gym.Env,
        cutoff_hz: float = 2.0,
        sample_hz: float | None = None,
        initial_action: np.ndarray | None = None,
    ):
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Box):
            raise ValueError(f"LowPassAction needs a Box action space, got {space}")
        if sample_hz is None:
            sample_hz = _control_frequency(env)
        self.coefficients = butterworth2(cutoff_hz, sample_hz)
        self.cutoff_hz, self.sample_hz = float(cutoff_hz), float(sample_hz)
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        if initial_action is None:
            middle = np.where(np.isfinite(low) & np.isfinite(high), 0.5 * (low + high), 0.0)
            initial_action = np.where((low <= 0) & (high >= 0), 0.0, middle)
        self.initial_action = np.broadcast_to(np.asarray(initial_action, dtype=np.float64), space.shape).copy()
        self._state = filter_init(self.coefficients, self.initial_action)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        self._state = filter_init(self.coefficients, self.initial_action)
        return self.env.reset(seed=seed, options=options)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        filtered = self.action(action)
        obs, reward, terminated, truncated, info = self.env.step(filtered)
        return obs, reward, terminated, truncated, {**info, "filtered_action": filtered}

    def action(self, action: np.ndarray) -> np.ndarray:
        x = np.asarray(action, dtype=np.float64).reshape(self.env.action_space.shape)
        y, self._state = filter_step(self.coefficients, self._state, x)
        space = self.env.action_space
        return np.clip(y, space.low, space.high).astype(space.dtype)


def _control_frequency(env: gym.Env) -> float:
    config = getattr(getattr(env.unwrapped, "task", None), "config", None)
    frequency = getattr(config, "control_frequency", None) or env.metadata.get("render_fps")
    if not frequency:
        raise ValueError("LowPassAction could not find the env's control frequency; pass sample_hz (steps per second)")
    return float(frequency)
