"""save_util.open_path and common.results_plotter: SB3's contracts (issue 30)."""

from __future__ import annotations

import io
import pathlib

import numpy as np
import pytest

from sbx_fast.common.monitor import Monitor, load_results
from sbx_fast.common.results_plotter import X_EPISODES, X_TIMESTEPS, X_WALLTIME, rolling_window, ts2xy, window_func
from sbx_fast.common.save_util import load_from_pkl, open_path, save_to_pkl


@pytest.mark.parametrize("as_path", [str, pathlib.Path])
def test_open_path_suffix_folders_and_streams(tmp_path: pathlib.Path, as_path) -> None:
    with open_path(as_path(tmp_path / "a"), "w", suffix="pkl") as f:
        save_to_pkl(f, "foo")
    assert (tmp_path / "a.pkl").is_file()
    assert load_from_pkl(open_path(as_path(tmp_path / "a"), "r", suffix="pkl")) == "foo"
    with open_path(as_path(tmp_path / "b.custom"), "w", suffix="pkl"):  # has a suffix: kept
        pass
    assert (tmp_path / "b.custom").is_file()
    with pytest.warns(UserWarning, match="does not exist. Will create it"):
        open_path(as_path(tmp_path / "new" / "deep" / "c"), "w").close()
    assert (tmp_path / "new" / "deep" / "c").is_file()
    (tmp_path / "folder").mkdir()
    with pytest.warns(UserWarning, match="is a folder"):
        open_path(as_path(tmp_path / "folder"), "w").close()
    assert (tmp_path / "folder_2").is_file()
    with pytest.raises(FileNotFoundError):
        open_path(as_path(tmp_path / "missing"), "r", suffix="pkl")
    with pytest.raises(ValueError, match="'w' or 'r'"):
        open_path(as_path(tmp_path / "a.pkl"), "x")


def test_open_path_checks_streams() -> None:
    buffer = io.BytesIO()
    assert open_path(buffer, "write") is buffer
    buffer.close()
    with pytest.raises(ValueError, match="closed"):
        open_path(buffer, "r")
    with pytest.raises(TypeError, match="invalid type"):
        open_path(42, "r")  # type: ignore[arg-type]


def test_ts2xy_and_windows(tmp_path: pathlib.Path) -> None:
    x = np.arange(6.0)
    np.testing.assert_array_equal(rolling_window(x, 3), [[0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, 5]])
    xs, ys = window_func(x, x * 10, 3, np.mean)
    np.testing.assert_array_equal(xs, [2, 3, 4, 5])
    np.testing.assert_allclose(ys, [10, 20, 30, 40])
    data = {"r": np.array([1.0, 2.0, 3.0]), "l": np.array([5, 7, 9]), "t": np.array([36.0, 72.0, 3600.0])}
    np.testing.assert_array_equal(ts2xy(data, X_TIMESTEPS)[0], [5, 12, 21])
    np.testing.assert_array_equal(ts2xy(data, X_EPISODES)[0], [0, 1, 2])
    np.testing.assert_allclose(ts2xy(data, X_WALLTIME)[0], [0.01, 0.02, 1.0])
    with pytest.raises(NotImplementedError, match="Unsupported"):
        ts2xy(data, "steps")


def test_plot_results_from_monitor_files(tmp_path: pathlib.Path) -> None:
    pytest.importorskip("matplotlib")
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    from sbx_fast.common.results_plotter import plot_results

    env = Monitor(gym.make("CartPole-v1"), str(tmp_path / "run"))
    env.reset(seed=0)
    for _ in range(60):
        if any(env.step(env.action_space.sample())[2:4]):
            env.reset()
    env.close()
    episodes = len(ts2xy(load_results(str(tmp_path)), X_EPISODES)[0])
    assert episodes >= 2
    plot_results([str(tmp_path)], 10_000, X_TIMESTEPS, "CartPole")
