"""Who runs a trial of a rating run: one interface, two runners.

A ``TrialRunner`` is told to ``start`` a trial with a parameter vector and to ``stop`` it when the person
clicks a rating:

- ``SimulatedRunner`` runs the trial's episode on a gymnasium env (``sbx_fast/ElasticQuadruped-v0``) at once,
  renders it offscreen (MuJoCo's ``Renderer``: ``MUJOCO_GL=osmesa`` or ``egl`` on a machine without a display)
  and writes a video the page plays in a loop until the click;
- ``RobotRunner`` runs the oscillators on a robot in ``sbx_fast.deploy.control_loop.ControlLoop``'s
  fixed-rate loop, in a thread, from ``start`` until the click (or ``max_trial_seconds``); the person watches
  the robot. A robot is any object with ``read_observation()`` and ``write_action(action)`` (optionally
  ``start_trial()``, ``end_trial()`` and ``measured()``); ``SimRobot`` is the simulated one.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sbx_fast.deploy.control_loop import ControlLoop, GymRobot
from sbx_fast.feedback.video import OffscreenCamera, write_video
from sbx_fast.optimize.objective import objective_of
from sbx_fast.oscillators.base import Oscillator
from sbx_fast.oscillators.policy import OscillatorPolicy

__all__ = ["TrialMedia", "TrialRunner", "SimulatedRunner", "RobotRunner", "SimRobot"]


@dataclass
class TrialMedia:
    """
    What the page shows of a trial, and what it must not show.

    :param video: path of the trial's video (None: there is none, watch the robot)
    :param message: a line for the page (what to watch)
    :param truth: what was measured that the rater must not see (a simulated trial's forward speed, ...)
    """

    video: str | None = None
    message: str = ""
    truth: dict[str, Any] = field(default_factory=dict)


class TrialRunner:
    """Base of the runners: ``start`` a trial, ``stop`` it at the rating, ``close`` at the end."""

    #: a line for the page: where the trials run
    description = ""

    def start(self, params: np.ndarray, number: int) -> TrialMedia:
        """
        Start trial ``number`` with the oscillator's parameter vector ``params``.

        :param params: the parameters
        :param number: the trial's number (seeds, file names)
        """
        raise NotImplementedError

    def stop(self) -> dict[str, Any]:
        """End the trial on show (the person rated it): what was measured during it (JSON-ready numbers)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the env, the renderer or the robot."""


class SimulatedRunner(TrialRunner):
    """
    Each trial is one episode of a gymnasium env, shown as a video.

    :param env: a gymnasium env (its episode length is a trial's; for the quadruped,
        ``gym.make("sbx_fast/ElasticQuadruped-v0", episode_seconds=3.0)``)
    :param oscillator: the oscillator (default: ``OscillatorPolicy.for_env(env)``'s, the task-space trot)
    :param video_dir: folder for the videos (``trial_00007.mp4``); None: no video is made (a synthetic rater)
    :param width: video width (pixels)
    :param height: video height (pixels)
    :param fps: video frame rate (frames are taken every ``round(control rate / fps)`` steps)
    :param video_format: ``"mp4"`` (H.264) or ``"webm"`` (VP8, slower to encode)
    :param seed: trial ``i``'s episode is reset with seed ``seed * 100_000 + i``
    """

    def __init__(
        self,
        env: Any,
        oscillator: Oscillator | None = None,
        video_dir: str | None = None,
        width: int = 320,
        height: int = 240,
        fps: float = 20.0,
        video_format: str = "mp4",
        seed: int = 0,
    ) -> None:
        if video_format not in ("mp4", "webm"):
            raise ValueError(f"video_format must be 'mp4' or 'webm', got {video_format!r}")
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.env = env
        self.unwrapped = getattr(env, "unwrapped", env)
        policy = OscillatorPolicy.for_env(env)
        if oscillator is not None:
            policy = OscillatorPolicy(oscillator, oscillator.defaults, policy.dt)
        self.policy, self.oscillator = policy, policy.oscillator
        self.objective = objective_of(getattr(self.unwrapped, "task", None))
        self.video_dir, self.video_format, self.seed = video_dir, video_format, int(seed)
        self.frame_every = max(1, int(round(1.0 / (policy.dt * fps))))
        self.fps = 1.0 / (policy.dt * self.frame_every)
        self.camera: OffscreenCamera | None = None
        if video_dir is not None:
            os.makedirs(video_dir, exist_ok=True)
            self.camera = OffscreenCamera(self.unwrapped, width, height)
        spec = getattr(env, "spec", None)
        self.description = f"simulated {spec.id if spec is not None else type(self.unwrapped).__name__}"
        self._truth: dict[str, Any] = {}

    def start(self, params: np.ndarray, number: int) -> TrialMedia:
        self.policy.params = self.oscillator.check_params(params)
        frames, truth = self._episode(self.seed * 100_000 + int(number))
        self._truth = truth
        video = None
        if self.camera is not None:
            video = os.path.join(self.video_dir, f"trial_{int(number):05d}.{self.video_format}")
            write_video(frames, video, self.fps, self.video_format)
        message = "does it walk forward? (the floor's lines are 10 cm apart, the red one is the start)"
        return TrialMedia(video, message if video else "", truth)

    def _episode(self, seed: int) -> tuple[list[np.ndarray], dict[str, Any]]:
        env, policy = self.env, self.policy
        obs, info = env.reset(seed=seed)
        policy.reset()
        x0 = float(info.get("x_position", 0.0))
        frames = []
        if self.camera is not None:
            self.camera.mark_start()
            frames.append(self.camera.render())
        total, steps, terminated, truncated = 0.0, 0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(np.asarray(policy(obs)))
            total += float(reward)
            steps += 1
            if self.camera is not None and steps % self.frame_every == 0:
                frames.append(self.camera.render())
        truth = {
            "speed": float(self.objective(total)),
            "fell": bool(terminated),
            "steps": steps,
            "distance": float(info.get("x_position", 0.0)) - x0,
        }
        return frames, truth

    def stop(self) -> dict[str, Any]:
        return dict(self._truth)

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
        self.env.close()


class SimRobot(GymRobot):
    """
    A gymnasium env as a robot for ``RobotRunner``: each trial starts from a fresh episode, and ``measured``
    gives the forward speed since (what a tracking system would measure on a real robot).

    :param env: the gymnasium env (``gym.make("sbx_fast/ElasticQuadruped-v0", episode_seconds=60.0)``)
    :param seed: seed of the first reset
    """

    def __init__(self, env: Any, seed: int | None = None) -> None:
        super().__init__(env, seed)
        self._x0 = self._x = 0.0
        self._trial_steps = 0
        self._fell = False
        self._lock = threading.Lock()

    def start_trial(self) -> None:
        """A fresh episode."""
        with self._lock:
            self.observation, info = self.env.reset()
            self._x0 = self._x = float(info.get("x_position", 0.0))
            self._trial_steps, self._fell = 0, False

    def write_action(self, action: Any) -> None:
        with self._lock:
            self.observation, _, terminated, truncated, info = self.env.step(action)
            self._x = float(info.get("x_position", self._x))
            self._trial_steps += 1
            self._fell = self._fell or bool(terminated)
            if terminated or truncated:
                self.observation, info = self.env.reset()
                self._x0 -= self._x - float(info.get("x_position", 0.0))
                self._x = float(info.get("x_position", 0.0))

    def measured(self) -> dict[str, Any]:
        """The trial's forward speed (m/s, from the distance covered), steps and whether it fell."""
        unwrapped = self.env.unwrapped
        config = getattr(getattr(unwrapped, "task", None), "config", None)
        dt = float(getattr(config, "control_dt", None) or getattr(unwrapped, "dt", 1.0 / 60.0))
        seconds = self._trial_steps * dt
        return {
            "speed": (self._x - self._x0) / seconds if seconds > 0 else 0.0,
            "fell": self._fell,
            "steps": self._trial_steps,
        }


class RobotRunner(TrialRunner):
    """
    Each trial runs the oscillators on a robot at a fixed rate until the rating.

    :param robot: has ``read_observation()`` and ``write_action(action)``; optionally ``start_trial()``
        (called before the loop: e.g. stand up), ``end_trial()`` (after it: e.g. go to the rest pose) and
        ``measured()`` (a dict of numbers kept with the trial)
    :param oscillator: the oscillator (its actions must fit the robot's)
    :param rate_hz: the control loop's rate (the oscillators' ``dt`` is ``1 / rate_hz``)
    :param max_trial_seconds: a trial nobody rates stops after this long (the robot stays safe)
    """

    def __init__(self, robot: Any, oscillator: Oscillator, rate_hz: float = 60.0, max_trial_seconds: float = 30.0) -> None:
        for name in ("read_observation", "write_action"):
            if not callable(getattr(robot, name, None)):
                raise TypeError(f"a robot needs a {name}() method; {type(robot).__name__} has none")
        if not max_trial_seconds > 0:
            raise ValueError(f"max_trial_seconds must be positive, got {max_trial_seconds}")
        self.robot, self.oscillator = robot, oscillator
        self.rate_hz, self.max_trial_seconds = float(rate_hz), float(max_trial_seconds)
        self.policy = OscillatorPolicy(oscillator, oscillator.defaults, 1.0 / self.rate_hz)
        self.loop = ControlLoop(self.policy, robot.read_observation, robot.write_action, self.rate_hz, log_every_s=0)
        self.description = f"robot {type(robot).__name__} at {self.rate_hz:g} Hz"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._report: Any = None
        self._error: BaseException | None = None

    def start(self, params: np.ndarray, number: int) -> TrialMedia:
        if self._thread is not None:
            raise RuntimeError("a trial is already running on the robot: stop() it first")
        self.policy.params = self.oscillator.check_params(params)
        self.policy.reset()
        if hasattr(self.robot, "start_trial"):
            self.robot.start_trial()
        self._stop.clear()
        self._report, self._error = None, None
        self._thread = threading.Thread(target=self._run, name=f"feedback-trial-{number}", daemon=True)
        self._thread.start()
        return TrialMedia(None, f"trial {number} is running on the robot: rate it when you have seen enough")

    def _run(self) -> None:
        try:
            self._report = self.loop.run(duration_s=self.max_trial_seconds, stop=self._stop.is_set)
        except BaseException as e:  # kept for stop(), which runs in the request's thread
            self._error = e

    @property
    def running(self) -> bool:
        """Whether the trial's loop is still running (False once it stopped or timed out)."""
        return self._thread is not None and self._thread.is_alive()

    def stop(self) -> dict[str, Any]:
        if self._thread is None:
            return {}
        self._stop.set()
        self._thread.join()
        self._thread = None
        if hasattr(self.robot, "end_trial"):
            self.robot.end_trial()
        if self._error is not None:
            raise RuntimeError(f"the robot's control loop failed: {self._error!r}") from self._error
        report = self._report
        measured = {"seconds": float(report.wall_s), "ticks": int(report.ticks), "overruns": int(report.overruns)}
        if hasattr(self.robot, "measured"):
            measured.update(self.robot.measured())
        return measured

    def close(self) -> None:
        self.stop()
