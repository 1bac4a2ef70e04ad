"""rl-zoo3's ExperimentManager, the parts shared by train, tune, enjoy and record-video: envs, models, run files.

Envs as rl-zoo3 makes them: ``make_vec_env`` (Monitor files in the run folder, the ``env_wrapper`` after the
Monitor), then ``vec_env_wrapper``, VecNormalize (statistics loaded from a run's ``vecnormalize.zip`` when there
is one; an eval env neither updates them nor normalizes rewards), VecFrameStack, and VecTransposeImage for
channel-last images. The run's parameter folder gets ``config.yml`` (the hyperparameters, sorted), ``args.yml``
(the command line), ``env_kwargs.yml``, ``versions.yml`` and ``command.txt``.
"""

from __future__ import annotations

import os
import sys
from typing import Any

from sbx_fast.common.errors import CliError, SbxFastInputError
from sbx_fast.zoo.config_file import dump_yaml
from sbx_fast.zoo.literals import literal_source
from sbx_fast.zoo.preprocess import ZooSettings, make_action_noise
from sbx_fast.zoo.run_folders import ARGS_NAME, CONFIG_NAME, VECNORMALIZE_NAME

__all__ = ["EVAL_SEED_OFFSET", "build_env", "build_model", "plain", "save_run_config", "versions"]

# The eval env gets seeds the training envs (seed .. seed + n_envs - 1) never use.
EVAL_SEED_OFFSET = 10_000


def build_env(
    env_id: str,
    settings: ZooSettings,
    n_envs: int,
    seed: int | None,
    eval_env: bool = False,
    log_dir: str | None = None,
    vec_env: str = "dummy",
    env_kwargs: dict[str, Any] | None = None,
    stats_path: str | None = None,
) -> Any:
    """rl-zoo3's ``create_envs``.

    :param env_id: the gymnasium id.
    :param settings: the run's settings (wrappers, normalization, frame stacking, monitor kwargs).
    :param n_envs: number of envs.
    :param seed: env ``i`` is seeded ``seed + i``.
    :param eval_env: an evaluation env (VecNormalize frozen, rewards not normalized).
    :param log_dir: where the Monitor files go (None: none written).
    :param vec_env: "dummy" or "subproc".
    :param env_kwargs: the env constructor's keyword arguments (default: the settings').
    :param stats_path: a parameter folder whose ``vecnormalize.zip`` is loaded, if it exists.
    :return: the VecEnv.
    """
    import gymnasium as gym

    from sbx_fast.common.env_util import make_vec_env
    from sbx_fast.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    if vec_env not in ("dummy", "subproc"):
        raise CliError(f"--vec-env must be dummy or subproc, got {vec_env!r}")
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as e:
        raise CliError(f"unknown environment {env_id!r}: {e}") from None
    kwargs = dict(settings.env_kwargs if env_kwargs is None else env_kwargs)
    try:
        env = make_vec_env(
            spec.id,
            n_envs=n_envs,
            seed=seed,
            env_kwargs=kwargs,
            monitor_dir=log_dir,
            wrapper_class=settings.env_wrapper,
            vec_env_cls=SubprocVecEnv if vec_env == "subproc" else DummyVecEnv,
            monitor_kwargs=settings.monitor_kwargs,
        )
    except (gym.error.Error, ImportError) as e:
        raise CliError(f"cannot make {env_id}: {type(e).__name__}: {e}") from None
    except TypeError as e:
        raise CliError(f"cannot make {env_id} with env_kwargs {kwargs}: {e}") from None
    if settings.vec_env_wrapper is not None:
        env = settings.vec_env_wrapper(env)
    stats = os.path.join(stats_path, VECNORMALIZE_NAME) if stats_path else None
    if stats is not None and os.path.isfile(stats):
        env = VecNormalize.load(stats, env)
        if eval_env:
            env.training, env.norm_reward = False, False
    elif settings.normalize:
        kwargs = dict(settings.normalize_kwargs)
        if eval_env:
            kwargs.update(norm_reward=False, training=False)
        env = VecNormalize(env, **kwargs)
    if settings.frame_stack is not None:
        try:
            from sbx_fast.common.vec_env import VecFrameStack
        except ImportError as e:
            raise CliError(f"frame_stack: {e}") from None
        env = VecFrameStack(env, settings.frame_stack)
    return _maybe_transpose(env)


def _maybe_transpose(env: Any) -> Any:
    """VecTransposeImage for channel-last images, as rl-zoo3 wraps them (CNN policies want channels first)."""
    from gymnasium import spaces

    from sbx_fast.common.preprocessing import is_image_space, is_image_space_channels_first

    space = env.observation_space
    subspaces = space.spaces.values() if isinstance(space, spaces.Dict) else [space]
    if not any(is_image_space(s) and not is_image_space_channels_first(s) for s in subspaces):
        return env
    from sbx_fast.common.vec_env import VecTransposeImage

    return VecTransposeImage(env)


def build_model(
    algo_cls: type,
    settings: ZooSettings,
    env: Any,
    seed: int | None,
    verbose: int = 0,
    tensorboard_log: str | None = None,
    device: str = "auto",
    trained_agent: str = "",
) -> Any:
    """The model of a run: a new one, or ``trained_agent`` loaded to continue training (rl-zoo3's
    ``_load_pretrained_agent``: its policy is kept; the other hyperparameters override the saved ones).

    :param algo_cls: the algorithm class.
    :param settings: the run's settings (``model_kwargs``, action noise).
    :param env: the training VecEnv.
    :param seed: the seed.
    :param verbose: the model's verbosity.
    :param tensorboard_log: tensorboard folder, or None.
    :param device: accepted as SB3's (JAX chooses its device).
    :param trained_agent: path of a model zip to continue training, or "".
    :return: the model.
    """
    kwargs = dict(settings.model_kwargs)
    noise = make_action_noise(settings.noise_type, settings.noise_std, env.action_space)
    if noise is not None:
        kwargs["action_noise"] = noise
    try:
        if trained_agent:
            kwargs.pop("policy", None)
            kwargs.pop("policy_kwargs", None)
            return algo_cls.load(
                trained_agent, env=env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device=device, **kwargs
            )
        policy = kwargs.pop("policy", "MlpPolicy")
        return algo_cls(policy, env, seed=seed, verbose=verbose, tensorboard_log=tensorboard_log, device=device, **kwargs)
    except (SbxFastInputError, NotImplementedError, TypeError, ValueError, KeyError) as e:
        if verbose >= 2:
            raise
        what = f"cannot continue {trained_agent}" if trained_agent else f"invalid hyperparameters for {algo_cls.__name__}"
        raise CliError(f"{what}: {e}") from None


def plain(value: Any) -> Any:
    """A hyperparameter value as YAML-safe data: a dict of objects (``nn.ReLU``) becomes its source text, which
    :func:`sbx_fast.zoo.literals.parse_value` reads back.

    :param value: a value of the hyperparameters.
    :return: plain data.
    """
    if isinstance(value, bool | int | float | str | type(None)):
        return value
    if hasattr(value, "item") and getattr(value, "shape", None) == ():
        return value.item()
    if isinstance(value, list | tuple) and all(isinstance(v, bool | int | float | str | type(None)) for v in value):
        return list(value)
    if isinstance(value, dict) and all(plain(v) == v and not isinstance(v, tuple) for v in value.values()):
        return {str(k): plain(v) for k, v in value.items()}
    return literal_source(value)


def versions() -> dict[str, str]:
    """:return: the versions that decide whether a run reproduces: Python, sbx_fast, JAX, jaxlib, flax, optax,
    numpy, gymnasium, MuJoCo (when installed), and JAX's backend."""
    import importlib.metadata as metadata
    import platform

    out = {"python": platform.python_version()}
    for package in ("sbx_fast", "jax", "jaxlib", "flax", "optax", "numpy", "gymnasium", "mujoco"):
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = "not installed"
    import jax

    out["jax_backend"] = jax.default_backend()
    return out


def save_run_config(
    params_path: str, saved_hyperparams: dict[str, Any], args: dict[str, Any], env_kwargs: dict[str, Any]
) -> None:
    """Write config.yml, args.yml, env_kwargs.yml, versions.yml and command.txt in a run's parameter folder.

    :param params_path: the folder (created if needed).
    :param saved_hyperparams: the hyperparameters as read (before preprocessing), sorted.
    :param args: the command line's arguments.
    :param env_kwargs: the env's keyword arguments.
    """
    os.makedirs(params_path, exist_ok=True)
    dump_yaml(os.path.join(params_path, CONFIG_NAME), {k: plain(v) for k, v in saved_hyperparams.items()})
    dump_yaml(os.path.join(params_path, ARGS_NAME), {k: plain(args[k]) for k in sorted(args)})
    dump_yaml(os.path.join(params_path, "env_kwargs.yml"), {str(k): plain(v) for k, v in env_kwargs.items()})
    dump_yaml(os.path.join(params_path, "versions.yml"), versions())
    command = " ".join(getattr(sys, "orig_argv", sys.argv))
    with open(os.path.join(params_path, "command.txt"), "w") as f:
        f.write(command + "\n")
