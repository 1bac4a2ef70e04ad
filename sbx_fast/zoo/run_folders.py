"""Where ``sbx-fast train`` writes a run and where ``enjoy`` finds the latest one: ``<log_folder>/<algo>_<env>_<seed>/``."""

from __future__ import annotations

import os
import re

__all__ = ["BEST_MODEL_NAME", "CONFIG_NAME", "MODEL_NAME", "latest_run", "run_folder", "safe_name"]

MODEL_NAME = "model.zip"
BEST_MODEL_NAME = "best_model.zip"
CONFIG_NAME = "config.json"


def safe_name(env_id: str) -> str:
    """An env id as a folder name: "ALE/Pong-v5" or "module:Env-v0" must not create sub-folders."""
    return re.sub(r"[^\w.\-]+", "-", env_id)


def run_folder(log_folder: str, algo: str, env_id: str, seed: int) -> str:
    """:return: ``<log_folder>/<algo>_<env>_<seed>``, where ``train`` writes a run."""
    return os.path.join(log_folder, f"{algo.lower()}_{safe_name(env_id)}_{seed}")


def latest_run(log_folder: str, algo: str, env_id: str, model_name: str = MODEL_NAME) -> str | None:
    """The most recently saved model of ``algo`` on ``env_id`` under ``log_folder`` (any seed).

    :return: the model's path, or None if there is none.
    """
    prefix = f"{algo.lower()}_{safe_name(env_id)}_"
    if not os.path.isdir(log_folder):
        return None
    candidates = []
    for entry in os.listdir(log_folder):
        path = os.path.join(log_folder, entry, model_name)
        if entry.startswith(prefix) and entry[len(prefix) :].lstrip("-").isdigit() and os.path.isfile(path):
            candidates.append((os.path.getmtime(path), path))
    return max(candidates)[1] if candidates else None
