"""Looking inside an env's wrapper chain: its VecNormalize, its Monitor, its name."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sbx_fast.common.monitor import Monitor

__all__ = ["find_vec_normalize", "is_monitored", "unwrapped_spec"]


def find_vec_normalize(env: Any) -> Any:
    """The VecNormalize (ours or SB3's) inside a VecEnv wrapper chain, or None.

    :param env: the VecEnv.
    :return: the VecNormalize wrapper.
    """
    while env is not None:
        if all(hasattr(env, name) for name in ("obs_rms", "ret_rms", "get_original_obs", "normalize_obs")):
            return env
        env = getattr(env, "venv", None)
    return None


def is_monitored(env: gym.Env) -> bool:
    """Whether a Monitor (ours or SB3's) is in ``env``'s wrapper chain."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, Monitor) or type(env).__name__ == "Monitor":
            return True
        env = env.env
    return False


def unwrapped_spec(env: Any) -> str:
    """The env's id, or its class name if it has no spec (for messages)."""
    spec = getattr(env, "spec", None)
    return getattr(spec, "id", None) or type(env).__name__
