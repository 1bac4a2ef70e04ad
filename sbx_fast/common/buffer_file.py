"""Replay-buffer files: data only (a zip of ``.npy`` arrays and JSON metadata), never a pickle.

Layout (``save_replay_buffer(path)``; ".pkl" is appended to a path without suffix, as in SB3):
  metadata.json             the buffer's class (a whitelisted name) and settings (sizes, position, spaces, ...)
                            encoded by :mod:`sbx_fast.common.save_codec`, and the list of array members
  arrays/<n>.npy            the stored transitions (numpy's format, read with ``allow_pickle=False``)
  _sbx_fast_version, _sbx_fast_format_version   as in model files

sbx_fast 0.1 wrote cloudpickled buffers: those load only with ``allow_pickle=True``.
"""

from __future__ import annotations

import io
import json
import pathlib
import warnings
import zipfile
from typing import Any

import cloudpickle
import jax
import numpy as np

from sbx_fast.common import save_codec
from sbx_fast.common.errors import SaveFileError
from sbx_fast.common.save_util import PICKLE_HELP, atomic_writer, decode_entries, read_data_archive, write_versions

METADATA_FILE = "metadata.json"
_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
# Rebuilt on load, never stored: the storage itself, the host staging chunk, the background compile.
_NOT_STORED = ("data", "_chunk", "_chunk_count", "_chunk_pos", "_insert_ready")


def _with_pkl_suffix(path: str | pathlib.Path) -> pathlib.Path:
    path = pathlib.Path(path)
    return path if path.suffix else path.with_suffix(".pkl")


def _arrays(data: Any) -> list[tuple[str, str | None, np.ndarray]]:
    """(field, Dict key or None, host array) for every stored array."""
    out = []
    for field in _FIELDS:
        value = getattr(data, field)
        if value is None:
            continue
        if isinstance(value, dict):
            out.extend((field, key, np.asarray(sub)) for key, sub in value.items())
        else:
            out.append((field, None, np.asarray(value)))
    return out


def save_buffer(buffer: Any, path: str | pathlib.Path | io.BufferedIOBase) -> None:
    """Write ``buffer`` (atomically when ``path`` is a path).

    :param buffer: an sbx_fast ReplayBuffer.
    :param path: destination path or writable binary file object.
    """
    buffer.flush()
    attributes: dict[str, Any] = {}
    storable = getattr(buffer, "storable_attributes", None)  # a buffer may leave out or convert attributes (HER's env)
    for key, value in (storable() if storable is not None else buffer.__dict__).items():
        if key in _NOT_STORED:
            continue
        try:
            attributes[key] = save_codec.encode(value)
        except save_codec.NotStorable as e:
            message = f"The replay buffer's attribute {key!r} ({e}) cannot be stored as data: it is left out"
            warnings.warn(message, UserWarning, stacklevel=3)
    cls = type(buffer)
    metadata = {
        "class": save_codec.ref_name(cls) or f"{cls.__module__}.{cls.__qualname__}",
        "attributes": attributes,
        "arrays": [],
    }
    arrays = _arrays(buffer.data)

    def write(file: Any) -> None:
        with zipfile.ZipFile(file, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
            for index, (field, key, array) in enumerate(arrays):
                member = f"arrays/{index}.npy"
                metadata["arrays"].append({"field": field, "key": key, "member": member})
                with archive.open(member, "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, np.ascontiguousarray(array), allow_pickle=False)
            archive.writestr(METADATA_FILE, json.dumps(metadata, indent=1, allow_nan=True))
            write_versions(archive)

    if isinstance(path, (str, pathlib.Path)):
        with atomic_writer(_with_pkl_suffix(path)) as f:
            write(f)
    else:
        write(path)


def _resolve_class(name: str, candidates: list[type], observation_space: Any) -> type:
    from sbx_fast.common.buffers import DictReplayBuffer, ReplayBuffer

    try:
        return save_codec.resolve_ref(name)
    except save_codec.UndecodableEntry:
        pass
    for cls in candidates:  # the model's own (custom) buffer class, by name: never imported from the file
        if f"{cls.__module__}.{cls.__qualname__}" == name:
            return cls
    fallback = DictReplayBuffer if type(observation_space).__name__ == "Dict" else ReplayBuffer
    message = f"The replay buffer file names the class {name!r}, unknown here: it is loaded as a {fallback.__name__}"
    warnings.warn(message, UserWarning, stacklevel=4)
    return fallback


def load_buffer(
    path: str | pathlib.Path | io.BufferedIOBase, allow_pickle: bool = False, candidates: list[type] | None = None
) -> Any:
    """Read what :func:`save_buffer` wrote (or, with ``allow_pickle=True``, a pickled buffer of sbx_fast 0.1).

    :param path: source path (".pkl" tried if missing) or readable binary file object.
    :param allow_pickle: unpickle an old file (runs code stored in the file: trusted files only).
    :param candidates: buffer classes the file may name besides sbx_fast's (the model's own buffer class).
    :return: the buffer.
    """
    if isinstance(path, (str, pathlib.Path)):
        file_path = pathlib.Path(path)
        if not file_path.exists() and _with_pkl_suffix(file_path).exists():
            file_path = _with_pkl_suffix(file_path)
        name = str(file_path)
        with open(file_path, "rb") as f:
            return _load(f, name, allow_pickle, candidates or [])
    return _load(path, "the replay buffer file", allow_pickle, candidates or [])


def _load(file: Any, name: str, allow_pickle: bool, candidates: list[type]) -> Any:
    start = file.tell()
    head = file.read(4)
    file.seek(start)
    if not head:
        raise SaveFileError(f"{name} is empty: not a replay buffer file")
    if not head.startswith(b"PK"):  # not a zip: a pickle (protocol 0 has no magic bytes) or a damaged file
        if not allow_pickle:
            raise SaveFileError(
                f"{name} is not a data file sbx_fast writes: it is a pickle (a replay buffer written by sbx_fast 0.1), "
                "or a damaged file. " + PICKLE_HELP
            )
        try:
            return cloudpickle.load(file)
        except Exception as e:
            raise SaveFileError(f"{name} is damaged (truncated or corrupt pickle): {type(e).__name__}: {e}") from None
    with read_data_archive(file, name, METADATA_FILE, "replay buffer") as archive:
        metadata = json.loads(archive.read(METADATA_FILE))
        arrays = []
        for entry in metadata["arrays"]:
            with archive.open(str(entry["member"])) as f:
                arrays.append((entry["field"], entry["key"], np.lib.format.read_array(f, allow_pickle=False)))
    return _build(metadata, arrays, name, candidates)


def _build(metadata: dict[str, Any], arrays: list[tuple[str, Any, np.ndarray]], name: str, candidates: list[type]) -> Any:
    from sbx_fast.common.buffers import ReplayData
    from sbx_fast.common.preprocessing import obs_storage_spec

    required = ("observation_space", "action_space", "buffer_size", "n_envs", "pos", "full")
    attributes = decode_entries(metadata.get("attributes", {}), required=required, source=name)
    cls = _resolve_class(str(metadata.get("class")), candidates, attributes["observation_space"])
    fields: dict[str, Any] = {field: None for field in _FIELDS}
    for field, key, array in arrays:
        if key is None:
            fields[field] = array
        else:
            fields[field] = {**(fields[field] or {}), key: array}
    buffer = cls.__new__(cls)
    buffer.__dict__.update(attributes)
    buffer.obs_spec = obs_storage_spec(buffer.observation_space)
    lead = (int(buffer.buffer_size), int(buffer.n_envs))
    for field in ("actions", "rewards", "dones", "timeouts", "observations"):
        if fields[field] is None:
            raise SaveFileError(f"{name} is damaged: it has no {field}")
    for field, key, array in arrays:
        if array.shape[:2] != lead:
            where = field if key is None else f"{field}[{key!r}]"
            raise SaveFileError(f"{name} is damaged: {where} has shape {array.shape}, expected {lead} + (...)")
    if not 0 <= int(buffer.pos) < lead[0]:
        raise SaveFileError(f"{name} is damaged: position {buffer.pos} outside the buffer of size {lead[0]}")
    buffer.data = jax.device_put(ReplayData(**fields))
    buffer._insert_ready = None
    buffer._new_chunk()
    if hasattr(buffer, "_after_restore"):
        buffer._after_restore()  # what the file does not hold (HER's episode index of the goals)
    return buffer
