"""VecNormalize files: data only (JSON in a zip), never a pickle.

Layout (``VecNormalize.save(path)``):
  vec_normalize.json        the settings (clip_obs, gamma, ...), the spaces and the running statistics (mean, var,
                            count of ``obs_rms`` and ``ret_rms``), encoded by :mod:`sbx_fast.common.save_codec`
  _sbx_fast_version, _sbx_fast_format_version   as in model files

Pickled files (sbx_fast 0.1's and Stable-Baselines3's ``VecNormalize.save``) load only with ``allow_pickle=True``.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from typing import Any

import numpy as np

from sbx_fast.common import save_codec
from sbx_fast.common.errors import SaveFileError
from sbx_fast.common.running_mean_std import RunningMeanStd
from sbx_fast.common.save_util import PICKLE_HELP, atomic_writer, decode_entries, read_data_archive, write_versions

STATS_FILE = "vec_normalize.json"
SETTINGS = ("training", "norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs_keys")


def _rms_to_data(rms: RunningMeanStd) -> dict[str, Any]:
    return {"mean": np.asarray(rms.mean, np.float64), "var": np.asarray(rms.var, np.float64), "count": float(rms.count)}


def _rms_from_data(data: Any, name: str, source: str) -> RunningMeanStd:
    try:
        mean, var = np.asarray(data["mean"], np.float64), np.asarray(data["var"], np.float64)
        rms = RunningMeanStd(shape=mean.shape)
        rms.mean, rms.var, rms.count = mean, var.reshape(mean.shape), float(data["count"])
    except (KeyError, TypeError, ValueError) as e:
        raise SaveFileError(f"{source} is damaged: its {name} statistics cannot be read ({e})") from None
    return rms


def save_vec_normalize(vec_normalize: Any, save_path: str | os.PathLike | io.BufferedIOBase) -> None:
    """Write the settings and statistics of ``vec_normalize`` (atomically when ``save_path`` is a path).

    :param vec_normalize: the VecNormalize.
    :param save_path: destination path or writable binary file object.
    """
    rms = vec_normalize.obs_rms if vec_normalize.norm_obs else None
    entries = {key: getattr(vec_normalize, key) for key in SETTINGS}
    entries["observation_space"] = vec_normalize.observation_space
    entries["action_space"] = vec_normalize.action_space
    entries["ret_rms"] = _rms_to_data(vec_normalize.ret_rms)
    if isinstance(rms, dict):
        entries["obs_rms"] = {key: _rms_to_data(value) for key, value in rms.items()}
    elif rms is not None:
        entries["obs_rms"] = _rms_to_data(rms)
    text = json.dumps({key: save_codec.encode(value) for key, value in entries.items()}, indent=1, allow_nan=True)

    def write(file: Any) -> None:
        with zipfile.ZipFile(file, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(STATS_FILE, text)
            write_versions(archive)

    if isinstance(save_path, (str, os.PathLike)):
        with atomic_writer(os.fspath(save_path)) as f:
            write(f)
    else:
        write(save_path)


def is_pickle(file: Any) -> bool:
    """Whether the file (at its current position) is not a zip, so possibly a pickle (protocol 0 has no magic)."""
    start = file.tell()
    head = file.read(2)
    file.seek(start)
    if not head:
        raise SaveFileError("the file is empty")
    return not head.startswith(b"PK")


def pickle_refused(source: str) -> SaveFileError:
    """The error for a pickled file loaded without ``allow_pickle=True``."""
    return SaveFileError(
        f"{source} is not a data file sbx_fast writes: it is a pickle (a VecNormalize written by sbx_fast 0.1 or by "
        "Stable-Baselines3's VecNormalize.save), or a damaged file. " + PICKLE_HELP
    )


def load_vec_normalize(file: Any, source: str, venv: Any, cls: type, check_shape: Any) -> Any:
    """Build a ``cls`` (VecNormalize) around ``venv`` from a file :func:`save_vec_normalize` wrote.

    :param file: the open binary file.
    :param source: its name, for the messages.
    :param venv: the VecEnv to wrap.
    :param cls: the VecNormalize class.
    :param check_shape: raises unless two observation spaces have the same keys and shapes.
    :return: the VecNormalize, with the saved settings and statistics.
    """
    with read_data_archive(file, source, STATS_FILE, "VecNormalize") as archive:
        raw = json.loads(archive.read(STATS_FILE))
    if not isinstance(raw, dict):
        raise SaveFileError(f"{source} is damaged (its statistics are not a JSON object)")
    required = (*SETTINGS, "observation_space", "ret_rms")
    data = decode_entries(raw, keys=(*required, "obs_rms", "action_space"), required=required, source=source)
    vec_normalize = cls(venv, **{key: data[key] for key in SETTINGS})
    check_shape(data["observation_space"], vec_normalize.observation_space)
    vec_normalize.ret_rms = _rms_from_data(data["ret_rms"], "ret_rms", source)
    if vec_normalize.norm_obs:
        if "obs_rms" not in data:
            raise SaveFileError(f"{source} is damaged: it normalizes observations but has no obs_rms statistics")
        current = vec_normalize.obs_rms
        if isinstance(current, dict):
            saved = data["obs_rms"] if isinstance(data["obs_rms"], dict) else {}
            if set(saved) != set(current):
                raise SaveFileError(f"{source} has statistics for the keys {sorted(saved)}, expected {sorted(current)}")
            loaded = {key: _rms_from_data(saved[key], f"obs_rms[{key!r}]", source) for key in current}
        else:
            loaded = _rms_from_data(data["obs_rms"], "obs_rms", source)
        for key, rms in loaded.items() if isinstance(loaded, dict) else [(None, loaded)]:
            expected = (current[key] if key is not None else current).mean.shape
            if rms.mean.shape != expected:
                raise SaveFileError(f"{source}: the obs_rms statistics have shape {rms.mean.shape}, the env's {expected}")
        vec_normalize.obs_rms = loaded
    return vec_normalize
