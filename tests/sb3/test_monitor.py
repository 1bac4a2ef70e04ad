from ._sb3_support import absent, optional_module  # noqa: F401 (added by vendor.py)
import json
import os
import uuid
import warnings

import gymnasium as gym
import pandas
import pytest

from sbx_fast.common.monitor import LoadMonitorResultsError, Monitor, get_monitor_files, load_results

DEMO_MONITOR = """#{"t_start": 1771532779.9940808, "env_id": "Pendulum-v1"}
r,l,t
-1463.466035,200,1.622209"""

EMPTY_MONITOR = """#{"t_start": 1771532779.9920808, "env_id": "Pendulum-v1"}
r,l,t"""


def test_monitor(tmp_path):
    """
    Test the monitor wrapper
    """
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    monitor_file = os.path.join(str(tmp_path), f"stable_baselines-test-{uuid.uuid4()}.monitor.csv")
    monitor_env = Monitor(env, monitor_file)
    monitor_env.reset()
    total_steps = 1000
    ep_rewards = []
    ep_lengths = []
    ep_len, ep_reward = 0, 0
    for _ in range(total_steps):
        _, reward, terminated, truncated, _ = monitor_env.step(monitor_env.action_space.sample())
        ep_len += 1
        ep_reward += reward
        if terminated or truncated:
            ep_rewards.append(ep_reward)
            ep_lengths.append(ep_len)
            monitor_env.reset()
            ep_len, ep_reward = 0, 0

    monitor_env.close()
    assert monitor_env.get_total_steps() == total_steps
    assert sum(ep_lengths) == sum(monitor_env.get_episode_lengths())
    assert sum(monitor_env.get_episode_rewards()) == sum(ep_rewards)
    _ = monitor_env.get_episode_times()

    with open(monitor_file) as file_handler:
        first_line = file_handler.readline()
        assert first_line.startswith("#")
        metadata = json.loads(first_line[1:])
        assert metadata["env_id"] == "CartPole-v1"
        assert set(metadata.keys()) == {"env_id", "t_start"}, "Incorrect keys in monitor metadata"

        last_logline = pandas.read_csv(file_handler, index_col=None)
        assert set(last_logline.keys()) == {"l", "t", "r"}, "Incorrect keys in monitor logline"
    os.remove(monitor_file)

    # Check missing filename directories are created
    monitor_dir = os.path.join(str(tmp_path), "missing-dir")
    monitor_file = os.path.join(monitor_dir, f"stable_baselines-test-{uuid.uuid4()}.monitor.csv")
    assert os.path.exists(monitor_dir) is False
    _ = Monitor(env, monitor_file)
    assert os.path.exists(monitor_dir) is True
    os.remove(monitor_file)
    os.rmdir(monitor_dir)


def test_monitor_load_results(tmp_path):
    """
    test load_results on log files produced by the monitor wrapper
    """
    original_tmp_path = tmp_path
    tmp_path = str(tmp_path)
    env1 = gym.make("CartPole-v1")
    env1.reset(seed=0)
    with pytest.raises(LoadMonitorResultsError):
        load_results(tmp_path)

    monitor_file1 = os.path.join(tmp_path, f"stable_baselines-test-{uuid.uuid4()}.monitor.csv")
    monitor_env1 = Monitor(env1, monitor_file1)

    monitor_files = get_monitor_files(tmp_path)
    assert len(monitor_files) == 1
    assert monitor_file1 in monitor_files

    monitor_env1.reset()
    episode_count1 = 0
    for _ in range(1000):
        _, _, terminated, truncated, _ = monitor_env1.step(monitor_env1.action_space.sample())
        if terminated or truncated:
            episode_count1 += 1
            monitor_env1.reset()

    results_size1 = len(load_results(tmp_path).index)
    assert results_size1 == episode_count1

    env2 = gym.make("CartPole-v1")
    env2.reset(seed=0)
    monitor_file2 = os.path.join(tmp_path, f"stable_baselines-test-{uuid.uuid4()}.monitor.csv")
    monitor_env2 = Monitor(env2, monitor_file2)
    monitor_files = get_monitor_files(tmp_path)
    assert len(monitor_files) == 2
    assert monitor_file1 in monitor_files
    assert monitor_file2 in monitor_files

    episode_count2 = 0
    for _ in range(2):
        # Test appending to existing file
        monitor_env2 = Monitor(env2, monitor_file2, override_existing=False)
        monitor_env2.reset()
        for _ in range(1000):
            _, _, terminated, truncated, _ = monitor_env2.step(monitor_env2.action_space.sample())
            if terminated or truncated:
                episode_count2 += 1
                monitor_env2.reset()

    results_size2 = len(load_results(tmp_path).index)

    assert results_size2 == (results_size1 + episode_count2)

    empty_monitor = original_tmp_path / "demo" / "empty_monitor.csv"
    empty_monitor.parent.mkdir()

    empty_monitor.write_text(EMPTY_MONITOR)
    empty_df = load_results(empty_monitor.parent)
    assert empty_df.empty
    assert list(empty_df.columns) == ["index", "r", "l", "t"]

    # Have non empty and empty dataframe
    (empty_monitor.parent / "0.monitor.csv").write_text(DEMO_MONITOR)

    # See GH#2213, check that no warnings are emitted
    # when loading mixed empty/non-empty logs
    with warnings.catch_warnings(record=True) as record:
        df = load_results(empty_monitor.parent)

    assert len(record) == 0
    assert list(df.columns) == ["index", "r", "l", "t"]
    assert len(df) == 1

    os.remove(monitor_file1)
    os.remove(monitor_file2)


def test_monitor_error_cases():
    """
    Test error cases in Monitor wrapper
    """
    env = gym.make("CartPole-v1")
    env.reset(seed=0)

    with pytest.raises(RuntimeError, match="Tried to reset an environment before done"):
        monitor_env = Monitor(env, allow_early_resets=False)
        monitor_env.reset()
        monitor_env.step(monitor_env.action_space.sample())
        monitor_env.reset()

    env2 = gym.make("CartPole-v1")
    env2.reset(seed=0)
    with pytest.raises(ValueError, match="Expected you to pass keyword argument test_key into reset"):
        monitor_env2 = Monitor(env2, reset_keywords=("test_key",))
        monitor_env2.reset()

    # Note: cannot use test_key because CartPole doesn't accept this keyword
    monitor_env2 = Monitor(env2, reset_keywords=("options",))
    monitor_env2.reset(options={"ok": 1})

    env3 = gym.make("CartPole-v1")
    env3.reset(seed=0)
    with pytest.raises(RuntimeError, match="Tried to step environment that needs reset"):
        monitor_env3 = Monitor(env3)
        monitor_env3.step(monitor_env3.action_space.sample())
