"""What the elastic robots' task descriptions share, written once for both forms of each env (``xp`` is
``numpy`` or ``jax.numpy``; numpy only at import: the CPU envs must not need JAX)."""

from __future__ import annotations

import dataclasses
from typing import Any

from sbx_fast.envs.randomization import as_randomization

__all__ = ["ControlTiming", "RobotTask", "split_env_kwargs", "check_sim_to_real_options", "delay"]


class ControlTiming:
    """
    Mixin of the robots' frozen config dataclasses, which have ``control_frequency`` (Hz) and
    ``n_substeps`` (physics steps per control step) fields: the periods that follow from them, and
    ``replace``.
    """

    def _check_substeps(self) -> None:
        n = self.n_substeps
        if int(n) != n or n < 1:
            raise ValueError(f"{type(self).__name__}.n_substeps must be a positive integer, got {n}")

    @property
    def control_dt(self) -> float:
        """Seconds between two policy actions."""
        return 1.0 / self.control_frequency

    @property
    def timestep(self) -> float:
        """Physics timestep (s): the control period divided into ``n_substeps`` equal steps."""
        return self.control_dt / self.n_substeps

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


class RobotTask:
    """
    Mixin of the robots' frozen task dataclasses, which have ``config`` (a ``ControlTiming``),
    ``episode_seconds`` and ``action_latency`` fields: the episode's length in control steps and the
    latency buffer.
    """

    @property
    def max_episode_steps(self) -> int:
        """Control steps of an episode: ``episode_seconds`` at the config's control frequency."""
        return int(round(self.episode_seconds * self.config.control_frequency))

    def delay(self, xp: Any, action_buffer: Any, action: Any) -> tuple[Any, Any]:
        """
        Push ``action`` into the latency buffer (``action_latency`` rows, oldest first).

        :param xp: ``numpy`` or ``jax.numpy``
        :param action_buffer: the buffer
        :param action: this control step's action
        :return: the action to apply now and the new buffer
        """
        return delay(xp, self.action_latency, action_buffer, action)


def split_env_kwargs(
    robot: str, task_cls: type, config: Any, kwargs: dict[str, Any], fixed: tuple[str, ...] = ("config",)
) -> tuple[Any, dict[str, Any]]:
    """
    Split an env constructor's keyword arguments into overrides of the robot's physical ``config`` and
    options of its task dataclass ``task_cls``; anything else is an error that lists both.

    :param robot: the robot's name, for the error message
    :param fixed: fields of ``task_cls`` that are not options (given separately)
    :return: the config with its overrides, and the task options (``randomization`` as a ``Randomization``)
    """
    config_fields = {f.name for f in dataclasses.fields(type(config))}
    task_fields = {f.name for f in dataclasses.fields(task_cls)} - set(fixed)
    unknown = set(kwargs) - config_fields - task_fields
    if unknown:
        raise TypeError(
            f"Unknown {robot} env arguments {sorted(unknown)}; task options are {sorted(task_fields)} and "
            f"{robot} parameters are the fields of {type(config).__name__}: {sorted(config_fields)}"
        )
    config = dataclasses.replace(config, **{k: v for k, v in kwargs.items() if k in config_fields})
    options = {k: v for k, v in kwargs.items() if k in task_fields}
    if "randomization" in options:
        options["randomization"] = as_randomization(options["randomization"])
    return config, options


def delay(xp: Any, latency: int, action_buffer: Any, action: Any) -> tuple[Any, Any]:
    """
    Push ``action`` into a latency buffer of ``latency`` rows (oldest first).

    :return: the action to apply now (``action`` itself when ``latency`` is 0) and the new buffer
    """
    if latency == 0:
        return action, action_buffer
    return action_buffer[0], xp.concatenate([action_buffer[1:], action[None]], axis=0)


def check_sim_to_real_options(task: Any) -> None:
    """Reject an ``action_latency`` that is not a whole number of control steps and a negative noise."""
    if task.action_latency < 0 or int(task.action_latency) != task.action_latency:
        raise ValueError(f"action_latency must be a non-negative integer of control steps, got {task.action_latency}")
    if task.obs_noise_std < 0:
        raise ValueError(f"obs_noise_std must be >= 0, got {task.obs_noise_std}")
