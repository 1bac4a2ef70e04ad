"""Key-value logger with Stable-Baselines3's interface and output formats.

Algorithms record values once per iteration with :meth:`Logger.record` and write them all with
:meth:`Logger.dump`. Values may be JAX device arrays: they stay on the device until ``dump``,
where every pending array is fetched in a single ``jax.device_get`` call, so recording a loss
inside the training loop never blocks on the accelerator.
"""

import csv
import datetime
import json
import os
import tempfile
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sbx_fast.common.logger_formats import (  # SB3 users import them from here
    CSVOutputFormat,
    Figure,
    FormatUnsupportedError,
    HParam,
    HumanOutputFormat,
    Image,
    JSONOutputFormat,
    KVWriter,
    SeqWriter,
    TensorBoardOutputFormat,
    Video,
    filter_excluded_keys,
    make_output_format,
    to_host,
)

__all__ = [
    "CSVOutputFormat",
    "DEBUG",
    "DISABLED",
    "ERROR",
    "Figure",
    "FormatUnsupportedError",
    "HParam",
    "HumanOutputFormat",
    "INFO",
    "Image",
    "JSONOutputFormat",
    "KVWriter",
    "Logger",
    "SeqWriter",
    "TensorBoardOutputFormat",
    "Video",
    "WARN",
    "configure",
    "filter_excluded_keys",
    "make_output_format",
    "read_csv",
    "read_json",
    "to_host",
]

DEBUG = 10
INFO = 20
WARN = 30
ERROR = 40
DISABLED = 50

# ``exclude`` as given to ``record``: one format name, several, or none.
ExcludeArg = str | tuple[str, ...] | None


def _log_at(level: int, name: str) -> Callable[..., None]:
    """The method ``Logger.<name>(*args)``: ``log`` at one level.

    :param level: the level (DEBUG, INFO, WARN or ERROR).
    :param name: the method's name.
    :return: the method.
    """

    def log_at(self, *args: Any) -> None:
        self.log(*args, level=level)

    log_at.__name__ = name
    log_at.__qualname__ = f"Logger.{name}"
    log_at.__doc__ = f"``log`` at the {name.upper()} level.\n\n:param args: the things to log"
    return log_at


class Logger:
    """
    The logger: collects the values of one iteration and writes them to its output formats on ``dump``.

    :param folder: the logging location (None if nothing is written to files)
    :param output_formats: the output formats to write to
    """

    def __init__(self, folder: str | None, output_formats: list[KVWriter]):
        self.name_to_value: dict[str, Any] = defaultdict(float)  # values this iteration
        self.name_to_count: dict[str, int] = defaultdict(int)
        self.name_to_excluded: dict[str, tuple[str, ...]] = {}
        self.level = INFO
        self.dir = folder
        self.output_formats = output_formats

    @staticmethod
    def to_tuple(string_or_tuple: ExcludeArg) -> tuple[str, ...]:
        """
        Normalize an ``exclude`` argument to a tuple of format names.

        A tuple avoids substring matches: ``"log" in "stdout,log"`` would be true for a plain string.

        :param string_or_tuple: one format name, a tuple of names, or None
        :return: the names as a tuple (``("",)`` for None)
        """
        if string_or_tuple is None:
            return ("",)
        if isinstance(string_or_tuple, tuple):
            return string_or_tuple
        return (string_or_tuple,)

    def record(self, key: str, value: Any, exclude: ExcludeArg = None) -> None:
        """
        Log a value of some diagnostic. Call this once for each diagnostic quantity, each iteration;
        if called several times, the last value is used.

        :param key: the key to log the value under, usually ``"group/name"``
        :param value: the value: a number, string, numpy or JAX array (kept on the device until ``dump``),
            ``Video``, ``Figure``, ``Image`` or ``HParam``
        :param exclude: output formats that must not write this key, e.g. ``"tensorboard"`` or ``("stdout", "log")``
        """
        self.name_to_value[key] = value
        self.name_to_excluded[key] = self.to_tuple(exclude)

    def record_mean(self, key: str, value: Any, exclude: ExcludeArg = None) -> None:
        """
        The same as ``record()``, but if called several times, the values are averaged.

        :param key: the key to log the value under
        :param value: the value (a number, or a numpy or JAX array); None is ignored
        :param exclude: output formats that must not write this key
        """
        if value is None:
            return
        old_val, count = self.name_to_value[key], self.name_to_count[key]
        self.name_to_value[key] = old_val * count / (count + 1) + value / (count + 1)
        self.name_to_count[key] = count + 1
        self.name_to_excluded[key] = self.to_tuple(exclude)

    def get_log_dict(self) -> dict[str, Any]:
        """
        Get the values recorded since the last ``dump`` (as recorded: device arrays are not fetched).

        :return: the recorded values, by key
        """
        return self.name_to_value

    def dump(self, step: int = 0) -> None:
        """
        Write all the values recorded since the last dump to every output format, then forget them.

        :param step: the step the values belong to (TensorBoard's x axis), usually ``num_timesteps``
        """
        if self.level == DISABLED:
            return
        # one host transfer for every format, instead of one per format
        key_values = to_host(self.name_to_value)
        for _format in self.output_formats:
            if isinstance(_format, KVWriter):
                _format.write(key_values, self.name_to_excluded, step)

        self.name_to_value.clear()
        self.name_to_count.clear()
        self.name_to_excluded.clear()

    def log(self, *args: Any, level: int = INFO) -> None:
        """
        Write the arguments, separated by spaces, to the text outputs (stdout, log.txt),
        if the logger's level is at most ``level``.

        :param args: the things to log (converted with ``str``)
        :param level: the level of this message: DEBUG=10, INFO=20, WARN=30, ERROR=40, DISABLED=50
        """
        if self.level <= level:
            self._do_log(args)

    debug = _log_at(DEBUG, "debug")
    info = _log_at(INFO, "info")
    warn = _log_at(WARN, "warn")
    error = _log_at(ERROR, "error")

    def set_level(self, level: int) -> None:
        """
        Set the logging threshold. At DISABLED (50), ``dump`` writes nothing.

        :param level: the logging level: DEBUG=10, INFO=20, WARN=30, ERROR=40, DISABLED=50
        """
        self.level = level

    def get_dir(self) -> str | None:
        """
        Get the directory that log files are written to (None if there is none).

        :return: the logging directory
        """
        return self.dir

    def close(self) -> None:
        """
        Close every output format.
        """
        for _format in self.output_formats:
            _format.close()

    def _do_log(self, args: Sequence[Any]) -> None:
        for _format in self.output_formats:
            if isinstance(_format, SeqWriter):
                _format.write_sequence([str(arg) for arg in args])


def configure(folder: str | None = None, format_strings: list[str] | None = None) -> Logger:
    """
    Make a logger.

    :param folder: the save location (if None, ``$SB3_LOGDIR``; if that is unset, ``<tempdir>/SB3-<date and time>``)
    :param format_strings: the output formats (if None, ``$SB3_LOG_FORMAT`` split at commas;
        if that is unset, ``["stdout", "log", "csv"]``)
    :return: the logger
    """
    if folder is None:
        folder = os.getenv("SB3_LOGDIR")
    if folder is None:
        folder = os.path.join(tempfile.gettempdir(), datetime.datetime.now().strftime("SB3-%Y-%m-%d-%H-%M-%S-%f"))
    assert isinstance(folder, str)
    os.makedirs(folder, exist_ok=True)

    log_suffix = ""
    if format_strings is None:
        format_strings = os.getenv("SB3_LOG_FORMAT", "stdout,log,csv").split(",")

    format_strings = [f for f in format_strings if f]
    output_formats = [make_output_format(f, folder, log_suffix) for f in format_strings]

    logger = Logger(folder=folder, output_formats=output_formats)
    # only say where when something is written there
    if len(format_strings) > 0 and format_strings != ["stdout"]:
        logger.log(f"Logging to {folder}")
    return logger


# ================================================================
# Readers
# ================================================================


def _parse_cell(cell: str) -> Any:
    if cell == "":
        return np.nan
    try:
        return int(cell)
    except ValueError:
        pass
    try:
        return float(cell)
    except ValueError:
        return cell


def _columns(rows: list[dict[str, Any]], keys: list[str]) -> dict[str, np.ndarray]:
    columns = {}
    for key in keys:
        values = [row.get(key, np.nan) for row in rows]
        try:
            columns[key] = np.asarray(values, dtype=float) if any(isinstance(v, float) for v in values) else np.asarray(values)
        except (TypeError, ValueError):
            columns[key] = np.asarray(values, dtype=object)
    return columns


def read_json(filename: str) -> Any:
    """
    Read a ``progress.json`` file written by ``JSONOutputFormat``.

    :param filename: the file path to read
    :return: a ``pandas.DataFrame`` if pandas is installed (as SB3), else a dict mapping each key
        to a numpy array with one entry per dump (NaN where a dump lacked the key)
    """
    with open(filename) as file_handler:
        rows = [json.loads(line) for line in file_handler if line.strip()]
    try:
        import pandas
    except ImportError:
        keys = list(dict.fromkeys(key for row in rows for key in row))
        return _columns(rows, keys)
    return pandas.DataFrame(rows)


def read_csv(filename: str) -> Any:
    """
    Read a ``progress.csv`` file written by ``CSVOutputFormat``.

    :param filename: the file path to read
    :return: a ``pandas.DataFrame`` if pandas is installed (as SB3), else a dict mapping each column
        to a numpy array (NaN for empty cells)
    """
    try:
        import pandas
    except ImportError:
        with open(filename, newline="") as file_handler:
            reader = csv.reader(line for line in file_handler if not line.startswith("#"))
            header = next(reader, [])
            rows = [dict(zip(header, (_parse_cell(cell) for cell in row), strict=False)) for row in reader]
        return _columns(rows, header)
    return pandas.read_csv(filename, index_col=None, comment="#")
