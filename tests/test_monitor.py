"""Monitor: episode statistics in infos and SB3's monitor.csv format."""

import json
import os

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.monitor import LoadMonitorResultsError, Monitor, ResultsWriter, get_monitor_files, load_results


class ScriptedEnv(gym.Env):
    """Reward t at step t; the episode ends after ``ep_length`` steps; info carries ``"is_success"``."""

    def __init__(self, ep_length: int = 3):
        self.ep_length = ep_length
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        done = self.t >= self.ep_length
        return np.zeros(1, np.float32), float(self.t), done, False, {"is_success": self.t % 2 == 1}


def _run_episodes(env: gym.Env, n_episodes: int) -> list[dict]:
    episode_infos = []
    for _ in range(n_episodes):
        env.reset()
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(0)
            done = terminated or truncated
        episode_infos.append(info["episode"])
    return episode_infos


def test_monitor_infos_and_getters():
    env = Monitor(ScriptedEnv(ep_length=3))
    episodes = _run_episodes(env, 2)
    assert [episode["r"] for episode in episodes] == [6.0, 6.0]
    assert [episode["l"] for episode in episodes] == [3, 3]
    assert set(episodes[0]) == {"r", "l", "t"} and episodes[1]["t"] >= episodes[0]["t"] >= 0
    assert env.get_episode_rewards() == [6.0, 6.0]
    assert env.get_episode_lengths() == [3, 3]
    assert len(env.get_episode_times()) == 2
    assert env.get_total_steps() == 6


def test_monitor_csv_format(tmp_path):
    env = Monitor(gym.make("CartPole-v1"), filename=str(tmp_path / "run"), info_keywords=("is_success",))
    env.close()
    env = Monitor(ScriptedEnv(ep_length=2), filename=str(tmp_path / "run"), info_keywords=("is_success",))
    _run_episodes(env, 3)
    env.close()
    path = tmp_path / "run.monitor.csv"
    lines = path.read_text().splitlines()
    header = json.loads(lines[0][1:])
    assert lines[0][0] == "#" and set(header) == {"t_start", "env_id"}
    assert header["env_id"] == "None"
    assert lines[1] == "r,l,t,is_success"
    assert len(lines) == 2 + 3
    reward, length, _, success = lines[2].split(",")
    assert (float(reward), int(length), success) == (3.0, 2, "False")

    env = Monitor(gym.make("CartPole-v1"), filename=str(tmp_path))
    env.close()
    assert json.loads((tmp_path / "monitor.csv").read_text().splitlines()[0][1:])["env_id"] == "CartPole-v1"


def test_monitor_append_and_load_results(tmp_path):
    for _ in range(2):
        env = Monitor(ScriptedEnv(ep_length=2), filename=str(tmp_path / "0"), override_existing=False)
        _run_episodes(env, 2)
        env.close()
    env = Monitor(ScriptedEnv(ep_length=4), filename=str(tmp_path / "1"))
    _run_episodes(env, 1)
    env.close()
    assert sorted(os.path.basename(f) for f in get_monitor_files(str(tmp_path))) == ["0.monitor.csv", "1.monitor.csv"]
    lines = (tmp_path / "0.monitor.csv").read_text().splitlines()
    # Appending writes no second header
    assert len(lines) == 2 + 4 and lines[1] == "r,l,t"

    results = load_results(str(tmp_path))
    rewards = np.asarray(results["r"])
    assert sorted(rewards.tolist()) == [3.0] * 4 + [10.0]
    assert sorted(np.asarray(results["l"]).tolist()) == [2, 2, 2, 2, 4]
    times = np.asarray(results["t"])
    assert np.all(np.diff(times) >= 0) and times.min() >= 0
    with pytest.raises(LoadMonitorResultsError):
        load_results(str(tmp_path / "empty"))


def test_monitor_reset_rules():
    env = Monitor(ScriptedEnv(ep_length=3), allow_early_resets=False)
    with pytest.raises(RuntimeError, match="needs reset"):
        env.step(0)
    env.reset()
    env.step(0)
    with pytest.raises(RuntimeError, match="before done"):
        env.reset()

    env = Monitor(ScriptedEnv(), reset_keywords=("level",))
    with pytest.raises(ValueError, match="level"):
        env.reset()


def test_results_writer_file_names(tmp_path):
    writer = ResultsWriter(str(tmp_path / "a" / "b"), header={"t_start": 0.0, "env_id": "X"}, extra_keys=("k",))
    writer.write_row({"r": 1.5, "l": 2, "t": 0.1, "k": "v"})
    writer.close()
    lines = (tmp_path / "a" / "b.monitor.csv").read_text().splitlines()
    assert lines == ['#{"t_start": 0.0, "env_id": "X"}', "r,l,t,k", "1.5,2,0.1,v"]
