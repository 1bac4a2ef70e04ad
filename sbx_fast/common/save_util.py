"""Model files: a zip holding JSON data and the serialized state pytree, written atomically.

Layout (``model.zip``):
  data                  JSON: hyperparameters and attributes; objects JSON cannot hold (spaces,
                        schedules, classes) are cloudpickled and base64-encoded, as in SB3
  state.msgpack         the algorithm state (parameters, optimizer states, targets, counters)
  _sbx_fast_version     the version that wrote the file
  system_info.txt       OS, Python, JAX versions (for bug reports)
"""

from __future__ import annotations

import base64
import io
import json
import os
import pathlib
import platform
import tempfile
import zipfile
from typing import Any

import cloudpickle
import numpy as np

from sbx_fast.common._compat import missing_names
from sbx_fast.common.errors import SaveFileError, SbxFastInputError
from sbx_fast.version import __version__

DATA_FILE = "data"
STATE_FILE = "state.msgpack"
VERSION_FILE = "_sbx_fast_version"
SYSTEM_INFO_FILE = "system_info.txt"


def _is_json_plain(value: Any) -> bool:
    try:
        json.dumps(value, allow_nan=True)
        return True
    except (TypeError, ValueError, OverflowError):
        return False


def data_to_json(data: dict[str, Any]) -> str:
    """Encode attributes as JSON; values JSON cannot hold are cloudpickled into base64 strings.

    :param data: attribute name -> value.
    :return: the JSON text.
    """
    encoded: dict[str, Any] = {}
    for key, value in data.items():
        if _is_json_plain(value):
            encoded[key] = value
        else:
            encoded[key] = {
                ":type:": str(type(value)),
                ":serialized:": base64.b64encode(cloudpickle.dumps(value)).decode(),
                ":repr:": repr(value)[:200],
            }
    return json.dumps(encoded, indent=2, allow_nan=True)


def json_to_data(text: str, custom_objects: dict[str, Any] | None = None) -> dict[str, Any]:
    """Decode :func:`data_to_json`; entries named in ``custom_objects`` are replaced without being unpickled
    (SB3's way to load a file whose pickled objects no longer load, e.g. a schedule from another version).

    :param text: the JSON text.
    :param custom_objects: attribute name -> replacement value.
    :return: attribute name -> value.
    """
    custom_objects = custom_objects or {}
    raw = json.loads(text)
    data: dict[str, Any] = {}
    for key, value in raw.items():
        if key in custom_objects:
            data[key] = custom_objects[key]
        elif isinstance(value, dict) and ":serialized:" in value:
            try:
                data[key] = cloudpickle.loads(base64.b64decode(value[":serialized:"]))
            except Exception as e:  # an old or foreign pickle: tell the user which entry and how to bypass it
                raise SaveFileError(
                    f"Could not deserialize the saved attribute {key!r} ({value.get(':type:')}): {e}. "
                    f"Pass custom_objects={{{key!r}: <value>}} to load() to replace it."
                ) from e
        else:
            data[key] = value
    return data


def _system_info() -> str:
    import jax

    return "\n".join(
        [
            f"- OS: {platform.platform()}",
            f"- Python: {platform.python_version()}",
            f"- sbx_fast: {__version__}",
            f"- JAX: {jax.__version__}",
            f"- Backend: {jax.default_backend()}",
        ]
    )


def _with_zip_suffix(path: str | pathlib.Path) -> pathlib.Path:
    path = pathlib.Path(path)
    return path if path.suffix else path.with_suffix(".zip")


def atomic_write_bytes(path: str | pathlib.Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` so that a crash never leaves a half-written file: write a temporary file
    in the same folder, fsync it, then rename it over the target.

    :param path: destination.
    :param payload: the bytes.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        # mkstemp creates the file 0600; give it the permissions a plain open() would have.
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def save_to_zip_file(save_path: str | pathlib.Path | io.BufferedIOBase, data: dict[str, Any], state_bytes: bytes) -> None:
    """Write a model file (atomically when ``save_path`` is a path).

    :param save_path: a path (".zip" is appended if it has no suffix) or a writable binary file object.
    :param data: attributes to store as JSON.
    :param state_bytes: the serialized state.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(DATA_FILE, data_to_json(data))
        archive.writestr(STATE_FILE, state_bytes)
        archive.writestr(VERSION_FILE, __version__)
        archive.writestr(SYSTEM_INFO_FILE, _system_info())
    if isinstance(save_path, (str, pathlib.Path)):
        atomic_write_bytes(_with_zip_suffix(save_path), buffer.getvalue())
    else:
        save_path.write(buffer.getvalue())


def load_from_zip_file(
    load_path: str | pathlib.Path | io.BufferedIOBase, custom_objects: dict[str, Any] | None = None
) -> tuple[dict[str, Any], bytes, str]:
    """Read a model file, with a clear error for a missing, corrupt or foreign file.

    :param load_path: a path (".zip" is tried if the path does not exist) or a readable binary file object.
    :param custom_objects: see :func:`json_to_data`.
    :return: (data, state bytes, version that wrote the file).
    """
    if isinstance(load_path, (str, pathlib.Path)):
        path = pathlib.Path(load_path)
        if not path.exists() and path.with_suffix(".zip").exists():
            path = path.with_suffix(".zip")
        if not path.exists():
            raise FileNotFoundError(f"No model file at {load_path!s} (nor {path.with_suffix('.zip')!s})")
        source: Any = path
    else:
        source = load_path
    try:
        with zipfile.ZipFile(source) as archive:
            names = set(archive.namelist())
            if "policy.pth" in names or "pytorch_variables.pth" in names:
                raise SaveFileError(
                    f"{load_path!s} is a Stable-Baselines3 (PyTorch) model file. sbx_fast cannot read PyTorch weights: "
                    "load it with stable_baselines3, or retrain with sbx_fast."
                )
            missing = {DATA_FILE, STATE_FILE} - names
            if missing:
                raise SaveFileError(f"{load_path!s} is not an sbx_fast model file (missing {sorted(missing)})")
            data = json_to_data(archive.read(DATA_FILE).decode(), custom_objects)
            state_bytes = archive.read(STATE_FILE)
            version = archive.read(VERSION_FILE).decode() if VERSION_FILE in names else "unknown"
    except zipfile.BadZipFile as e:
        raise SaveFileError(f"{load_path!s} is not a valid model file (not a zip archive, or truncated): {e}") from e
    except json.JSONDecodeError as e:
        raise SaveFileError(f"The data entry of {load_path!s} is corrupt: {e}") from e
    return data, state_bytes, version


def save_pickle(path: str | pathlib.Path | io.BufferedIOBase, obj: Any) -> None:
    """Pickle ``obj`` (atomically when ``path`` is a path; ".pkl" is appended if it has no suffix).

    :param path: destination path or binary file object.
    :param obj: the object.
    """
    payload = cloudpickle.dumps(obj)
    if isinstance(path, (str, pathlib.Path)):
        path = pathlib.Path(path)
        atomic_write_bytes(path if path.suffix else path.with_suffix(".pkl"), payload)
    else:
        path.write(payload)


def load_pickle(path: str | pathlib.Path | io.BufferedIOBase) -> Any:
    """Load what :func:`save_pickle` wrote.

    :param path: source path (".pkl" tried if missing) or binary file object.
    :return: the object.
    """
    if isinstance(path, (str, pathlib.Path)):
        path = pathlib.Path(path)
        if not path.exists() and path.with_suffix(".pkl").exists():
            path = path.with_suffix(".pkl")
        with open(path, "rb") as f:
            return cloudpickle.load(f)
    return cloudpickle.load(path)


def merge_parameters(current: Any, new: Any) -> Any:
    """``current`` with the entries that ``new`` has replaced (``set_parameters(exact_match=False)``)."""
    if isinstance(current, dict) and isinstance(new, dict):
        return {key: merge_parameters(value, new[key]) if key in new else value for key, value in current.items()}
    return new


def check_same_structure(current: Any, new: Any, path: str = "") -> None:
    """Raise a clear error unless ``new`` has the nested keys and the shapes of ``current``."""
    if isinstance(current, dict):
        if not isinstance(new, dict):
            raise SbxFastInputError(f"Parameter entry {path or '/'} should be a dict, got {type(new).__name__}")
        missing, extra = set(current) - set(new), set(new) - set(current)
        if missing or extra:
            raise SbxFastInputError(
                f"Parameter entries differ at {path or '/'}: missing {sorted(missing)}, unexpected {sorted(extra)}"
            )
        for key in current:
            check_same_structure(current[key], new[key], f"{path}/{key}")
        return
    if np.shape(current) != np.shape(new):
        raise SbxFastInputError(f"Parameter {path} has shape {np.shape(new)}, expected {np.shape(current)}")


def is_json_serializable(item: Any) -> bool:
    """Whether ``item`` can be written as JSON as it is (:func:`data_to_json` pickles the others).

    :param item: the value.
    :return: True if ``json.dumps`` accepts it.
    """
    return _is_json_plain(item)


def save_to_pkl(path: str | pathlib.Path | io.BufferedIOBase, obj: Any, verbose: int = 0) -> None:
    """SB3's name for :func:`save_pickle` (".pkl" is appended to a path without suffix).

    :param path: destination path or binary file object.
    :param obj: the object.
    :param verbose: unused (SB3 compatibility).
    """
    save_pickle(path, obj)


def load_from_pkl(path: str | pathlib.Path | io.BufferedIOBase, verbose: int = 0) -> Any:
    """SB3's name for :func:`load_pickle`.

    :param path: source path (".pkl" tried if missing) or binary file object.
    :param verbose: unused (SB3 compatibility).
    :return: the object.
    """
    return load_pickle(path)


def recursive_getattr(obj: Any, attr: str, *args: Any) -> Any:
    """``getattr`` through a dotted path: ``recursive_getattr(model, "policy.observation_space")``.

    :param obj: the object to start from.
    :param attr: attribute names joined by dots.
    :param args: an optional default, used for any missing attribute along the path (as ``getattr``'s).
    :return: the attribute.
    """
    for name in attr.split("."):
        obj = getattr(obj, name, *args)
    return obj


def recursive_setattr(obj: Any, attr: str, value: Any) -> None:
    """``setattr`` through a dotted path: ``recursive_setattr(model, "policy.squash_output", False)``.

    :param obj: the object to start from.
    :param attr: attribute names joined by dots.
    :param value: the new value.
    """
    parent, _, last = attr.rpartition(".")
    setattr(recursive_getattr(obj, parent) if parent else obj, last, value)


_OPENS_ITSELF = (
    "it is SB3's helper to open files for its save and load functions; sbx_fast's take a path or a file object "
    "and open it themselves (use open() or pathlib for your own files)"
)

__getattr__ = missing_names(
    __name__, {"open_path": _OPENS_ITSELF, "open_path_str": _OPENS_ITSELF, "open_path_pathlib": _OPENS_ITSELF}
)
