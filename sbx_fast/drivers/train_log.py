"""One logging path for the training metrics of every driver (host or device, off- or on-policy)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sbx_fast.drivers.contract import MetricSpec

__all__ = ["phase_means", "record_train_metrics"]


def record_train_metrics(logger: Any, spec: MetricSpec, metrics: Mapping[str, Any], policy_updated: bool = True) -> None:
    """Record the metrics the algorithm names in ``spec.keys`` under their logger keys.

    :param logger: the model's logger.
    :param spec: the algorithm's metric spec.
    :param metrics: metric name -> value (a device scalar: the logger reads it when it dumps).
    :param policy_updated: whether the phase had a policy step; without one, policy-step metrics are not logged.
    """
    for name, value in metrics.items():
        key = spec.keys.get(name)
        if key is None or (name in spec.policy_step and not policy_updated):
            continue
        logger.record(key, value)


def phase_means(spec: MetricSpec, metrics: Mapping[str, Any], phases: np.ndarray, had_policy: np.ndarray) -> dict[str, float]:
    """Means over several training phases of per-phase metrics (the device driver's chunks), policy-step metrics
    over the phases that had a policy step.

    :param spec: the algorithm's metric spec.
    :param metrics: metric name -> per-phase values (one row per step of the chunk).
    :param phases: indices of the rows that had a training phase.
    :param had_policy: for each of those phases, whether it had a policy step.
    :return: metric name -> mean (policy-step metrics left out where no phase had a policy step).
    """
    means = {}
    for name, value in metrics.items():
        value = np.asarray(value)[phases]
        if name in spec.policy_step:
            if not had_policy.any():
                continue
            value = value[had_policy]
        means[name] = float(np.mean(value))
    return means
