"""sbx_fast.deploy.control_loop: deadlines, jitter, overruns (on a simulated clock, exactly) and the elastic
quadruped driven in real time at 60 Hz by a numpy policy of the thesis' size ([256, 256], 42 -> 8)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from sbx_fast.deploy import NumpyPolicy
from sbx_fast.deploy.control_loop import ControlLoop, GymRobot
from sbx_fast.deploy.policy_file import FORMAT, VERSION


class FakeClock:
    """Simulated time: ``sleep`` advances it, and each reading costs ``tick`` seconds (so that spinning ends)."""

    def __init__(self, tick: float = 1e-7) -> None:
        self.t, self.tick = 100.0, tick

    def __call__(self) -> float:
        self.t += self.tick
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def _loop(clock: FakeClock, work: dict[int, float], **kwargs) -> tuple[ControlLoop, list]:
    """A loop whose policy takes ``work[k]`` seconds at its k-th call (0 otherwise)."""
    actions: list = []
    calls = iter(range(10**6))

    def policy(obs):
        clock.t += work.get(next(calls), 0.0)
        return obs * 2

    loop = ControlLoop(policy, lambda: np.ones(2), actions.append, rate_hz=50.0, clock=clock, sleep=clock.sleep, **kwargs)
    return loop, actions


def test_ticks_on_their_deadlines():
    clock = FakeClock()
    loop, actions = _loop(clock, {})
    report = loop.run(duration_s=1.0)
    assert report.ticks == 50 and len(actions) == 50 and report.overruns == 0
    np.testing.assert_allclose(report.deadline, np.arange(50) * 0.02, atol=1e-12)
    assert max(report.jitter) < 1e-6
    assert report.summary()["achieved_hz"] == pytest.approx(50.0)


@pytest.mark.parametrize("mode", ["skip", "catch_up"])
def test_an_overrun_is_counted_and_skipped_or_caught_up(mode):
    clock = FakeClock()
    loop, _ = _loop(clock, {3: 0.05}, on_overrun=mode)  # tick 3 takes 2.5 periods
    report = loop.run(max_ticks=10)
    assert report.ticks == 10
    if mode == "skip":  # deadlines 4 and 5 passed during the overrun: the next tick is on deadline 6
        assert report.overruns == 1 and report.skipped == 2
        assert report.deadline[4] == pytest.approx(6 * 0.02)
        assert report.jitter[4] < 1e-6
    else:  # the late ticks run at once (tick 4 still ends after deadline 5: an overrun too), then back on time
        assert report.overruns == 2 and report.skipped == 0
        assert report.deadline[4] == pytest.approx(4 * 0.02)
        np.testing.assert_allclose(report.jitter[4:6], [0.03, 0.01], atol=1e-5)
        assert max(report.jitter[6:]) < 1e-6
    np.testing.assert_allclose(report.policy[3], 0.05, atol=1e-5)


def test_action_latency_in_control_steps():
    clock = FakeClock()
    loop, _ = _loop(clock, dict.fromkeys(range(20), 0.004))  # 4 ms of policy work a tick, at 50 Hz (20 ms)
    report = loop.run(max_ticks=20)
    assert report.action_latency_steps() == 0  # 0.2 periods
    assert report.action_latency_steps(actuation_delay_s=0.02) == 1  # 1.2 periods
    assert report.action_latency_steps(actuation_delay_s=0.03) == 2  # 1.7 periods


def test_stop_and_errors():
    clock = FakeClock()
    loop, actions = _loop(clock, {})
    assert loop.run(stop=lambda: len(actions) >= 7).ticks == 7
    with pytest.raises(ValueError, match="an end"):
        loop.run()
    with pytest.raises(ValueError, match="rate_hz"):
        ControlLoop(abs, list, print, rate_hz=0)
    with pytest.raises(ValueError, match="on_overrun"):
        ControlLoop(abs, list, print, on_overrun="panic")


def _mlp_policy(obs_dim: int, action_dim: int, hidden: int = 256) -> NumpyPolicy:
    """A random [hidden, hidden] tanh-squashed MLP in the exported format (what model.export writes for SAC)."""
    rng = np.random.default_rng(0)
    sizes = [obs_dim, hidden, hidden]
    arrays, layers = {}, []
    for i in range(2):
        arrays[f"w{i}"] = rng.normal(0, 1 / np.sqrt(sizes[i]), (sizes[i], sizes[i + 1])).astype(np.float32)
        arrays[f"b{i}"] = np.zeros(sizes[i + 1], np.float32)
        layers += [{"op": "dense", "weight": f"w{i}", "bias": f"b{i}"}, {"op": "activation", "fn": "relu"}]
    arrays["wm"] = rng.normal(0, 1 / np.sqrt(hidden), (hidden, action_dim)).astype(np.float32)
    arrays["bm"] = np.zeros(action_dim, np.float32)
    arrays["low"], arrays["high"] = -np.ones(action_dim, np.float32), np.ones(action_dim, np.float32)
    spec = {
        "format": FORMAT,
        "version": VERSION,
        "algorithm": "SAC",
        "deterministic": True,
        "observation": [{"key": None, "space": "box", "shape": [obs_dim], "normalize": None, "scale": None}],
        "layers": layers,
        "head": {"kind": "squashed_gaussian", "mean": {"weight": "wm", "bias": "bm"}, "clip_mean": None},
        "action": {"space": "box", "shape": [action_dim], "low": "low", "high": "high", "rescale": True, "clip": True},
        "noise": None,
    }
    return NumpyPolicy(spec, arrays)


def test_quadruped_at_60_hz_in_real_time(caplog):
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("mujoco")
    env = gym.make("sbx_fast/ElasticQuadruped-v0", action_latency=1)
    robot = GymRobot(env, seed=0)
    policy = _mlp_policy(42, 8)
    loop = ControlLoop(policy, robot.read_observation, robot.write_action, rate_hz=60.0, log_every_s=0.5)
    with caplog.at_level(logging.INFO, logger="sbx_fast.deploy.control_loop"):
        report = loop.run(duration_s=2.0)
    # every deadline of the 2 s is either run or skipped after an overrun; the env stepped once per tick
    assert report.ticks + report.skipped == 120
    assert robot.steps == report.ticks >= 30
    assert report.wall_s == pytest.approx(2.0, abs=0.2)
    # bounds that hold on a loaded machine too (idle: jitter ~10-100 us, policy ~20 us; see bench/latency.py)
    summary = report.summary()
    assert summary["policy_p50_us"] < 5000 and summary["jitter_p50_us"] < 1e6 / 60
    assert sum("60 Hz:" in r.getMessage() for r in caplog.records) >= 2
    assert "| jitter |" in report.table()
