"""``sbx-fast train``: rl-zoo3's ``train.py`` (hyperparameter files, run folders, evaluation, checkpoints).

``sbx-fast train`` alone trains SAC on Pendulum-v1 with the shipped RL Zoo hyperparameters (20 000 steps),
evaluates every 2 000 steps (best model kept), and writes ``logs/sac/Pendulum-v1_N/``. ``--conf-file`` of a run's
own ``config.yml`` trains that run again: the algorithm, env, seed and budget come from the ``args.yml`` beside it
(options given on the command line still win), so the same machine gives the same parameters.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from sbx_fast.common.errors import CliError
from sbx_fast.zoo.config_file import is_run_config, load_yaml, read_hyperparameters, shipped_file
from sbx_fast.zoo.literals import check_hyperparams
from sbx_fast.zoo.run_folders import ARGS_NAME, BEST_MODEL_NAME, env_name, new_run_folder

__all__ = ["REPRODUCED_ARGS", "prepare", "resolve_conf", "train"]

# What a run's args.yml gives `train --conf-file its/config.yml` (unless given on the command line).
REPRODUCED_ARGS = (
    "algo",
    "env",
    "seed",
    "n_timesteps",
    "eval_freq",
    "eval_episodes",
    "n_eval_envs",
    "save_freq",
    "vec_env",
    "env_kwargs",
    "eval_env_kwargs",
    "log_interval",
    "trained_agent",
    "device",
)
DEFAULT_EVAL_FREQ = 25_000


def resolve_conf(args: argparse.Namespace, given: set[str]) -> None:
    """With ``--conf-file`` naming a run's config.yml, take the run's own arguments from its args.yml.

    :param args: the parsed arguments (updated in place).
    :param given: the options given on the command line (they are kept).
    """
    if not args.conf_file or not is_run_config(load_yaml(args.conf_file)):
        return
    args_file = os.path.join(os.path.dirname(args.conf_file), ARGS_NAME)
    if not os.path.isfile(args_file):
        return
    saved = load_yaml(args_file) or {}
    for key in REPRODUCED_ARGS:
        if key in saved and key not in given:
            setattr(args, key, saved[key])
    from sbx_fast.zoo.experiment import versions

    version_file = os.path.join(os.path.dirname(args.conf_file), "versions.yml")
    if os.path.isfile(version_file):
        then, now = load_yaml(version_file) or {}, versions()
        changed = [f"{k} {then[k]} -> {now.get(k)}" for k in sorted(then) if then[k] != now.get(k)]
        if changed:
            print(
                f"Warning: the run was made with other versions ({'; '.join(changed)}): it may not reproduce bit for bit",
                file=sys.stderr,
            )


def prepare(args: argparse.Namespace, algo_cls: type) -> tuple[Any, dict[str, Any]]:
    """Read and preprocess the hyperparameters of ``args.algo`` on ``args.env``.

    :param args: the parsed arguments.
    :param algo_cls: the algorithm class.
    :return: (the ZooSettings, the hyperparameters as config.yml saves them).
    """
    import difflib

    import gymnasium as gym

    from sbx_fast.zoo.preprocess import preprocess_hyperparams

    if args.env not in gym.registry:
        close = difflib.get_close_matches(args.env, list(gym.registry), n=1)
        raise CliError(f"unknown environment {args.env!r}" + (f": did you mean {close[0]}?" if close else ""))
    conf = args.conf_file or shipped_file(args.algo)
    custom = dict(args.hyperparams or {})
    if getattr(args, "n_envs", None) is not None:
        custom["n_envs"] = args.n_envs
    if os.path.isfile(conf):
        hyperparams, saved = read_hyperparameters(conf, args.env, custom)
    elif args.conf_file:
        raise CliError(f"no hyperparameter file {conf!r}")
    else:  # an algorithm without a shipped file: rl-zoo3's 'default' entry, the algorithm's own defaults
        hyperparams = {"n_timesteps": 1_000_000, "policy": "MlpPolicy", **custom}
        saved = {k: hyperparams[k] for k in sorted(hyperparams)}
    check_hyperparams(algo_cls, hyperparams)
    settings = preprocess_hyperparams(hyperparams, args.n_timesteps)
    if args.env_kwargs is not None:  # the command line overrides the file's
        settings.env_kwargs = dict(args.env_kwargs)
    return settings, saved


def _callbacks(args: argparse.Namespace, settings: Any, save_path: str, params_path: str) -> tuple[list[Any], Any]:
    """rl-zoo3's ``create_callbacks``: the file's callbacks, progress bar, checkpoints, evaluation."""
    from sbx_fast.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback, ProgressBarCallback
    from sbx_fast.zoo.experiment import EVAL_SEED_OFFSET, build_env
    from sbx_fast.zoo.run_folders import VECNORMALIZE_NAME

    class SaveVecNormalizeCallback(BaseCallback):
        """On a new best model, save the VecNormalize statistics beside it (rl-zoo3's callback)."""

        def _on_step(self) -> bool:
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(os.path.join(params_path, VECNORMALIZE_NAME))
            return True

    class TimedEvalCallback(EvalCallback):
        eval_time = 0.0

        def _on_step(self) -> bool:
            start = time.perf_counter()
            try:
                return super()._on_step()
            finally:
                self.eval_time += time.perf_counter() - start

    callbacks = settings.make_callbacks()
    if args.progress:
        callbacks.append(ProgressBarCallback())
    if args.save_freq > 0:
        callbacks.append(
            CheckpointCallback(
                max(args.save_freq // settings.n_envs, 1),
                save_path,
                "rl_model",
                save_vecnormalize=settings.normalize,
                verbose=1,
            )
        )
    eval_callback = None
    eval_freq = args.eval_freq
    if eval_freq is None:
        eval_freq = min(DEFAULT_EVAL_FREQ, max(settings.n_timesteps // 10, 1))
    if eval_freq > 0:
        eval_env = build_env(
            args.env,
            settings,
            args.n_eval_envs,
            args.seed + EVAL_SEED_OFFSET,
            eval_env=True,
            vec_env=args.vec_env,
            env_kwargs=args.eval_env_kwargs,
        )
        eval_callback = TimedEvalCallback(
            eval_env,
            callback_on_new_best=SaveVecNormalizeCallback(),
            best_model_save_path=save_path,
            n_eval_episodes=args.eval_episodes,
            log_path=save_path,
            eval_freq=max(eval_freq // settings.n_envs, 1),
            deterministic=True,
            verbose=args.verbose,
        )
        callbacks.append(eval_callback)
    return callbacks, eval_callback


def train(args: argparse.Namespace, algo_cls: type) -> int:
    """``sbx-fast train``: train, evaluate periodically, save the model and the run's files, print a summary.

    :param args: the parsed arguments (see zoo/args.py).
    :param algo_cls: the algorithm class of ``args.algo``.
    :return: the exit status.
    """
    wall_start = time.perf_counter()
    settings, saved = prepare(args, algo_cls)
    if args.trained_agent and not (args.trained_agent.endswith(".zip") and os.path.isfile(args.trained_agent)):
        raise CliError(f"--trained-agent must be the path of a model .zip file, got {args.trained_agent!r}")

    import jax
    import numpy as np

    from sbx_fast.common.evaluation import evaluate_policy
    from sbx_fast.common.logger import configure
    from sbx_fast.zoo.experiment import EVAL_SEED_OFFSET, build_env, build_model, save_run_config

    save_path, params_path = new_run_folder(args.log_folder, args.algo, args.env, args.uuid_suffix)
    created = _make_folders(params_path, args.log_folder)
    try:
        stats_path = os.path.join(os.path.dirname(args.trained_agent), env_name(args.env)) if args.trained_agent else None
        env = build_env(
            args.env, settings, settings.n_envs, args.seed, log_dir=save_path, vec_env=args.vec_env, stats_path=stats_path
        )
        tensorboard_log = os.path.join(args.tensorboard_log, env_name(args.env)) if args.tensorboard_log else None
        model = build_model(algo_cls, settings, env, args.seed, args.verbose, tensorboard_log, args.device, args.trained_agent)
        if args.trained_agent:
            buffer = os.path.join(os.path.dirname(args.trained_agent), "replay_buffer.zip")
            if os.path.isfile(buffer) and hasattr(model, "load_replay_buffer"):
                model.load_replay_buffer(buffer)
        save_run_config(params_path, saved, _saved_args(args), settings.env_kwargs)
        callbacks, eval_callback = _callbacks(args, settings, save_path, params_path)
    except BaseException:
        import shutil

        for folder in created:  # nothing half-written
            shutil.rmtree(folder, ignore_errors=True)
        raise
    formats = (["stdout"] if args.verbose >= 1 else []) + ["log", "csv"]
    if tensorboard_log:
        formats.append("tensorboard")
    logger = configure(save_path, formats)
    model.set_logger(logger)
    learn_kwargs: dict[str, Any] = {"callback": callbacks}
    if args.log_interval > -1:
        learn_kwargs["log_interval"] = args.log_interval
    model_path = os.path.join(save_path, f"{env_name(args.env)}.zip")
    learn_start = time.perf_counter()
    try:
        model.learn(settings.n_timesteps, reset_num_timesteps=not args.trained_agent, **learn_kwargs)
    except KeyboardInterrupt:
        model.save(model_path)
        print(f"\nInterrupted after {model.num_timesteps} steps; the model so far is in {model_path}", file=sys.stderr)
        return 130
    finally:
        logger.close()
    learn_time = time.perf_counter() - learn_start
    _save_trained(model, args, settings, model_path, save_path, params_path)

    eval_start = time.perf_counter()
    final_env = build_env(
        args.env,
        settings,
        1,
        args.seed + EVAL_SEED_OFFSET,
        eval_env=True,
        env_kwargs=args.eval_env_kwargs,
        stats_path=params_path,
    )
    mean_return, std_return = evaluate_policy(model, final_env, n_eval_episodes=args.eval_episodes, deterministic=True)
    final_env.close()
    env.close()
    if eval_callback is not None:
        eval_callback.eval_env.close()
    final_eval_time = time.perf_counter() - eval_start

    steps = model.num_timesteps
    speed = f"learn()     {steps / learn_time:.0f} env steps/s ({steps} steps in {learn_time:.1f} s"
    if eval_callback is not None and eval_callback.eval_time > 0:
        train_time = max(learn_time - eval_callback.eval_time, 1e-9)
        speed += f"; {steps / train_time:.0f} steps/s without its {eval_callback.eval_time:.1f} s of periodic evaluation"
    lines = [
        f"== sbx-fast train: {args.algo} on {args.env}, seed {args.seed}, {steps} steps, JAX on {jax.default_backend()} ==",
        f"return      {mean_return:.1f} ± {std_return:.1f} over {args.eval_episodes} episodes (final model, deterministic)",
    ]
    if eval_callback is not None and eval_callback.evaluations_timesteps:
        best = int(np.argmax([np.mean(r) for r in eval_callback.evaluations_results]))
        lines.append(
            f"best eval   {eval_callback.best_mean_reward:.1f} at step {eval_callback.evaluations_timesteps[best]} "
            f"({os.path.join(save_path, BEST_MODEL_NAME)})"
        )
    lines += [
        speed + ")",
        f"wall time   {time.perf_counter() - wall_start:.1f} s (setup {learn_start - wall_start:.1f} s: imports, envs, "
        f"building and compiling the model; learn() {learn_time:.1f} s; final evaluation {final_eval_time:.1f} s)",
        f"model       {model_path}",
        f"logs        {save_path}{os.sep}: {', '.join(sorted(os.listdir(save_path)))}",
        f"reproduce   sbx-fast train --conf-file {os.path.join(params_path, 'config.yml')}",
    ]
    print("\n".join(lines))
    return 0


def _make_folders(path: str, log_folder: str) -> list[str]:
    """Create ``path`` and its parents; return the folders created, outermost first."""
    missing, head = [], path
    while head and not os.path.isdir(head):
        missing.append(head)
        head = os.path.dirname(head)
    try:
        os.makedirs(path, exist_ok=True)
    except (NotADirectoryError, FileExistsError, PermissionError) as e:
        raise CliError(f"cannot create the run folder {path!r} (--log-folder {log_folder!r}): {e.strerror}") from None
    return missing[::-1]


def _saved_args(args: argparse.Namespace) -> dict[str, Any]:
    return {k: v for k, v in vars(args).items() if k not in ("func", "command", "uuid_suffix", "given") and not callable(v)}


def _save_trained(
    model: Any, args: argparse.Namespace, settings: Any, model_path: str, save_path: str, params_path: str
) -> None:
    """rl-zoo3's ``save_trained_model``: the model, optionally its replay buffer, the VecNormalize statistics."""
    from sbx_fast.zoo.run_folders import VECNORMALIZE_NAME

    model.save(model_path)
    if args.save_replay_buffer and hasattr(model, "save_replay_buffer"):
        model.save_replay_buffer(os.path.join(save_path, "replay_buffer.zip"))
    if settings.normalize and model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(os.path.join(params_path, VECNORMALIZE_NAME))
