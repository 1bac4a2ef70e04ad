"""Oscillators as a policy with Stable-Baselines3's ``predict``, so that ``evaluate_policy``, the CLI and
any SB3-style loop run them, and a ``save``/``load`` of their parameters (JSON, never pickle).

The policy is open loop: the observation only tells it how many envs it drives. Its phases are the
recurrent ``state`` of SB3's ``predict`` (one row per env, reset where ``episode_start`` is true), as
``evaluate_policy`` passes them; a caller that passes no state gets phases kept inside the policy
(``reset()`` starts them over).
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from sbx_fast.oscillators.base import Oscillator
from sbx_fast.oscillators.joint_space import JointSpaceOscillator
from sbx_fast.oscillators.task_space import TaskSpaceOscillator

__all__ = ["OscillatorPolicy", "load_oscillator_policy", "oscillator_from_dict"]

FORMAT = "sbx_fast.oscillators/1"
_KINDS: dict[str, Any] = {JointSpaceOscillator.KIND: JointSpaceOscillator, TaskSpaceOscillator.KIND: TaskSpaceOscillator}


def oscillator_from_dict(values: dict[str, Any]) -> Oscillator:
    """Rebuild an oscillator from its ``to_dict()``."""
    kind = values.get("kind")
    if kind not in _KINDS:
        raise ValueError(f"Unknown oscillator kind {kind!r}; expected one of {sorted(_KINDS)}")
    return _KINDS[kind].from_dict(values)


class OscillatorPolicy:
    """
    An oscillator and its parameters, stepped once per ``predict`` call.

    :param oscillator: a ``TaskSpaceOscillator`` or ``JointSpaceOscillator``
    :param params: its parameter vector, or a dict of all its named parameters (default: its hand-tuned
        ``defaults``)
    :param dt: the control period of the env it drives (s): 1 / 60 for the quadruped's default
    """

    def __init__(self, oscillator: Oscillator, params: Any = None, dt: float = 1.0 / 60.0):
        if not isinstance(oscillator, Oscillator):
            raise TypeError(f"oscillator must be a TaskSpaceOscillator or JointSpaceOscillator, got {type(oscillator)}")
        if not dt > 0:
            raise ValueError(f"dt must be the positive control period in seconds, got {dt}")
        self.oscillator = oscillator
        self.params = oscillator.check_params(oscillator.defaults if params is None else params)
        self.dt = float(dt)
        self._phase: np.ndarray | None = None

    @classmethod
    def for_env(
        cls, env: Any, kind: str = "task_space", gait: str | None = None, params: Any = None, **options: Any
    ) -> OscillatorPolicy:
        """
        A policy fitted to an env: the quadruped's geometry, control period and task (gait ``"pronk"`` for
        its pronk task, else ``"trot"``), or any bounded-Box env for joint-space oscillators.

        :param env: a gymnasium env (or VecEnv); an ``ElasticQuadrupedEnv`` inside for ``"task_space"``
        :param kind: ``"task_space"`` (eq. 6.3; the quadruped only) or ``"joint_space"`` (eq. 6.1)
        :param gait: the legs' phase shifts (default from the task)
        :param params: the parameters (default: hand-tuned)
        :param options: further fields of the oscillator (``variant="no_phase"``, ``learn_phase_shifts=True``)
        """
        unwrapped = getattr(env, "unwrapped", env)
        task = getattr(unwrapped, "task", None)
        config = getattr(task, "config", None)
        if gait is None:
            gait = "pronk" if getattr(task, "task", None) == "pronk" else "trot"
        dt = getattr(config, "control_dt", None)
        if dt is None:
            dt = getattr(unwrapped, "dt", 1.0 / 60.0)
        if kind == "task_space":
            if config is None or not hasattr(config, "segment_length"):
                raise ValueError(
                    f"task-space oscillators drive the elastic quadruped's legs; {type(unwrapped).__name__} is not "
                    "one: use kind='joint_space'"
                )
            if getattr(task, "task", None) == "pronk" and gait == "pronk":
                options.setdefault("step_length", 0.0)  # jumping in place: no step (thesis 6.2.4)
            return cls(TaskSpaceOscillator(gait=gait, config=config, **options), params, dt)
        if kind == "joint_space":
            space = env.action_space
            low, high = float(np.min(space.low)), float(np.max(space.high))
            if config is not None and hasattr(config, "segment_length"):
                oscillator = JointSpaceOscillator.for_quadruped(gait=gait, **options)
            else:
                oscillator = JointSpaceOscillator(n_joints=int(np.prod(space.shape)), low=low, high=high, **options)
            return cls(oscillator, params, dt)
        raise ValueError(f"Unknown oscillator kind {kind!r}; choose 'task_space' or 'joint_space'")

    # --- SB3's predict -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start the internal phases over (used when ``predict`` is called without ``state``)."""
        self._phase = None

    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        The oscillators' action now, and their phases one control step later.

        :param observation: the env's observation (one, or a batch of one per env); only its batch size is
            read: the oscillators are open loop
        :param state: the phases returned by the previous call (shape ``(n_envs, n_oscillators)``, or
            ``(n_oscillators,)`` for one unbatched env); None: start over where ``episode_start`` is given,
            else continue the phases kept inside the policy
        :param episode_start: True for the envs whose episode starts with this observation (their phases
            restart); shape ``(n_envs,)``
        :param deterministic: ignored (the oscillators are deterministic)
        :return: the actions and the next phases (pass them back as ``state``)
        """
        batched, n = self._batch(observation, state, episode_start)
        internal = state is None and episode_start is None
        if internal:
            state = self._phase
        initial = np.broadcast_to(self.oscillator.initial_phase(np), (n, self.oscillator.n_oscillators))
        phase = initial.copy() if state is None else np.array(state, dtype=np.float64).reshape(initial.shape)
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(n)
            phase[starts] = initial[starts]
        o, p = self.oscillator, self.params
        actions = np.stack([o.action(np, p, row) for row in phase]).astype(np.float32)
        next_phase = np.stack([o.advance(np, p, row, self.dt) for row in phase])
        if internal:
            self._phase = next_phase
        if not batched:
            return actions[0], next_phase[0]
        return actions, next_phase

    def __call__(self, observation: Any) -> np.ndarray:
        """``predict(observation)[0]`` with internal phases: the policy as a callable (``evaluate_quadruped``)."""
        return self.predict(observation)[0]

    def _batch(self, observation: Any, state: Any, episode_start: Any) -> tuple[bool, int]:
        if episode_start is not None:
            return True, int(np.size(episode_start))
        if state is not None:
            state = np.asarray(state)
            return state.ndim == 2, (state.shape[0] if state.ndim == 2 else 1)
        obs = np.asarray(observation) if not isinstance(observation, dict) else np.asarray(next(iter(observation.values())))
        if obs.ndim >= 2:
            return True, obs.shape[0]
        return False, 1

    # --- save / load ---------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Everything ``load`` needs, JSON-ready: the oscillator's structure, named parameters and ``dt``."""
        return {
            "format": FORMAT,
            "oscillator": self.oscillator.to_dict(),
            "params": dict(zip(self.oscillator.param_names, self.params.tolist(), strict=True)),
            "dt": self.dt,
        }

    def save(self, path: str | os.PathLike) -> None:
        """
        Write the policy as JSON (no pickle).

        :param path: file to write (``.json`` is the natural suffix; any name is kept as given)
        """
        with open(path, "w") as f:
            json.dump(self.to_dict(), f, indent=2)

    @classmethod
    def load(cls, path: str | os.PathLike) -> OscillatorPolicy:
        """
        Read a policy written by ``save``.

        :param path: the JSON file
        """
        return load_oscillator_policy(path)


def load_oscillator_policy(path: str | os.PathLike) -> OscillatorPolicy:
    """
    Read an ``OscillatorPolicy`` written by ``save``.

    :param path: the JSON file
    :raises ValueError: when the file is not such a policy
    """
    try:
        with open(path) as f:
            values = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not an oscillator policy file (JSON expected): {e}") from None
    if not isinstance(values, dict) or values.get("format") != FORMAT:
        raise ValueError(f"{path} is not an oscillator policy file (no format {FORMAT!r} entry)")
    oscillator = oscillator_from_dict(values["oscillator"])
    return OscillatorPolicy(oscillator, values["params"], values["dt"])
