"""Logger: SB3's keys, table, files and formats; device arrays fetched only at dump."""

import io
import json
import os
import struct
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast.common.logger import (
    DISABLED,
    INFO,
    WARN,
    CSVOutputFormat,
    FormatUnsupportedError,
    HParam,
    HumanOutputFormat,
    JSONOutputFormat,
    Logger,
    Video,
    configure,
    make_output_format,
    read_csv,
    read_json,
    to_host,
)


def _string_logger(max_length: int = 36) -> tuple[Logger, io.StringIO]:
    stream = io.StringIO()
    return Logger(folder=None, output_formats=[HumanOutputFormat(stream, max_length=max_length)]), stream


def test_human_output_table_matches_sb3_layout():
    logger, stream = _string_logger()
    logger.record("train/loss", 0.123456)
    logger.record("rollout/ep_rew_mean", jnp.float32(-12.5))
    logger.record("time/total_timesteps", 1000)
    logger.record("time/fps", np.int64(250))
    logger.dump(step=1000)
    expected = "\n".join(
        [
            "---------------------------------",
            "| rollout/           |          |",
            "|    ep_rew_mean     | -12.5    |",
            "| time/              |          |",
            "|    fps             | 250      |",
            "|    total_timesteps | 1000     |",
            "| train/             |          |",
            "|    loss            | 0.123    |",
            "---------------------------------",
            "",
        ]
    )
    assert stream.getvalue() == expected
    # dump forgets the values of the iteration
    assert logger.name_to_value == {}


def test_human_output_truncates_and_rejects_collisions():
    logger, stream = _string_logger(max_length=10)
    logger.record("a_very_long_key", "a_very_long_value")
    logger.dump()
    assert "| a_very_... | a_very_... |" in stream.getvalue()

    logger.record("a_very_long_key_1", 1)
    logger.record("a_very_long_key_2", 2)
    with pytest.raises(ValueError, match="truncated"):
        logger.dump()


def test_empty_dump_warns():
    logger, stream = _string_logger()
    with pytest.warns(UserWarning, match="empty key-value dict"):
        logger.dump()
    assert stream.getvalue() == ""


def test_device_arrays_stay_on_device_until_dump():
    logger, stream = _string_logger()
    for value in (1.0, 2.0, 6.0):
        logger.record_mean("train/loss", jnp.asarray(value))
    logger.record("train/n_updates", jnp.asarray(7, dtype=jnp.int32))
    # still JAX arrays, no host transfer yet
    assert not isinstance(logger.name_to_value["train/loss"], float | np.ndarray)
    assert logger.get_log_dict() is logger.name_to_value
    logger.dump()
    text = stream.getvalue()
    assert "| 3        |" in text  # the mean of 1, 2, 6, shown with SB3's float format
    assert "|    n_updates | 7        |" in text


def test_to_host_converts_scalars_and_keeps_arrays():
    out = to_host({"a": jnp.float32(1.5), "b": np.float32(2.5), "c": jnp.arange(3), "d": "text", "e": np.bool_(True)})
    assert out["a"] == 1.5 and type(out["a"]) is float
    assert type(out["b"]) is float
    assert isinstance(out["c"], np.ndarray) and out["c"].tolist() == [0, 1, 2]
    assert out["d"] == "text"
    assert out["e"] is True


def test_record_mean_ignores_none():
    logger = Logger(folder=None, output_formats=[])
    logger.record_mean("x", 1.0)
    logger.record_mean("x", None)
    logger.record_mean("x", 3.0)
    assert logger.name_to_value["x"] == pytest.approx(2.0)
    assert logger.name_to_count["x"] == 2


def test_csv_adds_columns_and_quotes_text(tmp_path):
    path = str(tmp_path / "progress.csv")
    logger = Logger(folder=str(tmp_path), output_formats=[CSVOutputFormat(path)])
    logger.record("a", 1)
    logger.dump()
    logger.record("a", jnp.asarray(2.5))
    logger.record("b", 'say "hi", twice')
    logger.dump()
    logger.close()
    with open(path) as file:
        lines = file.read().splitlines()
    assert lines == ["a,b", "1,", '2.5,"say ""hi"", twice"']
    data = read_csv(path)
    np.testing.assert_allclose(np.asarray(data["a"], dtype=float), [1.0, 2.5])
    assert list(data["b"])[1] == 'say "hi", twice'


def test_json_lines_and_read_json(tmp_path):
    path = str(tmp_path / "progress.json")
    logger = Logger(folder=str(tmp_path), output_formats=[JSONOutputFormat(path)])
    logger.record("x", jnp.asarray([3.0]))
    logger.record("v", np.arange(3))
    logger.record("n", 4)
    logger.dump()
    logger.record("x", 1.0)
    logger.dump()
    logger.close()
    with open(path) as file:
        rows = [json.loads(line) for line in file]
    assert rows == [{"x": 3.0, "v": [0, 1, 2], "n": 4}, {"x": 1.0}]
    data = read_json(path)
    np.testing.assert_allclose(np.asarray(data["x"], dtype=float), [3.0, 1.0])


def test_exclude_per_format(tmp_path):
    stream = io.StringIO()
    csv_path, json_path = str(tmp_path / "p.csv"), str(tmp_path / "p.json")
    formats = [HumanOutputFormat(stream), CSVOutputFormat(csv_path), JSONOutputFormat(json_path)]
    logger = Logger(folder=str(tmp_path), output_formats=formats)
    logger.record("keep", 1)
    logger.record("no_csv", 2, exclude="csv")
    logger.record("no_stdout", 3, exclude=("stdout", "log"))
    # a string is one format name, not a set of characters: "log" must not match "json"
    logger.record("no_json", 4, exclude="json")
    logger.dump()
    logger.close()
    assert "no_stdout" not in stream.getvalue() and "no_csv" in stream.getvalue()
    with open(csv_path) as file:
        assert file.readline().strip().split(",") == ["keep", "no_json", "no_stdout"]
    with open(json_path) as file:
        assert set(json.loads(file.readline())) == {"keep", "no_csv", "no_stdout"}


def test_unsupported_values_raise(tmp_path):
    logger, _ = _string_logger()
    logger.record("video", Video(np.zeros((1, 2, 3, 4, 4), dtype=np.uint8), fps=10))
    with pytest.raises(FormatUnsupportedError, match="stdout, log"):
        logger.dump()
    logger, stream = _string_logger()
    logger.record("video", Video(np.zeros((1, 2, 3, 4, 4), dtype=np.uint8), fps=10), exclude=("stdout", "log"))
    logger.record("x", 1)
    logger.dump()
    assert "video" not in stream.getvalue()
    with pytest.raises(ValueError, match="metric_dict"):
        HParam({"lr": 0.1}, {})


def test_disabled_level_writes_nothing():
    logger, stream = _string_logger()
    logger.set_level(DISABLED)
    logger.record("x", 1)
    logger.dump()
    assert stream.getvalue() == ""
    logger.set_level(INFO)
    logger.dump()
    assert "| x | 1 |" in stream.getvalue()


def test_log_levels():
    logger, stream = _string_logger()
    logger.info("hello", 1)
    logger.set_level(WARN)
    logger.info("hidden")
    logger.warn("shown")
    assert stream.getvalue() == "hello 1\nshown\n"


def _read_event_tags(folder: str) -> set[str]:
    """Parse the TFRecord event files in ``folder`` and return the summary tags written."""
    from tensorboardX.proto import event_pb2

    tags = set()
    for name in os.listdir(folder):
        if not name.startswith("events.out.tfevents"):
            continue
        with open(os.path.join(folder, name), "rb") as file:
            data = file.read()
        offset = 0
        while offset < len(data):
            (length,) = struct.unpack("<Q", data[offset : offset + 8])
            event = event_pb2.Event()
            event.ParseFromString(data[offset + 12 : offset + 12 + length])
            tags.update(value.tag for value in event.summary.value)
            offset += 12 + length + 4
    return tags


def test_tensorboard_writes_event_file(tmp_path):
    pytest.importorskip("tensorboardX")
    folder = str(tmp_path / "tb")
    logger = configure(folder, ["tensorboard"])
    logger.record("train/loss", jnp.asarray(0.5))
    logger.record("train/actions", np.linspace(-1, 1, 10))
    logger.record("info/text", "hello")
    logger.record("time/total_timesteps", 100, exclude="tensorboard")
    logger.record("hparams", HParam({"lr": 1e-3, "algo": "SAC"}, {"train/loss": 0.0}))
    logger.dump(step=100)
    logger.close()
    tags = _read_event_tags(folder)
    assert {"train/loss", "train/actions"} <= tags
    assert any(tag.startswith("info/text") for tag in tags)
    assert "time/total_timesteps" not in tags


def test_tensorboard_missing_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    with pytest.raises(ImportError, match=r"pip install sbx_fast\[tensorboard\]"):
        make_output_format("tensorboard", str(tmp_path))


def test_make_output_format_files(tmp_path):
    for _format, filename in (("log", "log.txt"), ("json", "progress.json"), ("csv", "progress.csv")):
        writer = make_output_format(_format, str(tmp_path), log_suffix="_0")
        writer.close()
        assert os.path.exists(tmp_path / filename.replace(".", "_0."))
    with pytest.raises(ValueError, match="Unknown format"):
        make_output_format("xml", str(tmp_path))


def test_configure_defaults_and_env_vars(tmp_path, monkeypatch, capsys):
    folder = str(tmp_path / "explicit")
    logger = configure(folder)
    assert logger.get_dir() == folder
    assert [type(f).__name__ for f in logger.output_formats] == ["HumanOutputFormat", "HumanOutputFormat", "CSVOutputFormat"]
    assert f"Logging to {folder}" in capsys.readouterr().out
    logger.record("x", 1)
    logger.dump()
    logger.close()
    assert os.path.exists(os.path.join(folder, "log.txt")) and os.path.exists(os.path.join(folder, "progress.csv"))

    env_folder = str(tmp_path / "from_env")
    monkeypatch.setenv("SB3_LOGDIR", env_folder)
    monkeypatch.setenv("SB3_LOG_FORMAT", "json,csv")
    logger = configure()
    assert logger.get_dir() == env_folder
    assert [type(f).__name__ for f in logger.output_formats] == ["JSONOutputFormat", "CSVOutputFormat"]
    logger.close()

    monkeypatch.delenv("SB3_LOGDIR")
    logger = configure(format_strings=[])
    assert os.path.basename(logger.get_dir()).startswith("SB3-")
    assert logger.output_formats == []
