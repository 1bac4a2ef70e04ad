"""A stand-in for the person who rates the trials: a function of what they see, the trial's forward speed,
blurred by perception noise and quantized to the five buttons (so that many trials tie).

The thesis' operators rated the real robot's gait from -2 to 2 by eye; their ratings grew with the forward
speed they saw and were coarse. ``rating_of_speed`` is that mapping, pure; ``SyntheticRater`` adds the noise
(a seeded generator) and the rule that a fall is the worst rating.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["RATINGS", "rating_of_speed", "SyntheticRater"]

#: the five buttons
RATINGS = (-2, -1, 0, 1, 2)


def rating_of_speed(speed: Any, midpoint: float = 0.2, step: float = 0.15) -> Any:
    """
    The button a rater presses for a perceived forward speed: ``round((speed - midpoint) / step)`` clipped to
    [-2, 2] (0 for ``midpoint``, 2 from ``midpoint + 1.5 step`` on).

    :param speed: perceived forward speed (m/s), a number or an array
    :param midpoint: the speed rated 0 (m/s)
    :param step: the speed difference between two buttons (m/s), positive
    :return: the ratings, integers in [-2, 2] (same shape as ``speed``)
    """
    if not step > 0:
        raise ValueError(f"step must be a positive speed difference (m/s), got {step}")
    rating = np.clip(np.rint((np.asarray(speed, dtype=np.float64) - midpoint) / step), -2, 2).astype(np.int64)
    return int(rating) if rating.ndim == 0 else rating


@dataclass
class SyntheticRater:
    """
    Rate a trial from its true forward speed as a person would: perceive it with Gaussian noise, press the
    nearest button (``rating_of_speed``), and press -2 when the robot fell.

    :param midpoint: the speed rated 0 (m/s)
    :param step: the speed difference between two buttons (m/s)
    :param noise_std: standard deviation of the perceived speed's noise (m/s)
    :param fall_rating: the rating of a trial in which the robot fell (None: rate its speed)
    :param seed: seed of the noise
    """

    midpoint: float = 0.2
    step: float = 0.15
    noise_std: float = 0.05
    fall_rating: int | None = -2
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.noise_std < 0:
            raise ValueError(f"noise_std must be >= 0, got {self.noise_std}")
        if self.fall_rating is not None and self.fall_rating not in RATINGS:
            raise ValueError(f"fall_rating must be one of {RATINGS} or None, got {self.fall_rating}")
        rating_of_speed(0.0, self.midpoint, self.step)  # checks step
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, speed: float, fell: bool = False) -> int:
        """
        :param speed: the trial's true mean forward speed (m/s)
        :param fell: whether the robot fell during the trial
        :return: the rating, in [-2, 2]
        """
        perceived = float(speed) + (self.rng.normal(0.0, self.noise_std) if self.noise_std > 0 else 0.0)
        if fell and self.fall_rating is not None:
            return int(self.fall_rating)
        return int(rating_of_speed(perceived, self.midpoint, self.step))
