"""Drivers: the loops that run an algorithm's pure functions against an environment.

A model gets its driver once, when it meets its env (construction, ``load``, ``set_env``): a gymnasium env or
VecEnv gets a host driver, a JAX env (:func:`sbx_fast.envs.batched.is_jax_env`) a device driver whose whole
training loop is compiled. Drivers depend on the algorithm only through :mod:`sbx_fast.drivers.contract`.
"""

from __future__ import annotations

from typing import Any

from sbx_fast.drivers.device_off_policy import DeviceOffPolicyDriver
from sbx_fast.drivers.device_on_policy import DeviceOnPolicyDriver
from sbx_fast.drivers.host_off_policy import HostOffPolicyDriver
from sbx_fast.drivers.host_on_policy import HostOnPolicyDriver
from sbx_fast.envs.batched import BatchedJaxEnv

__all__ = [
    "DeviceOffPolicyDriver",
    "DeviceOnPolicyDriver",
    "HostOffPolicyDriver",
    "HostOnPolicyDriver",
    "driver_matches",
    "select_driver",
]


def select_driver(model: Any) -> Any:
    """A fresh driver for ``model`` and its current env (compiles the model's calls).

    :param model: an off-policy or on-policy model (``model.driver_family``: "off_policy" or "on_policy").
    :return: the driver.
    """
    on_device = isinstance(model.env, BatchedJaxEnv)
    if model.driver_family == "off_policy":
        return (DeviceOffPolicyDriver if on_device else HostOffPolicyDriver)(model)
    if model.driver_family == "on_policy":
        return (DeviceOnPolicyDriver if on_device else HostOnPolicyDriver)(model)
    raise ValueError(f"No driver for the model family {model.driver_family!r}")


def driver_matches(driver: Any, env: Any) -> bool:
    """Whether ``driver`` serves ``env`` (False: ``set_env`` to another kind of env selects a new one).

    :param driver: the model's driver.
    :param env: the env (after wrapping).
    """
    return bool(getattr(driver, "on_device", False)) == isinstance(env, BatchedJaxEnv)
