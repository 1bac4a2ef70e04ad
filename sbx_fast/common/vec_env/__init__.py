"""Vectorized environments with Stable-Baselines3's interface and semantics (numpy only)."""

from __future__ import annotations

from copy import deepcopy
from typing import Any, TypeVar

from sbx_fast.common._compat import VEC_WRAPPERS, missing_names
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
    is_vec_env_like,
)
from sbx_fast.common.vec_env.dummy_vec_env import DummyVecEnv
from sbx_fast.common.vec_env.stacked_observations import StackedObservations
from sbx_fast.common.vec_env.subproc_vec_env import SubprocVecEnv
from sbx_fast.common.vec_env.vec_check_nan import VecCheckNan
from sbx_fast.common.vec_env.vec_extract_dict_obs import VecExtractDictObs
from sbx_fast.common.vec_env.vec_frame_stack import VecFrameStack
from sbx_fast.common.vec_env.vec_monitor import VecMonitor
from sbx_fast.common.vec_env.vec_normalize import VecNormalize
from sbx_fast.common.vec_env.vec_transpose import VecTransposeImage

VecEnvWrapperT = TypeVar("VecEnvWrapperT", bound=VecEnvWrapper)


def unwrap_vec_wrapper(env: Any, vec_wrapper_class: type[VecEnvWrapperT]) -> VecEnvWrapperT | None:
    """
    Retrieve a ``VecEnvWrapper`` object by recursively searching.

    :param env: The ``VecEnv`` that is going to be unwrapped
    :param vec_wrapper_class: The desired ``VecEnvWrapper`` class.
    :return: The ``VecEnvWrapper`` object if the ``VecEnv`` is wrapped with the desired wrapper, None otherwise
    """
    env_tmp = env
    while isinstance(env_tmp, VecEnvWrapper):
        if isinstance(env_tmp, vec_wrapper_class):
            return env_tmp
        env_tmp = env_tmp.venv
    return None


def unwrap_vec_normalize(env: Any) -> VecNormalize | None:
    """
    Retrieve a ``VecNormalize`` object by recursively searching.

    :param env: The VecEnv that is going to be unwrapped
    :return: The ``VecNormalize`` object if the ``VecEnv`` is wrapped with ``VecNormalize``, None otherwise
    """
    return unwrap_vec_wrapper(env, VecNormalize)


def is_vecenv_wrapped(env: Any, vec_wrapper_class: type[VecEnvWrapper]) -> bool:
    """
    Check if an environment is already wrapped in a given ``VecEnvWrapper``.

    :param env: The VecEnv that is going to be checked
    :param vec_wrapper_class: The desired ``VecEnvWrapper`` class.
    :return: True if the ``VecEnv`` is wrapped with the desired wrapper, False otherwise
    """
    return unwrap_vec_wrapper(env, vec_wrapper_class) is not None


def _unlike_wrapping(expected: str, eval_env: Any, env: Any) -> SbxFastInputError:
    """SB3's error for an eval env not wrapped as the training env is (``expected`` is missing at this level)."""
    return SbxFastInputError(
        "Error while synchronizing normalization stats: expected the eval env to be "
        f"a {expected} but got {eval_env} instead. "
        "This is probably due to the training env not being wrapped the same way as the evaluation env. "
        f"Training env type: {env}."
    )


def sync_envs_normalization(env: VecEnv, eval_env: VecEnv) -> None:
    """
    Synchronize the normalization statistics of an eval environment and train environment
    when they are both wrapped in a ``VecNormalize`` wrapper.

    :param env: Training env
    :param eval_env: Environment used for evaluation.
    """
    env_tmp, eval_env_tmp = env, eval_env
    while isinstance(env_tmp, VecEnvWrapper):
        if not isinstance(eval_env_tmp, VecEnvWrapper):
            raise _unlike_wrapping("VecEnvWrapper", eval_env_tmp, env_tmp)
        if isinstance(env_tmp, VecNormalize):
            if not isinstance(eval_env_tmp, VecNormalize):
                raise _unlike_wrapping("VecNormalize", eval_env_tmp, env_tmp)
            # Only synchronize if observation normalization exists
            if hasattr(env_tmp, "obs_rms"):
                eval_env_tmp.obs_rms = deepcopy(env_tmp.obs_rms)
            eval_env_tmp.ret_rms = deepcopy(env_tmp.ret_rms)
        env_tmp = env_tmp.venv
        eval_env_tmp = eval_env_tmp.venv


__all__ = [
    "CloudpickleWrapper",
    "DummyVecEnv",
    "StackedObservations",
    "SubprocVecEnv",
    "VecCheckNan",
    "VecEnv",
    "VecEnvIndices",
    "VecEnvObs",
    "VecEnvStepReturn",
    "VecEnvWrapper",
    "VecExtractDictObs",
    "VecFrameStack",
    "VecMonitor",
    "VecNormalize",
    "VecTransposeImage",
    "is_vec_env_like",
    "is_vecenv_wrapped",
    "make_vec_env",
    "sync_envs_normalization",
    "unwrap_vec_normalize",
    "unwrap_vec_wrapper",
]

# SB3's vec wrappers that sbx_fast lacks explain themselves. make_vec_env (an sbx_fast extra here: SB3 has it in
# common.env_util only) is imported on first access, because env_util builds on the vec envs: importing it here
# would make an import cycle.
__getattr__ = missing_names(__name__, VEC_WRAPPERS, lazy={"make_vec_env": "sbx_fast.common.env_util"})
