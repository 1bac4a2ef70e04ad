"""The RL Zoo's run folders: ``LOG_FOLDER/ALGO/ENV_N/`` (the model ``ENV.zip``, ``best_model.zip``, checkpoints
``rl_model_STEPS_steps.zip``, ``evaluations.npz``, monitor files, ``progress.csv``) with the parameters in its
sub-folder ``ENV/`` (``config.yml``, ``args.yml``, ``env_kwargs.yml``, ``versions.yml``, ``command.txt``,
``vecnormalize.zip``). ``ENV`` is the env id with ``/`` replaced by ``-``; ``N`` counts up from 1.
"""

from __future__ import annotations

import glob
import os
import re

__all__ = [
    "BEST_MODEL_NAME",
    "CONFIG_NAME",
    "VECNORMALIZE_NAME",
    "env_name",
    "find_model",
    "find_run",
    "latest_run_id",
    "new_run_folder",
]

BEST_MODEL_NAME = "best_model.zip"
CONFIG_NAME = "config.yml"
ARGS_NAME = "args.yml"
# VecNormalize's statistics, as data (sbx_fast never pickles; rl-zoo3's file is vecnormalize.pkl)
VECNORMALIZE_NAME = "vecnormalize.zip"


def env_name(env_id: str) -> str:
    """The env id as a folder name, as rl-zoo3's EnvironmentName: ``sbx_fast/TendonNeck-v0`` -> ``sbx_fast-TendonNeck-v0``."""
    return re.sub(r"[^\w.\-]+", "-", env_id)


def latest_run_id(log_path: str, name: str) -> int:
    """rl-zoo3's ``get_latest_run_id``: the largest N of the folders ``log_path/name_N`` (0 if none).

    :param log_path: ``LOG_FOLDER/ALGO``.
    :param name: :func:`env_name` of the env.
    """
    best = 0
    for path in glob.glob(os.path.join(glob.escape(log_path), glob.escape(name) + "_[0-9]*")):
        run_id = path.rsplit("_", 1)[-1]
        if path[: -len(run_id) - 1].endswith(name) and run_id.isdigit():
            best = max(best, int(run_id))
    return best


def new_run_folder(log_folder: str, algo: str, env_id: str, suffix: str = "") -> tuple[str, str]:
    """The next run's folders (not created).

    :param log_folder: the ``-f/--log-folder``.
    :param algo: the algorithm's CLI name.
    :param env_id: the gymnasium id.
    :param suffix: appended to the folder name (``--uuid``).
    :return: (the run folder ``LOG_FOLDER/ALGO/ENV_N``, its parameter folder ``.../ENV``).
    """
    name = env_name(env_id)
    log_path = os.path.join(log_folder, algo.lower())
    save_path = os.path.join(log_path, f"{name}_{latest_run_id(log_path, name) + 1}{suffix}")
    return save_path, os.path.join(save_path, name)


def find_run(log_folder: str, algo: str, env_id: str, exp_id: int = 0) -> str | None:
    """rl-zoo3's ``get_model_path`` folder: run ``exp_id`` (0: the latest) of ``algo`` on ``env_id``.

    :return: the run folder, or None if there is none.
    """
    name = env_name(env_id)
    log_path = os.path.join(log_folder, algo.lower())
    run_id = latest_run_id(log_path, name) if exp_id == 0 else exp_id
    folder = os.path.join(log_path, f"{name}_{run_id}")
    return folder if run_id > 0 and os.path.isdir(folder) else None


def find_model(
    run: str, env_id: str, load_best: bool = False, load_checkpoint: int | None = None, load_last_checkpoint: bool = False
) -> str:
    """The model file of a run folder, as rl-zoo3's enjoy picks it (the path may not exist).

    :param run: the run folder.
    :param env_id: the gymnasium id.
    :param load_best: ``best_model.zip``.
    :param load_checkpoint: the checkpoint of this many steps, ``rl_model_N_steps.zip``.
    :param load_last_checkpoint: the checkpoint with the most steps.
    :return: the path.
    """
    if load_best:
        return os.path.join(run, BEST_MODEL_NAME)
    if load_checkpoint is not None:
        return os.path.join(run, f"rl_model_{load_checkpoint}_steps.zip")
    if load_last_checkpoint:
        checkpoints = glob.glob(os.path.join(glob.escape(run), "rl_model_*_steps.zip"))
        steps = [int(m.group(1)) for p in checkpoints if (m := re.search(r"rl_model_(\d+)_steps\.zip$", p))]
        return os.path.join(run, f"rl_model_{max(steps)}_steps.zip") if steps else os.path.join(run, "rl_model_*_steps.zip")
    return os.path.join(run, f"{env_name(env_id)}.zip")
