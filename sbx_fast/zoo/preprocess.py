"""From one env's RL Zoo hyperparameters to the settings of a run, as rl-zoo3's ``_preprocess_hyperparams``.

``n_envs``, ``n_timesteps``, ``normalize`` (a bool, a dict, or a string such as ``"dict(norm_obs=False)"``),
``frame_stack``, ``env_wrapper`` / ``vec_env_wrapper`` (dotted paths, one or a list, each optionally with kwargs),
``callback`` (the same), ``env_kwargs`` and ``monitor_kwargs`` become run settings; ``learning_rate``,
``clip_range``, ``clip_range_vf`` and ``delta_std`` become schedules (``lin_3e-4`` linear to zero, a number
constant); ``train_freq`` lists become tuples; ``policy_kwargs`` / ``replay_buffer_kwargs`` / ``replay_buffer_class``
strings are parsed (never evaluated: see literals.py); ``noise_type`` / ``noise_std`` become an action noise once the
action space is known. The rest are the model's constructor arguments.

Dotted paths of SB3 (``stable_baselines3.common.atari_wrappers.AtariWrapper``) resolve to sbx_fast's classes at
the same paths; any other path is imported as rl-zoo3 does (a file naming a module runs that module's code, as it
would in rl-zoo3: use files you trust).
"""

from __future__ import annotations

import copy
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sbx_fast.common.errors import CliError
from sbx_fast.zoo.literals import parse_value, translate_policy_kwargs

__all__ = ["ZooSettings", "import_dotted", "make_action_noise", "preprocess_hyperparams", "wrapper_function"]

SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "delta_std")
_STRING_KEYS = ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs")


@dataclass
class ZooSettings:
    """A run's settings read from its hyperparameters.

    :param n_envs: number of training envs.
    :param n_timesteps: training budget (the file's, unless the command line overrides it).
    :param normalize: wrap the envs in VecNormalize.
    :param normalize_kwargs: VecNormalize's arguments (with the algorithm's gamma, as rl-zoo3).
    :param frame_stack: VecFrameStack's n_stack, or None.
    :param env_wrapper: function wrapping each env (from ``env_wrapper``), or None.
    :param vec_env_wrapper: function wrapping the VecEnv, or None.
    :param callbacks: (class, kwargs) of each ``callback`` entry.
    :param env_kwargs: keyword arguments of the env's constructor.
    :param monitor_kwargs: keyword arguments of each Monitor.
    :param noise_type: "normal" or "ornstein-uhlenbeck" (action noise), or None.
    :param noise_std: the noise's standard deviation.
    :param model_kwargs: the model constructor's arguments (policy included).
    """

    n_envs: int = 1
    n_timesteps: int = 0
    normalize: bool = False
    normalize_kwargs: dict[str, Any] = field(default_factory=dict)
    frame_stack: int | None = None
    env_wrapper: Callable[[Any], Any] | None = None
    vec_env_wrapper: Callable[[Any], Any] | None = None
    callbacks: list[tuple[type, dict[str, Any]]] = field(default_factory=list)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    monitor_kwargs: dict[str, Any] = field(default_factory=dict)
    noise_type: str | None = None
    noise_std: float = 0.0
    model_kwargs: dict[str, Any] = field(default_factory=dict)

    def make_callbacks(self) -> list[Any]:
        """:return: new instances of the ``callback`` entries."""
        return [cls(**kwargs) for cls, kwargs in self.callbacks]


# SB3's module paths -> sbx_fast's, which mirror them
_ALIASES = {"stable_baselines3.": "sbx_fast.", "sb3_contrib.common.vec_env.": "sbx_fast.common.vec_env."}


def import_dotted(name: str, what: str) -> Any:
    """The class or function ``package.module.Name`` names (SB3's paths resolve to sbx_fast's).

    :param name: the dotted path.
    :param what: what it is for, for the error message (e.g. "env_wrapper").
    :return: the object.
    :raises CliError: if it cannot be imported.
    """
    module_name, _, attr = name.rpartition(".")
    if not module_name:
        raise CliError(f"{what} {name!r} is not a dotted path (package.module.Name)")
    for prefix, replacement in _ALIASES.items():
        if module_name.startswith(prefix):
            module_name = replacement + module_name[len(prefix) :]
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise CliError(f"{what} {name!r}: cannot import {module_name} ({e}); install it, or remove the entry") from None
    if not hasattr(module, attr):
        raise CliError(f"{what} {name!r}: {module_name} has no {attr!r}")
    return getattr(module, attr)


def _entries(value: Any, what: str) -> list[tuple[Any, dict[str, Any]]]:
    """``X``, ``[X, {Y: {k: v}}]`` -> [(X, {}), (Y, {k: v})] (rl-zoo3's wrapper and callback lists)."""
    if value is None:
        return []
    out = []
    for entry in value if isinstance(value, list) else [value]:
        if isinstance(entry, dict):
            if len(entry) != 1:
                raise CliError(f"{what} entry {entry!r} must map one name to its kwargs (check the YAML indentation)")
            ((name, kwargs),) = entry.items()
            out.append((name, dict(kwargs or {})))
        else:
            out.append((entry, {}))
    return [(import_dotted(name, what) if isinstance(name, str) else name, kwargs) for name, kwargs in out]


def wrapper_function(value: Any, what: str = "env_wrapper") -> Callable[[Any], Any] | None:
    """rl-zoo3's ``get_wrapper_class``: one function applying every wrapper of an ``env_wrapper`` entry in order.

    :param value: the entry: a dotted path, a class, a ``{path: kwargs}`` mapping, or a list of those.
    :param what: the key, for error messages.
    :return: the function, or None for no wrapper.
    """
    wrappers = _entries(value, what)
    if not wrappers:
        return None

    def wrap(env: Any) -> Any:
        for cls, kwargs in wrappers:
            env = cls(env, **kwargs)
        return env

    return wrap


def _schedule(key: str, value: Any) -> Any:
    from sbx_fast.common.utils import ConstantSchedule, LinearSchedule

    if isinstance(value, str):
        kind, _, initial = value.partition("_")
        if kind != "lin":
            raise CliError(f"{key}: {value!r} is not a schedule: write lin_<initial value> (e.g. lin_3e-4) or a number")
        try:
            # rl-zoo3's SimpleLinearSchedule: progress_remaining * initial, i.e. linear from initial to 0
            return LinearSchedule(float(initial), 0.0, 1.0)
        except ValueError:
            raise CliError(f"{key}: {value!r}: the initial value after lin_ must be a number") from None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CliError(f"invalid value for {key}: {value!r} (a number or lin_<number>)")
    return value if value < 0 else ConstantSchedule(float(value))  # negative: kept (e.g. clip_range_vf off)


def _normalize(value: Any, gamma: Any) -> tuple[bool, dict[str, Any]]:
    if isinstance(value, str):
        value = parse_value(value)
        if not isinstance(value, dict):
            raise CliError(f'normalize: {value!r} must be a bool or VecNormalize\'s kwargs, e.g. "dict(norm_reward=False)"')
    if isinstance(value, dict):
        kwargs = dict(value)
        enabled = True
    else:
        enabled, kwargs = bool(value), {}
    if enabled and gamma is not None:
        kwargs["gamma"] = gamma
    return enabled, kwargs


def preprocess_hyperparams(hyperparams: dict[str, Any], n_timesteps: int = -1) -> ZooSettings:
    """rl-zoo3's ``_preprocess_hyperparams``.

    :param hyperparams: one env's hyperparameters (not modified).
    :param n_timesteps: the command line's budget; > 0 overrides the file's ``n_timesteps``.
    :return: the settings, ``model_kwargs`` holding the constructor's arguments.
    :raises CliError: for a value rl-zoo3 would refuse too (a bad schedule, a missing n_timesteps, ...).
    """
    kwargs = copy.deepcopy(hyperparams)
    settings = ZooSettings(n_envs=int(kwargs.pop("n_envs", 1)))
    if settings.n_envs < 1:
        raise CliError(f"n_envs must be >= 1, got {settings.n_envs}")
    for key in SCHEDULE_KEYS:
        if key in kwargs:
            kwargs[key] = _schedule(key, kwargs[key])
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    file_timesteps = kwargs.pop("n_timesteps", None)
    if n_timesteps > 0:
        settings.n_timesteps = n_timesteps
    elif file_timesteps is None:
        raise CliError("the hyperparameters have no n_timesteps: add one, or pass -n/--n-timesteps")
    else:
        settings.n_timesteps = int(float(file_timesteps))
    if "normalize" in kwargs:
        settings.normalize, settings.normalize_kwargs = _normalize(kwargs.pop("normalize"), kwargs.get("gamma"))
    for key in _STRING_KEYS:
        if isinstance(kwargs.get(key), str):
            kwargs[key] = (
                parse_value(kwargs[key])
                if key != "replay_buffer_class"
                else import_dotted(kwargs[key] if "." in kwargs[key] else f"sbx_fast.common.buffers.{kwargs[key]}", key)
            )
    if isinstance(kwargs.get("policy_kwargs"), dict):
        kwargs["policy_kwargs"] = translate_policy_kwargs(kwargs["policy_kwargs"])
    monitor_kwargs = kwargs.pop("monitor_kwargs", {})
    settings.monitor_kwargs = dict(parse_value(monitor_kwargs) if isinstance(monitor_kwargs, str) else monitor_kwargs)
    settings.env_kwargs = dict(kwargs.pop("env_kwargs", None) or {})
    frame_stack = kwargs.pop("frame_stack", None)
    settings.frame_stack = int(frame_stack) if frame_stack else None
    if isinstance(kwargs.get("policy"), str) and "." in kwargs["policy"]:
        kwargs["policy"] = import_dotted(kwargs["policy"], "policy")
    settings.env_wrapper = wrapper_function(kwargs.pop("env_wrapper", None))
    settings.vec_env_wrapper = wrapper_function(kwargs.pop("vec_env_wrapper", None), "vec_env_wrapper")
    settings.callbacks = _entries(kwargs.pop("callback", None), "callback")
    noise_type = kwargs.pop("noise_type", None)
    noise_std = kwargs.pop("noise_std", 0.0)
    if noise_type is not None:
        settings.noise_type, settings.noise_std = str(noise_type).strip(), float(noise_std)
        if not any(kind in settings.noise_type for kind in ("normal", "ornstein-uhlenbeck")):
            raise CliError(f'unknown noise_type "{noise_type}": normal or ornstein-uhlenbeck')
    settings.model_kwargs = kwargs
    return settings


def make_action_noise(noise_type: str | None, noise_std: float, action_space: Any) -> Any:
    """rl-zoo3's ``_preprocess_action_noise``: the noise object for a Box action space.

    :param noise_type: "normal", "ornstein-uhlenbeck" (or a string containing one), or None.
    :param noise_std: its standard deviation, the same for every action dimension.
    :param action_space: the env's action space.
    :return: the ActionNoise, or None.
    """
    if noise_type is None:
        return None
    import numpy as np
    from gymnasium import spaces

    from sbx_fast.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    if not isinstance(action_space, spaces.Box):
        raise CliError(f"action noise (noise_type {noise_type!r}) needs a Box action space, not {action_space}")
    n_actions = action_space.shape[0]
    cls = NormalActionNoise if "normal" in noise_type else OrnsteinUhlenbeckActionNoise
    return cls(mean=np.zeros(n_actions), sigma=noise_std * np.ones(n_actions))
