"""``sbx-fast enjoy`` and ``sbx-fast record-video``: rl-zoo3's ``enjoy.py`` and ``record_video.py``.

The model is the run's (``-f LOG_FOLDER --algo ALGO --env ENV``, the latest run unless ``--exp-id N``; its final
model, ``--load-best``, ``--load-checkpoint STEPS`` or ``--load-last-checkpoint``) or ``--model PATH``. The env is
made as in training, from the run's config.yml and env_kwargs.yml (wrappers, frame stacking, the VecNormalize
statistics frozen). ``enjoy`` runs ``-n`` steps and prints each episode's return, as rl-zoo3, or with
``--eval-episodes E`` evaluates E episodes (those of train's summary). ``record-video`` writes an MP4 of ``-n``
steps with imageio (MuJoCo renders offscreen: ``MUJOCO_GL=egl`` on a GPU, ``MUJOCO_GL=osmesa`` on a CPU-only
machine, with Debian's libosmesa6).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from sbx_fast.common.errors import CliError, SbxFastInputError
from sbx_fast.zoo.config_file import load_yaml
from sbx_fast.zoo.run_folders import ARGS_NAME, CONFIG_NAME, env_name, find_model, find_run

__all__ = ["enjoy", "locate", "record_video"]


def _has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _read(path: str) -> dict[str, Any]:
    content = load_yaml(path) if os.path.isfile(path) else None
    return dict(content) if isinstance(content, dict) else {}


def locate(args: argparse.Namespace, algos: dict[str, type]) -> tuple[str, str, str, str | None, dict[str, Any]]:
    """The model to load and what its run says.

    :param args: the parsed arguments.
    :param algos: CLI name -> algorithm class.
    :return: (model path, algo, env id, the run's parameter folder or None, its saved args).
    """
    if args.model is not None:
        path = args.model if os.path.isfile(args.model) or not os.path.isfile(args.model + ".zip") else args.model + ".zip"
        if not os.path.isfile(path):
            raise CliError(f"no model file {args.model!r}")
        run = os.path.dirname(path)
        params = next(
            (os.path.join(run, d) for d in sorted(os.listdir(run or ".")) if os.path.isfile(os.path.join(run, d, ARGS_NAME))),
            None,
        )
        saved = _read(os.path.join(params, ARGS_NAME)) if params else {}
        algo = args.algo or saved.get("algo") or "sac"
        env_id = args.env or saved.get("env") or "Pendulum-v1"
        return path, algo.lower(), env_id, params, saved
    algo, env_id = (args.algo or "sac").lower(), args.env or "Pendulum-v1"
    if algo not in algos:
        raise CliError(f"algorithm {algo!r} unknown: available are {', '.join(algos)}")
    run = find_run(args.folder, algo, env_id, args.exp_id)
    if run is None:
        where = os.path.join(args.folder, algo, f"{env_name(env_id)}_{args.exp_id or '<N>'}")
        raise CliError(
            f"no saved {algo} model for {env_id} (looked for {where}): train one with "
            f"`sbx-fast train --algo {algo} --env {env_id}`, or pass --model PATH"
        )
    path = find_model(run, env_id, args.load_best, args.load_checkpoint, args.load_last_checkpoint)
    if not os.path.isfile(path):
        raise CliError(f"no model {path} in the run {run}")
    params = os.path.join(run, env_name(env_id))
    return path, algo, env_id, params, _read(os.path.join(params, ARGS_NAME))


def _load(args: argparse.Namespace, algos: dict[str, type], render_mode: str | None) -> tuple[Any, Any, str, str, str]:
    """The model and its env (made as in training, VecNormalize frozen), the model path, algo and env id."""
    from sbx_fast.zoo.experiment import EVAL_SEED_OFFSET, build_env
    from sbx_fast.zoo.preprocess import preprocess_hyperparams

    path, algo, env_id, params, saved = locate(args, algos)
    if algo not in algos:
        raise CliError(f"algorithm {algo!r} unknown: available are {', '.join(algos)}")
    config = _read(os.path.join(params, CONFIG_NAME)) if params else {}
    config.pop("n_timesteps", None)
    settings = preprocess_hyperparams(config, n_timesteps=1)
    env_kwargs = dict(saved.get("env_kwargs") or settings.env_kwargs)
    env_kwargs.update(args.env_kwargs or {})
    if render_mode is not None:
        env_kwargs["render_mode"] = render_mode
    # the episodes of train's summary: the run's seed (or --seed) + EVAL_SEED_OFFSET
    seed = (args.seed if args.seed is not None else int(saved.get("seed", 0))) + EVAL_SEED_OFFSET
    env = build_env(env_id, settings, 1, seed, eval_env=True, env_kwargs=env_kwargs, stats_path=params)
    if getattr(args, "norm_reward", False) and hasattr(env, "norm_reward"):
        env.norm_reward = True
    try:
        model = algos[algo].load(path, allow_pickle=args.allow_pickle)
    except SbxFastInputError as e:
        raise CliError(f"cannot load {path}: {e}") from None
    if env.observation_space != model.observation_space or env.action_space != model.action_space:
        raise CliError(
            f"{path} was trained on other spaces than {env_id} has: observations {model.observation_space} vs "
            f"{env.observation_space}, actions {model.action_space} vs {env.action_space}"
        )
    return model, env, path, algo, env_id


def enjoy(args: argparse.Namespace, algos: dict[str, type]) -> int:
    """``sbx-fast enjoy``: run a saved model and print its returns.

    :param args: the parsed arguments.
    :param algos: CLI name -> algorithm class.
    :return: the exit status.
    """
    if args.eval_episodes is not None and args.eval_episodes < 1:
        raise CliError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    if args.n_timesteps < 1:
        raise CliError(f"-n/--n-timesteps must be >= 1, got {args.n_timesteps}")
    if args.render and not _has_display():
        raise CliError("--render needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set)")
    render = args.render or (not args.no_render and _has_display())
    import numpy as np

    from sbx_fast.common.evaluation import evaluate_policy

    model, env, path, algo, env_id = _load(args, algos, "human" if render else None)
    deterministic = not args.stochastic
    mode = "deterministic" if deterministic else "stochastic"
    print(f"== sbx-fast enjoy: {algo} on {env_id}, {path} ==")
    start = time.perf_counter()
    if args.eval_episodes is not None:
        rewards, lengths = evaluate_policy(
            model,
            env,
            n_eval_episodes=args.eval_episodes,
            deterministic=deterministic,
            render=render,
            return_episode_rewards=True,
        )
    else:
        rewards, lengths = _run_steps(model, env, args.n_timesteps, deterministic, render, args.verbose)
    elapsed = time.perf_counter() - start
    env.close()
    if rewards:
        print(f"return      {np.mean(rewards):.1f} ± {np.std(rewards):.1f} over {len(rewards)} episodes ({mode})")
        print(f"episodes    {np.mean(lengths):.0f} steps on average, {sum(lengths) / max(elapsed, 1e-9):.0f} steps/s")
    else:
        print(f"no episode ended in {args.n_timesteps} steps ({mode}): pass a larger -n")
    return 0


def _run_steps(model: Any, env: Any, n_steps: int, deterministic: bool, render: bool, verbose: int) -> tuple[list, list]:
    """rl-zoo3's enjoy loop: ``n_steps`` steps, the return and length of each episode that ends."""
    obs = env.reset()
    rewards, lengths, episode_return, episode_length = [], [], 0.0, 0
    for _ in range(n_steps):
        action, _ = model.predict(obs, deterministic=deterministic)
        obs, reward, done, infos = env.step(action)
        if render:
            env.render("human")
        episode_info = infos[0].get("episode")
        episode_return += float(reward[0])
        episode_length += 1
        if done[0]:
            # the Monitor's numbers when there is one (unnormalized rewards); else the sum of what step returned
            ret = float(episode_info["r"]) if episode_info is not None else episode_return
            length = int(episode_info["l"]) if episode_info is not None else episode_length
            if verbose > 0:
                print(f"Episode Reward: {ret:.2f}\nEpisode Length {length}")
            rewards.append(ret)
            lengths.append(length)
            episode_return, episode_length = 0.0, 0
    return rewards, lengths


def record_video(args: argparse.Namespace, algos: dict[str, type]) -> int:
    """``sbx-fast record-video``: an MP4 of ``-n`` steps of a saved model.

    :param args: the parsed arguments.
    :param algos: CLI name -> algorithm class.
    :return: the exit status.
    """
    if args.n_timesteps < 1:
        raise CliError(f"-n/--n-timesteps must be >= 1, got {args.n_timesteps}")
    try:
        import imageio
    except ImportError:
        raise CliError("record-video needs imageio and imageio-ffmpeg: pip install 'sbx_fast[video]'") from None
    if not os.environ.get("MUJOCO_GL") and not _has_display():
        os.environ["MUJOCO_GL"] = "egl" if os.path.exists("/dev/nvidia0") else "osmesa"
    model, env, path, algo, env_id = _load(args, algos, "rgb_array")
    folder = args.output_folder or os.path.join(os.path.dirname(path), "videos")
    os.makedirs(folder, exist_ok=True)
    name = os.path.splitext(os.path.basename(path))[0]
    out = os.path.join(folder, f"{algo}-{env_name(env_id)}-{name}-step-0-to-step-{args.n_timesteps}.mp4")
    fps = args.fps or int(env.metadata.get("render_fps") or 30)
    deterministic = not args.stochastic
    obs = env.reset()
    try:
        with imageio.get_writer(out, fps=fps, macro_block_size=1) as writer:
            for _ in range(args.n_timesteps):
                frame = env.render()
                if frame is None:
                    raise CliError(f"{env_id} rendered no frame with render_mode='rgb_array'")
                writer.append_data(frame)
                action, _ = model.predict(obs, deterministic=deterministic)
                obs, _, _, _ = env.step(action)
    except Exception as e:
        if isinstance(e, CliError):
            raise
        hint = " (MuJoCo offscreen: set MUJOCO_GL=egl with a GPU, or MUJOCO_GL=osmesa with libosmesa6)"
        raise CliError(f"cannot render {env_id}: {type(e).__name__}: {e}{hint if 'GL' in str(e) else ''}") from None
    finally:
        env.close()
    print(f"== sbx-fast record-video: {algo} on {env_id}, {path} ==")
    print(f"video       {out} ({args.n_timesteps} frames at {fps} fps)")
    return 0
