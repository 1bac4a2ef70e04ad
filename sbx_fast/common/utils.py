"""Schedules, seeding and small helpers, with Stable-Baselines3's names and meaning."""

from __future__ import annotations

import glob
import os
import platform
import random
import warnings
from collections.abc import Iterable
from importlib import metadata
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbx_fast.common._compat import missing_names
from sbx_fast.common.errors import SbxFastInputError, check
from sbx_fast.common.type_aliases import Schedule, TrainFreq, TrainFrequencyUnit
from sbx_fast.version import __version__


class ConstantSchedule:
    """A schedule that always returns ``val``. Picklable, unlike a lambda.

    :param val: the constant value.
    """

    def __init__(self, val: float) -> None:
        self.val = val

    @property
    def value(self) -> float:
        """The constant (sbx_fast's earlier name for ``val``; files saved with it still load)."""
        return self.val

    def __call__(self, _: float) -> float:
        return self.val

    def __repr__(self) -> str:
        return f"ConstantSchedule(val={self.val})"


class FloatSchedule:
    """A schedule whose values are Python floats: wraps a number (as a :class:`ConstantSchedule`) or a schedule.

    The learning rate and PPO's clip ranges are kept wrapped in it, so that a schedule returning numpy or JAX
    scalars still gives floats (as SB3 does). Wrapping a ``FloatSchedule`` shares its inner schedule.

    :param value_schedule: a number, or a function of ``progress_remaining`` (1 at the start, 0 at the end).
    """

    def __init__(self, value_schedule: Schedule | float) -> None:
        if isinstance(value_schedule, FloatSchedule):
            self.value_schedule: Schedule = value_schedule.value_schedule
        elif isinstance(value_schedule, (float, int, np.floating, np.integer)) and not isinstance(value_schedule, bool):
            self.value_schedule = ConstantSchedule(float(value_schedule))
        elif callable(value_schedule):
            self.value_schedule = value_schedule
        else:
            raise SbxFastInputError(f"a schedule must be a number or a function of progress_remaining, got {value_schedule!r}")

    def __call__(self, progress_remaining: float) -> float:
        return float(self.value_schedule(progress_remaining))

    def __repr__(self) -> str:
        return f"FloatSchedule({self.value_schedule})"


class LinearSchedule:
    """Linear interpolation from ``start`` to ``end`` over the first ``end_fraction`` of training.

    :param start: value when ``progress_remaining`` is 1 (start of training).
    :param end: value reached when a fraction ``end_fraction`` of training has passed.
    :param end_fraction: fraction of ``total_timesteps`` over which to interpolate.
    """

    def __init__(self, start: float, end: float, end_fraction: float) -> None:
        self.start, self.end, self.end_fraction = float(start), float(end), float(end_fraction)

    def __call__(self, progress_remaining: float) -> float:
        if (1 - progress_remaining) > self.end_fraction:
            return self.end
        return self.start + (1 - progress_remaining) * (self.end - self.start) / self.end_fraction

    def __repr__(self) -> str:
        return f"LinearSchedule(start={self.start}, end={self.end}, end_fraction={self.end_fraction})"


def as_schedule(value_schedule: Schedule | float, name: str = "learning_rate") -> FloatSchedule:
    """A number or a callable as a :class:`FloatSchedule`, with an error that names the argument.

    :param value_schedule: a constant (float or int) or a function of ``progress_remaining``.
    :param name: the argument's name, for the error message.
    :return: the schedule.
    """
    if not (callable(value_schedule) or isinstance(value_schedule, (float, int, np.floating, np.integer))) or (
        isinstance(value_schedule, bool)
    ):
        raise SbxFastInputError(
            f"{name} must be a number or a function of progress_remaining (a schedule), got {value_schedule!r}"
        )
    return FloatSchedule(value_schedule)


# SB3 deprecated these three functions in favour of the classes above; they stay (with SB3's warning) for old scripts.
def _deprecated(old: str, new: str) -> None:
    warnings.warn(f"{old}() is deprecated, please use {new}() instead", stacklevel=3)


def get_linear_fn(start: float, end: float, end_fraction: float) -> Schedule:
    """Deprecated (as in SB3): use :class:`LinearSchedule`.

    :param start: value at the start of training.
    :param end: value at the end of the interpolation.
    :param end_fraction: fraction of training over which to interpolate.
    :return: the schedule.
    """
    _deprecated("get_linear_fn", "LinearSchedule")
    return LinearSchedule(start, end, end_fraction)


def constant_fn(val: float) -> Schedule:
    """Deprecated (as in SB3): use :class:`ConstantSchedule`.

    :param val: the constant value.
    :return: the schedule.
    """
    _deprecated("constant_fn", "ConstantSchedule")
    return ConstantSchedule(val)


def get_schedule_fn(value_schedule: Schedule | float, name: str = "learning_rate") -> Schedule:
    """Deprecated (as in SB3): use :class:`FloatSchedule`.

    :param value_schedule: a constant (float or int) or a function of ``progress_remaining``.
    :param name: the argument's name, for the error message.
    :return: the schedule, returning floats.
    """
    _deprecated("get_schedule_fn", "FloatSchedule")
    return as_schedule(value_schedule, name)


# Where schedules are checked: the ends and 19 points between (a schedule that dips below zero mid-run is caught).
SCHEDULE_CHECK_POINTS = tuple(float(p) for p in np.round(np.linspace(1.0, 0.0, 21), 4))


def check_schedule(schedule: Schedule, name: str, strictly_positive: bool = False) -> None:
    """Reject a schedule that returns a negative (or, with ``strictly_positive``, zero) or non-finite value at any
    of :data:`SCHEDULE_CHECK_POINTS` of ``progress_remaining``.

    :param schedule: the schedule to check.
    :param name: the argument's name, for the error message.
    :param strictly_positive: also refuse 0 before the end of training (at ``progress_remaining`` 0 a linear
        schedule such as the RL Zoo's ``lin_0.2`` clip range reaches 0, which SB3 accepts).
    """
    for progress in SCHEDULE_CHECK_POINTS:
        value = float(schedule(progress))
        positive = value > 0 or (value == 0 and progress == 0.0)
        ok = np.isfinite(value) and (positive if strictly_positive else value >= 0)
        check(
            ok,
            f"{name} must be a finite number {'> 0' if strictly_positive else '>= 0'} (a schedule must return one at "
            f"every progress_remaining in [0, 1]{'; 0 is allowed at 0' if strictly_positive else ''}), got {value} "
            f"at progress_remaining={progress}",
        )


def check_learning_rate(schedule: Schedule, name: str = "learning_rate") -> None:
    """Reject a learning rate that is negative or not finite anywhere in training (a negative rate is gradient
    ascent): checked at the start, the end and 19 points between.

    :param schedule: the schedule to check.
    :param name: the argument's name, for the error message.
    """
    check_schedule(schedule, name)


def convert_train_freq(train_freq: int | tuple[int, str] | TrainFreq) -> TrainFreq:
    """Parse SB3's ``train_freq``: an int (env steps) or a tuple ``(n, "step" | "episode")``.

    :param train_freq: the user's value.
    :return: the parsed frequency.
    """
    if isinstance(train_freq, TrainFreq):
        return train_freq
    if isinstance(train_freq, (int, np.integer)) and not isinstance(train_freq, bool):
        train_freq = (int(train_freq), "step")
    if not (isinstance(train_freq, (tuple, list)) and len(train_freq) == 2):
        raise SbxFastInputError(f"train_freq must be an int or a tuple (n, 'step' | 'episode'), got {train_freq!r}")
    frequency, unit = train_freq
    try:
        unit_enum = TrainFrequencyUnit(unit)
    except ValueError as e:
        raise SbxFastInputError(
            f"The unit of train_freq must be 'step' or 'episode', got {unit!r} (in train_freq={tuple(train_freq)!r})"
        ) from e
    if not isinstance(frequency, (int, np.integer)) or isinstance(frequency, bool) or frequency < 1:
        raise SbxFastInputError(f"The frequency of train_freq must be an int >= 1, got {frequency!r}")
    return TrainFreq(int(frequency), unit_enum)


def should_collect_more_steps(train_freq: TrainFreq, num_collected_steps: int, num_collected_episodes: int) -> bool:
    """Whether a rollout of ``train_freq`` is still incomplete.

    :param train_freq: how much to collect.
    :param num_collected_steps: vec-env steps collected so far in this rollout.
    :param num_collected_episodes: episodes finished so far in this rollout.
    :return: True while more steps must be collected.
    """
    if train_freq.unit == TrainFrequencyUnit.STEP:
        return num_collected_steps < train_freq.frequency
    return num_collected_episodes < train_freq.frequency


def safe_mean(arr: np.ndarray | list | Iterable[Any]) -> float:
    """Mean that returns NaN (not a warning) on an empty input.

    :param arr: the values.
    :return: their mean, or NaN.
    """
    arr = list(arr)
    return np.nan if len(arr) == 0 else float(np.mean(arr))


def set_random_seed(seed: int) -> None:
    """Seed Python's and NumPy's global generators (JAX randomness is always an explicit key).

    :param seed: the seed.
    """
    random.seed(seed)
    np.random.seed(seed)


def get_latest_run_id(log_path: str = "", log_name: str = "") -> int:
    """Highest run number N among folders ``{log_path}/{log_name}_N`` (0 if none).

    :param log_path: the tensorboard folder.
    :param log_name: the run's name prefix.
    :return: the latest run id.
    """
    max_run_id = 0
    for path in glob.glob(os.path.join(log_path, f"{glob.escape(log_name)}_[0-9]*")):
        file_name = os.path.basename(path)
        ext = file_name.split("_")[-1]
        if log_name == "_".join(file_name.split("_")[:-1]) and ext.isdigit() and int(ext) > max_run_id:
            max_run_id = int(ext)
    return max_run_id


def configure_logger(
    verbose: int = 0, tensorboard_log: str | None = None, tb_log_name: str = "", reset_num_timesteps: bool = True
):
    """The logger ``learn()`` uses unless the user set one: stdout when verbose, tensorboard when asked.

    :param verbose: 0 silent, 1 info.
    :param tensorboard_log: folder for tensorboard runs, or None.
    :param tb_log_name: name of the run (a number is appended).
    :param reset_num_timesteps: False continues the latest run's folder.
    :return: the logger.
    """
    from sbx_fast.common.logger import configure

    save_path, format_strings = None, ["stdout"]
    if tensorboard_log is not None:
        latest_run_id = get_latest_run_id(tensorboard_log, tb_log_name)
        if not reset_num_timesteps:
            latest_run_id -= 1
        save_path = os.path.join(tensorboard_log, f"{tb_log_name}_{latest_run_id + 1}")
        format_strings = ["stdout", "tensorboard"] if verbose >= 1 else ["tensorboard"]
    elif verbose == 0:
        format_strings = [""]
    return configure(save_path, format_strings=format_strings)


def check_for_correct_spaces(env: Any, observation_space: gym.Space, action_space: gym.Space) -> None:
    """Raise ValueError (as SB3 does) unless ``env`` has the given spaces.

    :param env: the environment.
    :param observation_space: the expected observation space.
    :param action_space: the expected action space.
    """
    if observation_space != env.observation_space:
        raise SbxFastInputError(f"Observation spaces do not match: {observation_space} != {env.observation_space}")
    if action_space != env.action_space:
        raise SbxFastInputError(f"Action spaces do not match: {action_space} != {env.action_space}")


def check_shape_equal(space1: gym.Space, space2: gym.Space) -> None:
    """Raise unless two Box spaces have the same shape; Dict spaces must have the same keys, checked entry by entry.
    Other spaces are not checked.

    :param space1: a space.
    :param space2: the other space.
    """
    if isinstance(space1, spaces.Dict):
        check(isinstance(space2, spaces.Dict), f"spaces must be of the same type: {type(space1)} != {type(space2)}")
        check(
            space1.spaces.keys() == space2.spaces.keys(),
            f"spaces must have the same keys: {list(space1.spaces)} != {list(space2.spaces)}",
        )
        for key, subspace in space1.spaces.items():
            check_shape_equal(subspace, space2.spaces[key])
    elif isinstance(space1, spaces.Box):
        check(space1.shape == space2.shape, f"spaces must have the same shape: {space1.shape} != {space2.shape}")


def explained_variance(y_pred: np.ndarray, y_true: np.ndarray) -> float:
    """Fraction of the variance of ``y_true`` that ``y_pred`` explains: 1 - Var[y_true - y_pred] / Var[y_true].

    1 is a perfect prediction, 0 no better than a constant, below 0 worse; NaN when ``y_true`` is constant.

    :param y_pred: the predictions (1-D).
    :param y_true: the targets (1-D).
    :return: the explained variance.
    """
    y_pred, y_true = np.asarray(y_pred), np.asarray(y_true)
    check(y_true.ndim == 1 and y_pred.ndim == 1, f"expected 1-D arrays, got shapes {y_pred.shape} and {y_true.shape}")
    var_y = np.var(y_true)
    return float("nan") if var_y == 0 else float(1 - np.var(y_true - y_pred) / var_y)


_VECTORIZABLE_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary, spaces.Dict)


def is_vectorized_observation(observation: Any, observation_space: gym.Space) -> bool:
    """Whether ``observation`` is a batch (one observation per env) rather than a single observation.

    :param observation: the observation (an array, or a dict of arrays for a Dict space).
    :param observation_space: the space of one observation.
    :return: True for a batch, False for one observation; a shape that is neither raises a ValueError.
    """
    from sbx_fast.common.preprocessing import batch_observation  # imports JAX, which this module does not need

    if not isinstance(observation_space, _VECTORIZABLE_SPACES):
        raise SbxFastInputError(
            f"Cannot tell whether an observation of {observation_space} is vectorized: "
            "supported spaces are Box, Discrete, MultiDiscrete, MultiBinary and Dict"
        )
    return batch_observation(observation, observation_space)[1]


def is_vectorized_box_observation(observation: np.ndarray, observation_space: spaces.Box) -> bool:
    """:func:`is_vectorized_observation` for a Box space."""
    return is_vectorized_observation(observation, observation_space)


def is_vectorized_discrete_observation(observation: int | np.ndarray, observation_space: spaces.Discrete) -> bool:
    """:func:`is_vectorized_observation` for a Discrete space."""
    return is_vectorized_observation(observation, observation_space)


def is_vectorized_multidiscrete_observation(observation: np.ndarray, observation_space: spaces.MultiDiscrete) -> bool:
    """:func:`is_vectorized_observation` for a MultiDiscrete space."""
    return is_vectorized_observation(observation, observation_space)


def is_vectorized_multibinary_observation(observation: np.ndarray, observation_space: spaces.MultiBinary) -> bool:
    """:func:`is_vectorized_observation` for a MultiBinary space."""
    return is_vectorized_observation(observation, observation_space)


def is_vectorized_dict_observation(observation: dict[str, Any], observation_space: spaces.Dict) -> bool:
    """:func:`is_vectorized_observation` for a Dict space."""
    return is_vectorized_observation(observation, observation_space)


def zip_strict(*iterables: Iterable) -> Iterable:
    """``zip`` that raises a ValueError when the iterables have different lengths.

    :param iterables: the iterables.
    :return: the zip.
    """
    return zip(*iterables, strict=True)


def _installed_version(distribution: str) -> str:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"


def get_system_info(print_info: bool = True) -> tuple[dict[str, str], str]:
    """The versions that matter for a bug report: OS, Python, sbx_fast, JAX, jaxlib, NumPy, Gymnasium.

    Reads the installed versions without importing JAX (no device is set up).

    :param print_info: also print them.
    :return: name -> version, and the same as a Markdown list ("- name: version" lines).
    """
    env_info = {
        "OS": platform.platform(),
        "Python": platform.python_version(),
        "sbx_fast": __version__,
        "JAX": _installed_version("jax"),
        "jaxlib": _installed_version("jaxlib"),
        "Numpy": np.__version__,
        "Gymnasium": gym.__version__,
    }
    env_info_str = "".join(f"- {key}: {value}\n" for key, value in env_info.items())
    if print_info:
        print(env_info_str)
    return env_info, env_info_str


__getattr__ = missing_names(
    __name__,
    {
        "get_device": (
            "it returns a torch device; JAX puts arrays on its default device (jax.devices() lists them; "
            "JAX_PLATFORMS=cpu forces the CPU), and the algorithms' device argument is accepted for SB3 compatibility"
        ),
        "get_parameters_by_name": (
            "it reads torch modules; model.get_parameters() returns all of a model's parameters as nested dicts "
            "of numpy arrays"
        ),
        "obs_as_tensor": (
            "it makes torch tensors; sbx_fast takes numpy observations (jax.numpy.asarray makes JAX arrays of them)"
        ),
        "polyak_update": (
            "it updates torch tensors in place, and JAX arrays are immutable: sbx_fast.agents.state.soft_update"
            "(params, target_params, tau) (or optax.incremental_update) returns the new target parameters"
        ),
        "update_learning_rate": (
            "it sets a torch optimizer's learning rate; sbx_fast's optimizers are optax ones whose learning rate "
            "follows the algorithm's learning_rate, a number or a schedule (a function of progress_remaining)"
        ),
    },
)


def set_nonfinite_policy(policy: str) -> str:
    """What a NaN or an infinity does (see :func:`sbx_fast.common.finite.set_nonfinite_policy`; imported on first use,
    so that this module stays free of JAX for ``sbx-fast --help`` and subprocess env workers).

    :param policy: "raise" (default), "warn" or "off".
    :return: the previous policy.
    """
    from sbx_fast.common.finite import set_nonfinite_policy as set_policy

    return set_policy(policy)


def get_nonfinite_policy(model: Any = None) -> str:
    """The NaN/inf policy that applies to ``model`` (see :func:`sbx_fast.common.finite.get_nonfinite_policy`).

    :param model: a model, or None for the global policy.
    :return: "raise", "warn" or "off".
    """
    from sbx_fast.common.finite import get_nonfinite_policy as get_policy

    return get_policy(model)
