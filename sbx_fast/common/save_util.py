"""Model files: a zip holding JSON data and the serialized state pytree, written atomically.

Layout (``model.zip``):
  data                      JSON: hyperparameters and attributes; objects JSON cannot hold (spaces, schedules,
                            classes, arrays) are encoded as data by :mod:`sbx_fast.common.save_codec`, never pickled
  state.msgpack             the algorithm state (parameters, optimizer states, targets, counters; flax msgpack)
  _sbx_fast_version         the version that wrote the file
  _sbx_fast_format_version  the version of this layout (:data:`FORMAT_VERSION`); files without it are sbx_fast
                            0.1's, whose data entries may be cloudpickled (read only with ``allow_pickle=True``)
  system_info.txt           OS, Python, JAX versions (for bug reports)

Reading a file decodes only data: pickled entries of old files are decoded only with ``allow_pickle=True``
(and only the entries the model uses). See SECURITY.md.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import pathlib
import platform
import re
import tempfile
import time
import warnings
import zipfile
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from typing import IO, Any

import cloudpickle

from sbx_fast.common import save_codec
from sbx_fast.common.errors import SaveFileError
from sbx_fast.common.open_path import open_path, open_path_pathlib, open_path_str  # noqa: F401 (SB3 has them here)
from sbx_fast.version import __version__

DATA_FILE = "data"
STATE_FILE = "state.msgpack"
VERSION_FILE = "_sbx_fast_version"
FORMAT_FILE = "_sbx_fast_format_version"
SYSTEM_INFO_FILE = "system_info.txt"
# The version of the data-only layout of every file sbx_fast writes (model zips, replay buffers, VecNormalize).
# A file of a newer major version is refused with a clear error; minor versions only add what older readers skip.
FORMAT_VERSION = "1.0.0"
# Temporary files of a save killed mid-way older than this are removed by the next save of the same target.
STALE_TMP_SECONDS = 30.0

PICKLE_HELP = (
    "Unpickling runs code stored in the file: pass allow_pickle=True (sbx-fast enjoy --allow-pickle) only for a file "
    "you trust, then save it again to get a data-only file (see SECURITY.md)."
)


def data_to_json(data: dict[str, Any], progress_remaining: float = 1.0) -> str:
    """Encode attributes as JSON data (:mod:`sbx_fast.common.save_codec`); nothing is pickled.

    A value the codec cannot hold is saved as a placeholder with a warning: a schedule (a lambda) as its value at
    ``progress_remaining``, anything else (a custom class) is left out when loading (pass it in ``custom_objects``).

    :param data: attribute name -> value.
    :param progress_remaining: where training stands (the value an unstorable schedule is saved at).
    :return: the JSON text.
    """
    encoded: dict[str, Any] = {}
    for key, value in data.items():
        try:
            encoded[key] = save_codec.encode(value)
        except save_codec.NotStorable as e:
            constant = _schedule_value(key, value, progress_remaining)
            encoded[key] = save_codec.encode_unstorable(value, constant)
            kept = f"its current value {constant} is saved instead" if constant is not None else "it is left out"
            warnings.warn(
                f"{key!r} ({e}, {value!r:.100}) cannot be stored as data, and sbx_fast never pickles: {kept}; "
                f"pass custom_objects={{{key!r}: ...}} to load() to restore it",
                UserWarning,
                stacklevel=4,  # the caller of model.save()
            )
    return json.dumps(encoded, indent=2, allow_nan=True)


def _schedule_value(key: str, value: Any, progress_remaining: float) -> float | None:
    if key not in save_codec.SCHEDULE_KEYS or not callable(value) or isinstance(value, type):
        return None
    try:
        result = float(value(progress_remaining))
    except Exception:  # not a schedule after all
        return None
    return result


def json_to_data(
    text: str, custom_objects: dict[str, Any] | None = None, allow_pickle: bool = False, **options: Any
) -> dict[str, Any]:
    """Decode :func:`data_to_json` (and the data of sbx_fast 0.1's files, whose entries may be cloudpickled).

    :param text: the JSON text.
    :param custom_objects: attribute name -> value used instead of the stored one, which is not decoded.
    :param allow_pickle: decode pickled entries (this runs code stored in the file: trusted files only).
    :param options: ``keys``, ``required`` and ``source`` of :func:`decode_entries`.
    :return: attribute name -> value.
    """
    return decode_entries(_json_object(text, options.get("source", "the file")), custom_objects, allow_pickle, **options)


def _json_object(text: str | bytes, source: str) -> dict[str, Any]:
    """The JSON object of a data entry, with a clear error for a damaged one."""
    try:
        raw = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SaveFileError(f"The data entry of {source} is damaged (not JSON): {e}") from None
    if not isinstance(raw, dict):
        raise SaveFileError(f"The data entry of {source} is damaged (not a JSON object)")
    return raw


def decode_entries(
    raw: dict[str, Any],
    custom_objects: dict[str, Any] | None = None,
    allow_pickle: bool = False,
    keys: Collection[str] | None = None,
    required: Collection[str] = (),
    source: str = "the file",
) -> dict[str, Any]:
    """Decode the parsed JSON of :func:`data_to_json` (see :func:`json_to_data`).

    :param raw: the JSON object.
    :param custom_objects: attribute name -> value used instead of the stored one, which is not decoded.
    :param allow_pickle: decode pickled entries (this runs code stored in the file: trusted files only).
    :param keys: the attributes to decode (None: all); the others are ignored, not decoded.
    :param required: attributes without which the file is unusable: an entry that cannot be decoded is an error
        (for the others, a warning, and the attribute keeps its default).
    :param source: the file's name, for the messages.
    :return: attribute name -> value.
    """
    custom_objects = custom_objects or {}
    wanted = [key for key in raw if keys is None or key in keys or key in required]
    pickled = [key for key in wanted if key not in custom_objects and _holds_pickle(raw[key])]
    if pickled and not allow_pickle:
        raise SaveFileError(
            f"{source} stores {sorted(pickled)} as pickles (a file written by sbx_fast 0.1 or by Stable-Baselines3). "
            + PICKLE_HELP
        )
    data: dict[str, Any] = {}
    for key in wanted:
        if key in custom_objects:
            data[key] = custom_objects[key]
            continue
        try:
            data[key] = _decode_pickled(raw[key]) if key in pickled else save_codec.decode(raw[key])
        except (save_codec.UndecodableEntry, Exception) as e:
            if key in required:
                raise SaveFileError(f"The entry {key!r} of {source} cannot be read: {e}") from None
            warnings.warn(
                f"Could not decode the saved attribute {key!r} of {source} ({e}); it keeps its default value. "
                f"Pass custom_objects={{{key!r}: <value>}} to load() to set it.",
                UserWarning,
                stacklevel=3,
            )
    return data


def _holds_pickle(value: Any) -> bool:
    if isinstance(value, dict):
        return save_codec.LEGACY_PICKLE in value or any(_holds_pickle(v) for v in value.values())
    if isinstance(value, list):
        return any(_holds_pickle(v) for v in value)
    return False


def _decode_pickled(value: Any) -> Any:
    """Only reached with allow_pickle=True."""
    if isinstance(value, dict) and save_codec.LEGACY_PICKLE in value:
        return cloudpickle.loads(base64.b64decode(value[save_codec.LEGACY_PICKLE]))
    return value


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


_OPEN_TMP_FILES: set[str] = set()  # temporary files this process is writing (never removed as stale)


def _tmp_pattern(path: pathlib.Path) -> re.Pattern[str]:
    """The names :func:`atomic_writer` gives its temporary files for ``path`` (mkstemp's 8 random characters)."""
    return re.compile(rf"^\.{re.escape(path.name)}\.[A-Za-z0-9_]{{8}}\.tmp$")


def remove_stale_tmp_files(path: str | pathlib.Path, older_than: float = STALE_TMP_SECONDS) -> list[pathlib.Path]:
    """Remove what a save of ``path`` killed mid-way (SIGKILL, power loss) left: its temporary files, matched by
    their exact name pattern, not written to for ``older_than`` seconds and not open in this process.

    :param path: the save target.
    :param older_than: the age in seconds from which a temporary file is stale.
    :return: the files removed.
    """
    path = pathlib.Path(path)
    pattern, removed = _tmp_pattern(path), []
    try:
        candidates = [entry for entry in os.scandir(path.parent) if pattern.match(entry.name)]
    except OSError:
        return removed
    now = time.time()
    for entry in candidates:
        try:
            if entry.path in _OPEN_TMP_FILES or not entry.is_file(follow_symlinks=False):
                continue
            if now - entry.stat(follow_symlinks=False).st_mtime >= older_than:
                os.remove(entry.path)
                removed.append(pathlib.Path(entry.path))
        except OSError:  # removed meanwhile, or not ours to remove
            continue
    return removed


@contextlib.contextmanager
def atomic_writer(path: str | pathlib.Path) -> Iterator[IO[bytes]]:
    """A binary file that replaces ``path`` only once it is completely written: a temporary file in the same
    folder (``.NAME.XXXXXXXX.tmp``), fsynced, then renamed over the target; on error it is removed and the target
    is untouched. Stale temporary files of the same target from a killed save are removed first.

    :param path: destination.
    :return: the file to write to.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp_files(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    _OPEN_TMP_FILES.add(tmp)
    umask = os.umask(0)
    os.umask(umask)
    try:
        # mkstemp creates the file 0600; give it the permissions a plain open() would have.
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    finally:
        _OPEN_TMP_FILES.discard(tmp)


def atomic_write_bytes(path: str | pathlib.Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` so that a crash never leaves a half-written file (see :func:`atomic_writer`).

    :param path: destination.
    :param payload: the bytes.
    """
    with atomic_writer(path) as f:
        f.write(payload)


def save_to_zip_file(
    save_path: str | pathlib.Path | io.BufferedIOBase,
    data: dict[str, Any],
    state_bytes: bytes,
    progress_remaining: float = 1.0,
) -> None:
    """Write a model file (atomically when ``save_path`` is a path).

    :param save_path: a path (".zip" is appended if it has no suffix) or a writable binary file object.
    :param data: attributes to store as JSON data.
    :param state_bytes: the serialized state.
    :param progress_remaining: where training stands (see :func:`data_to_json`).
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(DATA_FILE, data_to_json(data, progress_remaining))
        archive.writestr(STATE_FILE, state_bytes)
        write_versions(archive)
        archive.writestr(SYSTEM_INFO_FILE, _system_info())
    if isinstance(save_path, (str, pathlib.Path)):
        atomic_write_bytes(_with_zip_suffix(save_path), buffer.getvalue())
    else:
        save_path.write(buffer.getvalue())


def _major(version: str, what: str, source: str) -> int:
    try:
        return int(str(version).strip().split(".")[0])
    except ValueError:
        raise SaveFileError(f"{source} is damaged: its {what} {version!r} is not a version number") from None


def check_file_version(format_version: str | None, writer_version: str | None, source: str) -> None:
    """Refuse a file of a newer major format version, or written by a newer major version of sbx_fast.

    :param format_version: the file's format version (None: a file from before format versions, sbx_fast 0.1).
    :param writer_version: the sbx_fast version that wrote it (None if unknown).
    :param source: the file's name, for the message.
    """
    if format_version is not None and _major(format_version, "format version", source) > _major(FORMAT_VERSION, "", ""):
        raise SaveFileError(
            f"{source} has format version {format_version}, newer than the {FORMAT_VERSION} this sbx_fast "
            f"({__version__}) reads: upgrade sbx_fast to load it"
        )
    known = writer_version is not None and writer_version != "unknown"
    if known and _major(writer_version, "sbx_fast version", source) > _major(__version__, "", ""):
        raise SaveFileError(
            f"{source} was written by sbx_fast {writer_version}, a newer major version than this one ({__version__}): "
            "upgrade sbx_fast to load it"
        )


def write_versions(archive: zipfile.ZipFile) -> None:
    """Write the members that date a data file: sbx_fast's version and the format's.

    :param archive: the zip being written.
    """
    archive.writestr(VERSION_FILE, __version__)
    archive.writestr(FORMAT_FILE, FORMAT_VERSION)


@contextlib.contextmanager
def read_data_archive(file: IO[bytes], source: str, required: str, what: str) -> Iterator[zipfile.ZipFile]:
    """Open a zip sbx_fast wrote (replay buffer, VecNormalize) and check its versions; what goes wrong while it is
    read, here or in the caller's block (a damaged, truncated or foreign file), is a :class:`SaveFileError`.

    :param file: the open binary file.
    :param source: its name, for the messages.
    :param required: the member without which it is not such a file.
    :param what: what the file holds ("replay buffer"), for the message.
    :return: the open archive.
    """
    try:
        with zipfile.ZipFile(file) as archive:
            names = set(archive.namelist())
            if required not in names:
                raise SaveFileError(f"{source} is not an sbx_fast {what} file (no {required})")
            format_version = archive.read(FORMAT_FILE).decode() if FORMAT_FILE in names else None
            version = archive.read(VERSION_FILE).decode() if VERSION_FILE in names else None
            check_file_version(format_version, version, source)
            yield archive
    except SaveFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, TypeError) as e:
        raise SaveFileError(f"{source} is damaged (truncated or corrupt): {type(e).__name__}: {e}") from None


@dataclass
class ModelFile:
    """A model file's members, read but not decoded (see :func:`read_model_file`)."""

    raw_data: dict[str, Any]
    state_bytes: bytes
    version: str
    format_version: str | None
    source: str

    def decode(
        self,
        custom_objects: dict[str, Any] | None = None,
        allow_pickle: bool = False,
        keys: Collection[str] | None = None,
        required: Collection[str] = (),
    ) -> dict[str, Any]:
        """The data entries named in ``keys`` (all if None), decoded (see :func:`json_to_data`)."""
        return decode_entries(self.raw_data, custom_objects, allow_pickle, keys, required, self.source)

    def plain_string(self, key: str) -> str | None:
        """An entry stored as a plain JSON string (``algo_name``, ``policy_alias``), never decoding anything."""
        value = self.raw_data.get(key)
        return value if isinstance(value, str) else None


def read_model_file(load_path: str | pathlib.Path | io.BufferedIOBase) -> ModelFile:
    """Read a model file's members and check its versions, decoding nothing: a missing, damaged, foreign or newer
    file is a clear error (:class:`SaveFileError`, or FileNotFoundError), never a zipfile or JSON traceback.

    :param load_path: a path (".zip" is tried if the path does not exist) or a readable binary file object.
    :return: the members.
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
    name = str(load_path) if isinstance(load_path, (str, pathlib.Path)) else "the model file"
    try:
        with zipfile.ZipFile(source) as archive:
            names = set(archive.namelist())
            if "policy.pth" in names or "pytorch_variables.pth" in names:
                raise SaveFileError(
                    f"{name} is a Stable-Baselines3 (PyTorch) model file. sbx_fast cannot read PyTorch weights: "
                    "load it with stable_baselines3, or retrain with sbx_fast."
                )
            missing = {DATA_FILE, STATE_FILE} - names
            if missing:
                raise SaveFileError(f"{name} is not an sbx_fast model file (missing {sorted(missing)})")
            text = archive.read(DATA_FILE)
            state_bytes = archive.read(STATE_FILE)
            version = archive.read(VERSION_FILE).decode() if VERSION_FILE in names else "unknown"
            format_version = archive.read(FORMAT_FILE).decode() if FORMAT_FILE in names else None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, UnicodeDecodeError, ValueError) as e:
        if isinstance(e, SaveFileError):
            raise
        raise SaveFileError(f"{name} is damaged (not a zip archive, truncated or corrupt): {e}") from None
    except OSError as e:  # a zip member that does not decompress (zlib.error is not an OSError, BadZipFile covers it)
        raise SaveFileError(f"{name} is damaged: {e}") from None
    check_file_version(format_version, version, name)
    return ModelFile(_json_object(text, name), state_bytes, version, format_version, name)


def load_from_zip_file(
    load_path: str | pathlib.Path | io.BufferedIOBase,
    custom_objects: dict[str, Any] | None = None,
    allow_pickle: bool = False,
) -> tuple[dict[str, Any], bytes, str]:
    """Read a model file and decode all its data entries (``BaseAlgorithm.load`` decodes only those it uses).

    :param load_path: a path (".zip" is tried if the path does not exist) or a readable binary file object.
    :param custom_objects: see :func:`json_to_data`.
    :param allow_pickle: decode pickled entries of old files (runs code stored in the file: trusted files only).
    :return: (data, state bytes, version that wrote the file).
    """
    model_file = read_model_file(load_path)
    return model_file.decode(custom_objects, allow_pickle), model_file.state_bytes, model_file.version


def restore_state_dict(state_bytes: bytes, source: str = "the model file") -> Any:
    """The parameter tree of a state member (flax msgpack: data only), with a clear error for a damaged one.

    :param state_bytes: the member's bytes.
    :param source: the file's name, for the message.
    :return: nested dicts of numpy arrays.
    """
    from flax import serialization

    try:
        tree = serialization.msgpack_restore(state_bytes)
    except Exception as e:  # msgpack's many error types: ExtraData, UnpackValueError, ValueError ...
        reason = f"{type(e).__name__}: {e}"
        raise SaveFileError(f"The parameters of {source} are damaged (truncated or corrupt): {reason}") from None
    if not isinstance(tree, dict):
        raise SaveFileError(f"The parameters of {source} are damaged (not a tree of arrays)")
    return tree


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


def is_json_serializable(item: Any) -> bool:
    """Whether ``item`` can be written as JSON as it is (:func:`data_to_json` encodes the others as data).

    :param item: the value.
    :return: True if ``json.dumps`` accepts it.
    """
    try:
        json.dumps(item, allow_nan=True)
        return True
    except (TypeError, ValueError, OverflowError):
        return False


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
