"""The logger's output formats (stdout, log, json, csv, tensorboard) and the rich values some of them write."""

import json
import os
import sys
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

import numpy as np


class Video:
    """
    Video data class storing the video frames and the frames per second.

    :param frames: frames to create the video from, shape (N, T, C, H, W), uint8 or float in [0, 1]
        (numpy or JAX array)
    :param fps: frames per second
    """

    def __init__(self, frames: Any, fps: float | int):
        self.frames = frames
        self.fps = fps


class Figure:
    """
    Figure data class storing a matplotlib figure and whether to close the figure after logging it.

    :param figure: the matplotlib figure to log
    :param close: if True, close the figure after logging it
    """

    def __init__(self, figure: Any, close: bool):
        self.figure = figure
        self.close = close


class Image:
    """
    Image data class storing an image and its data format.

    :param image: the image to log (numpy or JAX array, or a path string)
    :param dataformats: image data format specification of the form NCHW, NHWC, CHW, HWC, HW, WH, etc.
        Gymnasium envs normally render 'HWC' (channel last).
    """

    def __init__(self, image: Any, dataformats: str):
        self.image = image
        self.dataformats = dataformats


class HParam:
    """
    Hyperparameter data class storing hyperparameters and metrics in dictionaries.

    :param hparam_dict: key-value pairs of hyperparameters to log
    :param metric_dict: key-value pairs of metrics to log.
        A non-empty metrics dict is required to display hyperparameters in TensorBoard's HPARAMS tab.
    """

    def __init__(self, hparam_dict: Mapping[str, bool | str | float | int | None], metric_dict: Mapping[str, float | int]):
        self.hparam_dict = hparam_dict
        if not metric_dict:
            raise ValueError("`metric_dict` must not be empty to display hyperparameters to the HPARAMS tensorboard tab.")
        self.metric_dict = metric_dict


class FormatUnsupportedError(NotImplementedError):
    """
    Raised when a value type (video, figure, ...) cannot be written by an output format.

    :param unsupported_formats: the formats that cannot write the value, for instance ``["stdout"]``
    :param value_description: description of the value that cannot be logged by this format
    """

    def __init__(self, unsupported_formats: Sequence[str], value_description: str):
        if len(unsupported_formats) > 1:
            format_str = f"formats {', '.join(unsupported_formats)} are"
        else:
            format_str = f"format {unsupported_formats[0]} is"
        super().__init__(
            f"The {format_str} not supported for the {value_description} value logged.\n"
            f"You can exclude formats via the `exclude` parameter of the logger's `record` function."
        )


_SPECIAL_TYPES = (Video, Figure, Image, HParam)


def _check_supported(value: Any, formats: Sequence[str]) -> None:
    """Raise ``FormatUnsupportedError`` if ``value`` is a rich type that text formats cannot write."""
    for kind in _SPECIAL_TYPES:
        if isinstance(value, kind):
            raise FormatUnsupportedError(formats, kind.__name__.lower())


def to_host(key_values: Mapping[str, Any]) -> dict[str, Any]:
    """
    Bring logged values to the host as plain Python values.

    JAX arrays are fetched together in one ``jax.device_get`` (a single synchronisation point);
    zero-dimensional arrays and numpy scalars become Python ``float`` / ``int`` / ``bool``;
    arrays with one or more dimensions stay numpy arrays. Other values pass through unchanged.

    :param key_values: the recorded values, by key
    :return: a new dict with host values, same keys and order
    """
    out = dict(key_values)
    jax = sys.modules.get("jax")  # only consider JAX arrays if JAX is already in use
    if jax is not None:
        device_keys = [key for key, value in out.items() if isinstance(value, jax.Array)]
        if device_keys:
            fetched = jax.device_get([out[key] for key in device_keys])
            out.update(zip(device_keys, fetched, strict=True))
    for key, value in out.items():
        if isinstance(value, np.generic) or (isinstance(value, np.ndarray) and value.ndim == 0):
            out[key] = value.item()
    return out


def _as_numpy(value: Any) -> Any:
    """Convert a JAX array (or any array-like but strings/paths) to numpy for tensorboardX."""
    if isinstance(value, str | np.ndarray) or not hasattr(value, "__array__"):
        return value
    return np.asarray(value)


class KVWriter:
    """
    Key-value writer: the interface of every output format that ``Logger.dump`` writes to.
    """

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        """
        Write a dictionary of values.

        :param key_values: the values to write, by key
        :param key_excluded: for each key, the names of the formats that must not write it
        :param step: the step (usually ``num_timesteps``) the values belong to
        """
        raise NotImplementedError

    def close(self) -> None:
        """
        Close owned resources.
        """
        raise NotImplementedError


class SeqWriter:
    """
    Sequence writer: the interface of formats that ``Logger.log`` writes free text to.
    """

    def write_sequence(self, sequence: Sequence[str]) -> None:
        """
        Write a sequence of strings, separated by spaces, as one line.

        :param sequence: the strings to write
        """
        raise NotImplementedError


def _is_excluded(key_excluded: Mapping[str, tuple[str, ...] | None], key: str, *formats: str) -> bool:
    excluded = key_excluded.get(key)
    return excluded is not None and any(f in excluded for f in formats)


def filter_excluded_keys(
    key_values: dict[str, Any], key_excluded: Mapping[str, tuple[str, ...] | None], _format: str
) -> dict[str, Any]:
    """
    Filter out the keys that ``key_excluded`` excludes for the given format.

    :param key_values: log dictionary to be filtered
    :param key_excluded: keys to be excluded per format
    :param _format: format for which this filter is run
    :return: dict without the excluded keys
    """
    return {key: value for key, value in key_values.items() if not _is_excluded(key_excluded, key, _format)}


class HumanOutputFormat(KVWriter, SeqWriter):
    """
    A human-readable output format producing ASCII tables of key-value pairs (the table SB3 prints).

    Keys are sorted; a key ``"tag/name"`` is shown as ``name`` indented under a ``tag/`` row.
    Floats are shown with 3 significant digits.

    :param filename_or_file: the file to write the log to (a path, or an open text stream such as ``sys.stdout``)
    :param max_length: the maximum length of keys and values to write to output.
        Longer outputs are truncated; an error is raised if two keys truncate to the same string.
        The maximum output width is ``2 * max_length + 7``; the default of 36 keeps lines within 79 characters.
    """

    def __init__(self, filename_or_file: str | TextIO, max_length: int = 36):
        self.max_length = max_length
        if isinstance(filename_or_file, str):
            self.file = open(filename_or_file, "w")  # noqa: SIM115 (owned, closed in close())
            self.own_file = True
        else:
            assert hasattr(filename_or_file, "write"), f"Expected file or str, got {filename_or_file}"
            self.file = filename_or_file
            self.own_file = False

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        key_values = to_host(key_values)
        # (tag, shown key) -> shown value; the tag keeps equal names under different tags apart
        key2str: dict[tuple[str | None, str], str] = {}
        tag = None
        for key, value in sorted(key_values.items()):
            if _is_excluded(key_excluded, key, "stdout", "log"):
                continue
            _check_supported(value, ["stdout", "log"])
            value_str = f"{value:<8.3g}" if isinstance(value, float) else str(value)

            if key.find("/") > 0:
                tag = key[: key.find("/") + 1]
                key2str[(tag, self._truncate(tag))] = ""
            if tag is not None and tag in key:
                key = "   " + key[len(tag) :]

            truncated_key = self._truncate(key)
            if (tag, truncated_key) in key2str:
                raise ValueError(
                    f"Key '{key}' truncated to '{truncated_key}' that already exists. Consider increasing `max_length`."
                )
            key2str[(tag, truncated_key)] = self._truncate(value_str)

        if len(key2str) == 0:
            warnings.warn("Tried to write empty key-value dict", stacklevel=2)
            return
        key_width = max(len(shown) for _, shown in key2str)
        val_width = max(map(len, key2str.values()))

        dashes = "-" * (key_width + val_width + 7)
        lines = [dashes]
        for (_, key), value in key2str.items():
            lines.append(f"| {key}{' ' * (key_width - len(key))} | {value}{' ' * (val_width - len(value))} |")
        lines.append(dashes)
        text = "\n".join(lines) + "\n"

        if getattr(self.file, "name", None) == "<stdout>":
            # tqdm.write keeps an active progress bar from being torn by the table
            from tqdm import tqdm

            tqdm.write(text, file=sys.stdout, end="")
        else:
            self.file.write(text)
        self.file.flush()

    def _truncate(self, string: str) -> str:
        if len(string) > self.max_length:
            string = string[: self.max_length - 3] + "..."
        return string

    def write_sequence(self, sequence: Sequence[str]) -> None:
        self.file.write(" ".join(sequence) + "\n")
        self.file.flush()

    def close(self) -> None:
        """
        Close the file (only if this format opened it).
        """
        if self.own_file:
            self.file.close()


class JSONOutputFormat(KVWriter):
    """
    Log to a file in the JSON-lines format: one JSON object per ``dump``.

    :param filename: the file to write the log to
    """

    def __init__(self, filename: str):
        self.file = open(filename, "w")  # noqa: SIM115 (owned, closed in close())

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        def cast_to_json_serializable(value: Any) -> Any:
            _check_supported(value, ["json"])
            if hasattr(value, "dtype"):
                if value.size == 1:
                    # a dimensionless array or one holding a single number is written as that number
                    return np.asarray(value).reshape(()).item()
                return value.tolist()
            return value

        key_values = to_host(filter_excluded_keys(key_values, key_excluded, "json"))
        key_values = {key: cast_to_json_serializable(value) for key, value in key_values.items()}
        self.file.write(json.dumps(key_values) + "\n")
        self.file.flush()

    def close(self) -> None:
        """
        Close the file.
        """
        self.file.close()


class CSVOutputFormat(KVWriter):
    """
    Log to a file in the CSV format. A key first seen in a later ``dump`` adds a column:
    the header is rewritten and earlier rows get an empty cell for it.

    :param filename: the file to write the log to
    """

    def __init__(self, filename: str):
        self.file = open(filename, "w+")  # noqa: SIM115 (owned, closed in close())
        self.keys: list[str] = []
        self.separator = ","
        self.quotechar = '"'

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        key_values = to_host(filter_excluded_keys(key_values, key_excluded, "csv"))
        extra_keys = sorted(key_values.keys() - set(self.keys))
        if extra_keys:
            self.keys.extend(extra_keys)
            self.file.seek(0)
            lines = self.file.readlines()
            self.file.seek(0)
            self.file.write(self.separator.join(self.keys) + "\n")
            for line in lines[1:]:
                self.file.write(line[:-1] + self.separator * len(extra_keys) + "\n")
        cells = []
        for key in self.keys:
            value = key_values.get(key)
            _check_supported(value, ["csv"])
            if isinstance(value, str):
                # quote text so that separators inside it do not split the cell
                cells.append(self.quotechar + value.replace(self.quotechar, 2 * self.quotechar) + self.quotechar)
            elif value is not None:
                cells.append(str(value))
            else:
                cells.append("")
        self.file.write(self.separator.join(cells) + "\n")
        self.file.flush()

    def close(self) -> None:
        """
        Close the file.
        """
        self.file.close()


def _write_synchronously(writer: Any) -> None:
    """Make ``writer`` write each event to the file at once, so that ``flush()`` puts it on disk (as SB3's torch writer).

    tensorboardX queues events for a background thread and its ``flush()`` does not drain that queue, so an event
    reached the disk only at ``close()`` or after ``flush_secs`` (120 s). Here the thread is stopped (after writing
    what it holds) and events go straight to the file writer. Private attributes: left asynchronous if they change.
    """
    try:
        event_file_writer = writer._get_file_writer().event_writer
        records, worker = event_file_writer._ev_writer, event_file_writer._worker
    except AttributeError:
        return
    worker.stop()  # writes the queued events first (the queue is FIFO), then ends

    def add_event(event: Any) -> None:
        if not event_file_writer._closed:
            records.write_event(event)

    event_file_writer.add_event = add_event


class TensorBoardOutputFormat(KVWriter):
    """
    Write key/value pairs as TensorBoard events (through ``tensorboardX``).

    Numbers become scalars, strings text, arrays with one or more dimensions histograms;
    ``Video``, ``Figure``, ``Image`` and ``HParam`` values use the matching TensorBoard panel.

    :param folder: the folder to write the event file to
    """

    def __init__(self, folder: str):
        try:
            from tensorboardX import SummaryWriter
        except ImportError as e:
            raise ImportError(
                "TensorBoard logging needs the tensorboardX package, install it with `pip install sbx_fast[tensorboard]`"
            ) from e
        self.writer = SummaryWriter(log_dir=folder)
        _write_synchronously(self.writer)

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        key_values = to_host(key_values)
        for key, value in sorted(key_values.items()):
            if _is_excluded(key_excluded, key, "tensorboard"):
                continue
            if isinstance(value, str):
                self.writer.add_text(key, value, step)
            elif isinstance(value, bool | int | float):
                self.writer.add_scalar(key, value, step)
            elif isinstance(value, np.ndarray):
                self.writer.add_histogram(key, value, step)
            elif isinstance(value, Video):
                self.writer.add_video(key, _as_numpy(value.frames), step, value.fps)
            elif isinstance(value, Figure):
                self.writer.add_figure(key, value.figure, step, close=value.close)
            elif isinstance(value, Image):
                self.writer.add_image(key, _as_numpy(value.image), step, dataformats=value.dataformats)
            elif isinstance(value, HParam):
                from tensorboardX.summary import hparams

                # written by hand rather than add_hparams, which would open a sub-folder
                file_writer = self.writer._get_file_writer()
                for summary in hparams(dict(value.hparam_dict), metric_dict=dict(value.metric_dict)):
                    file_writer.add_summary(summary)
        self.writer.flush()

    def close(self) -> None:
        """
        Close the event file.
        """
        if self.writer:
            self.writer.close()
            self.writer = None


def make_output_format(_format: str, log_dir: str, log_suffix: str = "") -> KVWriter:
    """
    Return an output format writing into ``log_dir``.

    :param _format: the requested format: 'stdout', 'log' (``log.txt``), 'json' (``progress.json``),
        'csv' (``progress.csv``) or 'tensorboard' (an event file)
    :param log_dir: the logging directory (created if needed)
    :param log_suffix: the suffix for the log file names
    :return: the output format
    """
    os.makedirs(log_dir, exist_ok=True)
    if _format == "stdout":
        return HumanOutputFormat(sys.stdout)
    elif _format == "log":
        return HumanOutputFormat(os.path.join(log_dir, f"log{log_suffix}.txt"))
    elif _format == "json":
        return JSONOutputFormat(os.path.join(log_dir, f"progress{log_suffix}.json"))
    elif _format == "csv":
        return CSVOutputFormat(os.path.join(log_dir, f"progress{log_suffix}.csv"))
    elif _format == "tensorboard":
        return TensorBoardOutputFormat(log_dir)
    raise ValueError(f"Unknown format specified: {_format!r}, expected one of 'stdout', 'log', 'json', 'csv', 'tensorboard'")
