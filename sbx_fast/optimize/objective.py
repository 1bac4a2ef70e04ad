"""The objective a black-box optimizer maximizes, the thesis's (6.2.4): the mean forward speed of a trot, the
episode reward of a pronk, the episode return of any other env.

Both forms compute it from the episode's return, the sum of the step rewards until the episode ends (a fall
ends it early): for the quadruped's trot the step reward is the step's forward speed, so the mean speed
over the episode's nominal duration is ``return / max_episode_steps`` (a fall stops the progress and
counts the rest of the episode as standing still, so a lunge that falls is not rewarded).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Objective", "objective_of", "run_episode"]


@dataclass(frozen=True)
class Objective:
    """
    :param name: what the value means (``"mean forward speed (m/s)"``, ``"episode reward"``)
    :param scale: factor from an episode's return to the value
    """

    name: str
    scale: float

    def __call__(self, episode_return: Any) -> Any:
        return episode_return * self.scale


def objective_of(task: Any) -> Objective:
    """
    The objective for an env's task description.

    :param task: ``env.unwrapped.task`` of a quadruped env (gymnasium or MJX form); anything else (None
        included) gets the plain episode return
    """
    if getattr(task, "task", None) == "trot":
        return Objective("mean forward speed (m/s)", 1.0 / task.max_episode_steps)
    if getattr(task, "task", None) == "pronk":
        return Objective("episode reward", 1.0)
    return Objective("episode return", 1.0)


def run_episode(env: Any, policy: Any, seed: int | None = None) -> tuple[float, int, bool]:
    """
    Run one episode of a gymnasium env with an oscillator policy (its phases start over).

    :param env: the gymnasium env
    :param policy: an ``OscillatorPolicy`` (or anything with ``reset()`` and ``obs -> action``)
    :param seed: the reset's seed
    :return: the return, the number of steps, and whether it ended by termination (a fall)
    """
    obs, _ = env.reset(seed=seed)
    policy.reset()
    total, steps, terminated, truncated = 0.0, 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, _ = env.step(np.asarray(policy(obs)))
        total += float(reward)
        steps += 1
    return total, steps, bool(terminated)
