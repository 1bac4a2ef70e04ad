"""bench/locomotion.py: the robustness wrappers (sensor faults on observation entry 0, random pushes), the episode
metrics, and the task-space action space of the RL-from-scratch arm."""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

pytest.importorskip("mujoco")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_locomotion", os.path.join(ROOT, "bench", "locomotion.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sensor_faults_touch_only_the_first_entry(bench):
    env = bench.make_env("trot")
    clean, _ = env.reset(seed=3)
    for failure, expected in ((0.0, 0.0), (5.0, 5.0)):
        faulty, _ = bench.FirstEntryPerturbation(env, failure=failure).reset(seed=3)
        assert faulty[0] == expected
        np.testing.assert_array_equal(faulty[1:], clean[1:])
    noisy, _ = bench.FirstEntryPerturbation(env, noise_std=1.0, seed=0).reset(seed=3)
    assert noisy[0] != clean[0]
    np.testing.assert_array_equal(noisy[1:], clean[1:])


def test_open_loop_oscillators_ignore_sensor_faults_but_not_pushes(bench):
    env = bench.make_env("trot", episode_seconds=1.0)
    policy = bench.oscillator_policy(env)
    clean = bench.run_episodes(env, policy, 1, seed=5)
    failed = bench.run_episodes(bench.FirstEntryPerturbation(env, failure=5.0), policy, 1, seed=5)
    assert failed == clean  # open loop: the observation is never read
    pushed = bench.RandomPush(env, force=5.0, p=1.0, seed=0)
    assert bench.run_episodes(pushed, policy, 1, seed=5)["speed"] != clean["speed"]
    assert not env.unwrapped.data.xfrc_applied.any()  # the push lasts one control step
    assert clean["speed"] > 0.05 and clean["fell"] == 0.0 and clean["R"] > 1.0 and clean["continuity"] > 0


def test_rl_from_scratch_acts_in_task_space(bench):
    env = bench.rl_env(bench.make_env("trot"), "rl_scratch")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (50,) and env.action_space.shape == (8,)
    base = env.base_action.copy()
    for _ in range(3):  # a zero action holds the feet at their nominal point: the same motor targets every step
        _, _, _, _, info = env.step(np.zeros(8))
        np.testing.assert_allclose(info["env_action"], base, atol=1e-12)
    _, _, _, _, info = env.step(np.ones(8))
    assert np.abs(info["env_action"] - base).max() > 0.05
