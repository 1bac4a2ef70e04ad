"""Make vectorized environments, and look for gymnasium wrappers around an env."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from sbx_fast.common._compat import NO_ATARI, missing_names
from sbx_fast.common.monitor import Monitor
from sbx_fast.common.vec_env.base_vec_env import VecEnv
from sbx_fast.common.vec_env.dummy_vec_env import DummyVecEnv

# Defined with the vec envs, which need them too (env_util builds on the vec envs, never the other way round)
from sbx_fast.common.vec_env.util import is_wrapped, unwrap_wrapper

__all__ = ["is_wrapped", "make_vec_env", "unwrap_wrapper"]

__getattr__ = missing_names(
    __name__,
    {"make_atari_env": NO_ATARI + ", e.g. make_vec_env(env_id, wrapper_class=gymnasium.wrappers.AtariPreprocessing)"},
)


def make_vec_env(
    env_id: str | Callable[..., gym.Env],
    n_envs: int = 1,
    seed: int | None = None,
    start_index: int = 0,
    monitor_dir: str | None = None,
    wrapper_class: Callable[[gym.Env], gym.Env] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    vec_env_kwargs: dict[str, Any] | None = None,
    monitor_kwargs: dict[str, Any] | None = None,
    wrapper_kwargs: dict[str, Any] | None = None,
) -> VecEnv:
    """
    Create a wrapped, monitored ``VecEnv``.
    By default it uses a ``DummyVecEnv`` which is usually faster
    than a ``SubprocVecEnv``.

    Each env is wrapped in a :class:`~sbx_fast.common.monitor.Monitor` (then in ``wrapper_class``);
    env ``i`` gets the seed ``seed + i`` at the first ``reset()`` of the VecEnv, and its action
    space is seeded with ``seed + start_index + i``.

    :param env_id: either the env ID, the env class or a callable returning an env
    :param n_envs: the number of environments you wish to have in parallel
    :param seed: the initial seed for the random number generator
    :param start_index: start rank index
    :param monitor_dir: Path to a folder where the monitor files will be saved.
        If None, no file will be written, however, the env will still be wrapped
        in a Monitor wrapper to provide additional information about training.
    :param wrapper_class: Additional wrapper to use on the environment.
        This can also be a function with single argument that wraps the environment in many things.
        Note: the wrapper specified by this parameter will be applied after the ``Monitor`` wrapper.
        if some cases (e.g. with TimeLimit wrapper) this can lead to undesired behavior.
        See here for more details: https://github.com/DLR-RM/stable-baselines3/issues/894
    :param env_kwargs: Optional keyword argument to pass to the env constructor
    :param vec_env_cls: A custom ``VecEnv`` class constructor. Default: None (``DummyVecEnv``).
    :param vec_env_kwargs: Keyword arguments to pass to the ``VecEnv`` class constructor.
    :param monitor_kwargs: Keyword arguments to pass to the ``Monitor`` class constructor.
    :param wrapper_kwargs: Keyword arguments to pass to the ``Wrapper`` class constructor.
    :return: The wrapped environment
    """
    env_kwargs = env_kwargs or {}
    vec_env_kwargs = vec_env_kwargs or {}
    monitor_kwargs = monitor_kwargs or {}
    wrapper_kwargs = wrapper_kwargs or {}
    if not isinstance(env_id, str) and not callable(env_id):
        raise TypeError(
            f"make_vec_env expects an env id (str), an env class or a function returning an env, got {type(env_id).__name__}."
        )

    def make_env(rank: int) -> Callable[[], gym.Env]:
        def _init() -> gym.Env:
            if isinstance(env_id, str):
                # Default to rgb_array so that the envs can be recorded, unless the env refuses it
                kwargs = {"render_mode": "rgb_array"}
                kwargs.update(env_kwargs)
                try:
                    env = gym.make(env_id, **kwargs)
                except TypeError:
                    env = gym.make(env_id, **env_kwargs)
            else:
                env = env_id(**env_kwargs)

            if seed is not None:
                # Only the action space is seeded here; the env gets its seed at the first reset
                env.action_space.seed(seed + rank)
            # Monitor every env, so that episode statistics reach the logger
            monitor_path = os.path.join(monitor_dir, str(rank)) if monitor_dir is not None else None
            if monitor_dir is not None:
                os.makedirs(monitor_dir, exist_ok=True)
            env = Monitor(env, filename=monitor_path, **monitor_kwargs)
            if wrapper_class is not None:
                env = wrapper_class(env, **wrapper_kwargs)
            return env

        return _init

    if vec_env_cls is None:
        vec_env_cls = DummyVecEnv

    vec_env = vec_env_cls([make_env(i + start_index) for i in range(n_envs)], **vec_env_kwargs)
    # Seeds for the first reset
    vec_env.seed(seed)
    return vec_env
