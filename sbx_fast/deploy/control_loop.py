"""Run a policy at a fixed rate (30 or 60 Hz) on a robot, and measure how well the loop keeps its clock.

The pattern: a loop with absolute deadlines ``t0 + k / rate`` (never "sleep one period", which drifts by the
work's duration every tick). At each tick it reads the sensors, calls the policy and sends the action; it sleeps
until shortly before the next deadline and spins the rest (``spin_s``: the OS wakes a sleeping thread late by tens
to hundreds of microseconds). A tick that ends after the next deadline is an **overrun**: by default the missed
ticks are skipped (the loop waits for the next deadline still ahead, so the robot never gets a burst of late
actions); ``on_overrun="catch_up"`` runs them at once instead. Python's garbage collector is paused during the
loop (its pauses are the largest source of jitter after the OS). Every tick's timing is kept::

    from sbx_fast.deploy import NumpyPolicy
    from sbx_fast.deploy.control_loop import ControlLoop

    policy = NumpyPolicy.load("trot.npz")                     # model.export("trot.npz", format="numpy")
    loop = ControlLoop(policy, robot.read_sensors, robot.send_targets, rate_hz=60)
    report = loop.run(duration_s=30)                          # logs a summary line every second
    print(report.table())                                     # jitter, policy latency, busy time, overruns

Per tick: **jitter** is how late the tick started against its deadline; **policy latency** the policy call alone;
**busy** the whole tick (read + policy + write), which must stay well under the period (16.7 ms at 60 Hz).

The simulated counterpart: :class:`GymRobot` gives a gymnasium env (e.g. ``sbx_fast/ElasticQuadruped-v0``) the
same read / write interface, stepping it once per tick, in real time. The action then acts from the env's next
step on; a real robot's extra delay between the command and its effect (bus, servo firmware) is what the envs'
``action_latency`` knob simulates, in whole control steps: train with
``action_latency = report.action_latency_steps(actuation_delay_s)`` (the measured delay from reading the sensors to
the action's effect, in periods, rounded: 0 while it stays a small part of one period), so that the policy learns
the delay it will meet on the robot. In such a loop the policy runs with cold caches (its weights leave the CPU's
caches during the sleep between ticks), so its latency there is higher than a benchmark's back-to-back calls:
the report measures the one that counts.
"""

from __future__ import annotations

import gc
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ControlLoop", "GymRobot", "LoopReport"]

logger = logging.getLogger(__name__)
_OVERRUN_MODES = ("skip", "catch_up")


@dataclass
class LoopReport:
    """Every tick's timing (seconds) and the loop's counts.

    :param rate_hz: the loop's rate.
    :param deadline: each tick's deadline, from the loop's start.
    :param jitter: how late each tick started after its deadline.
    :param read: time to read the observation.
    :param policy: time of the policy call.
    :param write: time to send the action.
    :param overruns: ticks that ended after the next deadline.
    :param skipped: deadlines skipped after overruns (``on_overrun="skip"``).
    :param wall_s: seconds from the first deadline to the end of the last tick.
    """

    rate_hz: float
    deadline: list[float] = field(default_factory=list)
    jitter: list[float] = field(default_factory=list)
    read: list[float] = field(default_factory=list)
    policy: list[float] = field(default_factory=list)
    write: list[float] = field(default_factory=list)
    overruns: int = 0
    skipped: int = 0
    wall_s: float = 0.0

    @property
    def ticks(self) -> int:
        """Number of ticks run."""
        return len(self.jitter)

    @property
    def busy(self) -> np.ndarray:
        """Each tick's whole work (read + policy + write), seconds."""
        return np.asarray(self.read) + np.asarray(self.policy) + np.asarray(self.write)

    def summary(self) -> dict[str, float]:
        """p50 / p99 / max of jitter, policy latency and busy time (microseconds), counts and the achieved rate."""
        out: dict[str, float] = {"rate_hz": self.rate_hz, "ticks": self.ticks, "overruns": self.overruns}
        out["skipped"] = self.skipped
        out["achieved_hz"] = (self.ticks - 1) / (self.deadline[-1] - self.deadline[0]) if self.ticks > 1 else 0.0
        for name, values in (("jitter", self.jitter), ("policy", self.policy), ("busy", self.busy)):
            us = np.asarray(values, np.float64) * 1e6
            for label, q in (("p50", 50), ("p99", 99), ("max", 100)):
                out[f"{name}_{label}_us"] = float(np.percentile(us, q)) if len(us) else math.nan
        return out

    def action_latency_steps(self, actuation_delay_s: float = 0.0) -> int:
        """The envs' ``action_latency`` (whole control steps) that simulates this loop: the median time from reading
        the observation to the action taking effect (the tick's busy time plus the actuator's own delay), in periods.

        :param actuation_delay_s: the robot's delay from receiving a command to acting on it (bus, servo firmware).
        :return: the number of control steps to train with (``gym.make(env_id, action_latency=...)``).
        """
        if not self.ticks:
            raise ValueError("No ticks were run: run() the loop first")
        return int(round((float(np.median(self.busy)) + actuation_delay_s) * self.rate_hz))

    def table(self) -> str:
        """The summary as a markdown table."""
        s = self.summary()
        lines = [
            f"{s['ticks']:.0f} ticks at {self.rate_hz:g} Hz (achieved {s['achieved_hz']:.2f} Hz), "
            f"{self.overruns} overruns, {self.skipped} skipped deadlines",
            "",
            "| us | p50 | p99 | max |",
            "| --- | ---: | ---: | ---: |",
        ]
        for name in ("jitter", "policy", "busy"):
            lines.append(f"| {name} | {s[f'{name}_p50_us']:.1f} | {s[f'{name}_p99_us']:.1f} | {s[f'{name}_max_us']:.1f} |")
        return "\n".join(lines)


class ControlLoop:
    """Call ``policy`` on ``read_observation()`` and pass the action to ``write_action`` at ``rate_hz``.

    :param policy: observation -> action (a :class:`sbx_fast.deploy.NumpyPolicy`, an ``OnnxPolicy``, any callable).
    :param read_observation: returns the current observation (the robot's sensors).
    :param write_action: sends an action (the robot's actuators).
    :param rate_hz: ticks per second (30 or 60 for the thesis' robots).
    :param spin_s: sleep until this long before each deadline, then spin (0: sleep only, less CPU, more jitter).
    :param on_overrun: "skip" (wait for the next deadline ahead) or "catch_up" (run the late ticks at once).
    :param log_every_s: log a summary of the last window this often (0: never); overruns are logged as warnings.
    :param pause_gc: pause Python's garbage collector while the loop runs.
    :param clock: monotonic clock in seconds (tests pass a simulated one).
    :param sleep: sleep function of that clock.
    """

    def __init__(
        self,
        policy: Callable[[Any], Any],
        read_observation: Callable[[], Any],
        write_action: Callable[[Any], Any],
        rate_hz: float = 60.0,
        spin_s: float = 0.0005,
        on_overrun: str = "skip",
        log_every_s: float = 1.0,
        pause_gc: bool = True,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (isinstance(rate_hz, (int, float)) and 0 < rate_hz < 100_000):
            raise ValueError(f"rate_hz must be a positive number of ticks per second (e.g. 30 or 60), got {rate_hz!r}")
        if on_overrun not in _OVERRUN_MODES:
            raise ValueError(f"on_overrun must be one of {_OVERRUN_MODES}, got {on_overrun!r}")
        if spin_s < 0 or log_every_s < 0:
            raise ValueError(f"spin_s and log_every_s must be >= 0, got {spin_s} and {log_every_s}")
        self.policy, self.read_observation, self.write_action = policy, read_observation, write_action
        self.rate_hz, self.period = float(rate_hz), 1.0 / float(rate_hz)
        self.spin_s, self.on_overrun, self.log_every_s, self.pause_gc = spin_s, on_overrun, log_every_s, pause_gc
        self.clock, self.sleep = clock, sleep

    def _wait_until(self, deadline: float) -> float:
        now = self.clock()
        if deadline - now > self.spin_s:
            self.sleep(deadline - now - self.spin_s)
            now = self.clock()
        while now < deadline:
            now = self.clock()
        return now

    def run(
        self, duration_s: float | None = None, max_ticks: int | None = None, stop: Callable[[], bool] | None = None
    ) -> LoopReport:
        """Run until ``duration_s`` seconds, ``max_ticks`` ticks, or ``stop()`` returns True (checked each tick).

        :param duration_s: how long to run (deadlines within it are run).
        :param max_ticks: how many ticks to run.
        :param stop: returns True to stop (e.g. an emergency stop or Ctrl-C flag).
        :return: the timing of every tick.
        """
        if duration_s is None and max_ticks is None and stop is None:
            raise ValueError("Give run() an end: duration_s, max_ticks or stop")
        report = LoopReport(self.rate_hz)
        gc_was_enabled = gc.isenabled()
        if self.pause_gc:
            gc.disable()
        try:
            self._loop(report, duration_s, max_ticks, stop)
        finally:
            if self.pause_gc and gc_was_enabled:
                gc.enable()
        return report

    def _loop(self, report: LoopReport, duration_s: float | None, max_ticks: int | None, stop: Any) -> None:
        t0 = self.clock() + self.period  # the first deadline one period ahead: time to settle
        k, window_start, window_overruns = 0, 0, 0
        last_log = t0
        end = t0
        while True:
            deadline = t0 + k * self.period
            if (duration_s is not None and deadline - t0 >= duration_s) or (
                max_ticks is not None and report.ticks >= max_ticks
            ):
                break
            if stop is not None and stop():
                break
            start = self._wait_until(deadline)
            observation = self.read_observation()
            t_read = self.clock()
            action = self.policy(observation)
            t_policy = self.clock()
            self.write_action(action)
            end = self.clock()
            report.deadline.append(deadline - t0)
            report.jitter.append(start - deadline)
            report.read.append(t_read - start)
            report.policy.append(t_policy - t_read)
            report.write.append(end - t_policy)
            k += 1
            if end > t0 + k * self.period:  # this tick ran into the next one's deadline
                report.overruns += 1
                window_overruns += 1
                if self.on_overrun == "skip":
                    ahead = math.ceil((end - t0) / self.period)
                    report.skipped += ahead - k
                    k = ahead
            if self.log_every_s and end - last_log >= self.log_every_s:
                self._log_window(report, window_start, window_overruns)
                window_start, window_overruns, last_log = report.ticks, 0, end
        report.wall_s = end - t0

    def _log_window(self, report: LoopReport, first: int, overruns: int) -> None:
        jitter = np.asarray(report.jitter[first:]) * 1e6
        policy = np.asarray(report.policy[first:]) * 1e6
        level = logging.WARNING if overruns else logging.INFO
        logger.log(
            level,
            "%g Hz: %d ticks, jitter p50 %.0f us p99 %.0f us, policy p50 %.0f us p99 %.0f us, %d overruns",
            self.rate_hz,
            len(jitter),
            np.percentile(jitter, 50),
            np.percentile(jitter, 99),
            np.percentile(policy, 50),
            np.percentile(policy, 99),
            overruns,
        )


class GymRobot:
    """A gymnasium env behind a robot's read / write interface: the simulated counterpart of a real robot's I/O.

    ``write_action`` steps the env once (resetting it when an episode ends); ``read_observation`` returns the
    observation after the last step.

    :param env: a gymnasium env (``gym.make("sbx_fast/ElasticQuadruped-v0", action_latency=1)``).
    :param seed: seed of the first reset.
    """

    def __init__(self, env: Any, seed: int | None = None) -> None:
        self.env = env
        self.observation, _ = env.reset(seed=seed)
        self.episodes = 0
        self.steps = 0
        self.episode_return = 0.0
        self.returns: list[float] = []

    def read_observation(self) -> Any:
        """The observation the robot's sensors would give now."""
        return self.observation

    def write_action(self, action: Any) -> None:
        """Apply ``action`` for one control step (the env's step).

        :param action: the action.
        """
        self.observation, reward, terminated, truncated, _ = self.env.step(action)
        self.steps += 1
        self.episode_return += float(reward)
        if terminated or truncated:
            self.returns.append(self.episode_return)
            self.episodes += 1
            self.episode_return = 0.0
            self.observation, _ = self.env.reset()
