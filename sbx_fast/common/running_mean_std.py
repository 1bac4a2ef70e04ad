"""Running mean and variance of a stream of arrays, as used by ``VecNormalize``."""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    """
    Running mean and variance over the first axis of the arrays it is fed.

    Batches are merged with the parallel-variance formula (Chan et al.), in float64, so
    the result matches the mean and variance of all the data seen, up to the ``epsilon``
    pseudo-count the statistics start from.
    https://en.wikipedia.org/wiki/Algorithms_for_calculating_variance#Parallel_algorithm

    :param epsilon: initial pseudo-count; it keeps the first normalization finite
    :param shape: the shape of one sample (the statistics have this shape)
    """

    def __init__(self, epsilon: float = 1e-4, shape: tuple[int, ...] = ()):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = epsilon

    def copy(self) -> RunningMeanStd:
        """
        :return: an independent copy of these statistics
        """
        new_object = RunningMeanStd(shape=self.mean.shape)
        new_object.mean = self.mean.copy()
        new_object.var = self.var.copy()
        new_object.count = float(self.count)
        return new_object

    def combine(self, other: RunningMeanStd) -> None:
        """
        Merge the statistics of ``other`` into these ones, as if its data had been fed here.

        :param other: the statistics to merge in
        """
        self.update_from_moments(other.mean, other.var, other.count)

    def update(self, arr: np.ndarray) -> None:
        """
        Feed a batch of samples.

        :param arr: array of shape ``(batch_size, *shape)``
        """
        arr = np.asarray(arr)
        batch_mean = np.mean(arr, axis=0, dtype=np.float64)
        batch_var = np.var(arr, axis=0, dtype=np.float64)
        self.update_from_moments(batch_mean, batch_var, arr.shape[0])

    def update_from_moments(self, batch_mean: np.ndarray, batch_var: np.ndarray, batch_count: float) -> None:
        """
        Merge a batch given by its mean, (population) variance and size.

        :param batch_mean: mean of the batch
        :param batch_var: variance of the batch (divided by ``batch_count``, not ``batch_count - 1``)
        :param batch_count: number of samples in the batch
        """
        delta = batch_mean - self.mean
        tot_count = self.count + batch_count

        new_mean = self.mean + delta * batch_count / tot_count
        m_a = self.var * self.count
        m_b = batch_var * batch_count
        m_2 = m_a + m_b + np.square(delta) * self.count * batch_count / tot_count

        self.mean = np.asarray(new_mean, dtype=np.float64)
        self.var = np.asarray(m_2 / tot_count, dtype=np.float64)
        self.count = tot_count

    def __repr__(self) -> str:
        return f"RunningMeanStd(mean={self.mean}, var={self.var}, count={self.count})"
