"""SB3's ``save_util.open_path``: open a path or check an open binary stream, for reading or writing.

A path opened for writing gets ``suffix`` when it has none, its missing parent folders are created (with a
warning), and a path that is a folder is written as ``<path>_2`` instead (with a warning). A path opened for
reading that does not exist is tried again with ``suffix``. A stream is checked: open, and readable or writable.
"""

from __future__ import annotations

import functools
import io
import pathlib
import warnings

__all__ = ["open_path", "open_path_pathlib", "open_path_str"]

_STREAMS = (io.BufferedWriter, io.BufferedReader, io.BytesIO, io.BufferedRandom)
_MODES = {"write": "w", "read": "r", "w": "w", "r": "r"}


@functools.singledispatch
def open_path(
    path: str | pathlib.Path | io.BufferedIOBase, mode: str, verbose: int = 0, suffix: str | None = None
) -> io.BufferedWriter | io.BufferedReader | io.BytesIO | io.BufferedRandom:
    """Open ``path`` (a str or pathlib.Path) or check an open binary stream.

    :param path: a path, or an open binary stream (BufferedWriter, BufferedReader, BytesIO, BufferedRandom).
    :param mode: "w" / "write" or "r" / "read".
    :param verbose: 2 warns when a file is overwritten or a path is retried with its suffix.
    :param suffix: the preferred suffix (without the dot): added to a written path without one; tried for a read
        path that does not exist.
    :return: the open binary stream.
    """
    if not isinstance(path, _STREAMS):
        raise TypeError(f"Path {path} parameter has invalid type: expected one of {_STREAMS}.")
    if path.closed:
        raise ValueError(f"File stream {path} is closed.")
    try:
        mode = _MODES[mode.lower()]
    except KeyError as e:
        raise ValueError(f"Expected mode to be either 'w' or 'r', got {mode!r}.") from e
    if (mode == "w" and not path.writable()) or (mode == "r" and not path.readable()):
        raise ValueError(f"Expected a {'writable' if mode == 'w' else 'readable'} file.")
    return path


@open_path.register(str)
def open_path_str(path: str, mode: str, verbose: int = 0, suffix: str | None = None) -> io.BufferedIOBase:
    """:func:`open_path` of a path given as a string (see :func:`open_path_pathlib`).

    :param path: the path.
    :param mode: "w" or "r".
    :param verbose: 2 warns when a file is overwritten or a path is retried with its suffix.
    :param suffix: the preferred suffix (without the dot).
    :return: the open binary stream.
    """
    return open_path_pathlib(pathlib.Path(path), mode, verbose, suffix)


@open_path.register(pathlib.Path)
def open_path_pathlib(path: pathlib.Path, mode: str, verbose: int = 0, suffix: str | None = None) -> io.BufferedIOBase:
    """:func:`open_path` of a pathlib.Path: for writing, the suffix added where the path has none, missing parent
    folders created, a folder replaced by ``<path>_2``; for reading, ``<path>.<suffix>`` tried if ``path`` is missing.

    :param path: the path.
    :param mode: "w" or "r".
    :param verbose: 2 warns when a file is overwritten or a path is retried with its suffix.
    :param suffix: the preferred suffix (without the dot).
    :return: the open binary stream.
    """
    if mode not in ("w", "r"):
        raise ValueError(f"Expected mode to be either 'w' or 'r', got {mode!r}.")
    for _ in range(3):  # at most: the suffix or the folder fix, then the missing parents
        if mode == "r":
            try:
                return open_path(path.open("rb"), mode, verbose, suffix)
            except FileNotFoundError:
                if not suffix:
                    raise
                new_path = pathlib.Path(f"{path}.{suffix}")
                if verbose >= 2:
                    warnings.warn(f"Path '{path}' not found. Attempting {new_path}.", stacklevel=2)
                path, suffix = new_path, None
            continue
        try:
            if path.suffix == "" and suffix:
                path = pathlib.Path(f"{path}.{suffix}")
            if path.is_file() and verbose >= 2:
                warnings.warn(f"Path '{path}' exists, will overwrite it.", stacklevel=2)
            return open_path(path.open("wb"), mode, verbose, suffix)
        except IsADirectoryError:
            warnings.warn(f"Path '{path}' is a folder. Will save instead to {path}_2", stacklevel=2)
            path = pathlib.Path(f"{path}_2")
        except FileNotFoundError:  # a parent folder is missing
            warnings.warn(f"Path '{path.parent}' does not exist. Will create it.", stacklevel=2)
            path.parent.mkdir(exist_ok=True, parents=True)
    return open_path(path.open("rb" if mode == "r" else "wb"), mode, verbose, suffix)
