"""What the elastic robots' gymnasium forms (CPU MuJoCo) share: model and renderer set-up, randomized
parameters, and saving and restoring the episode's state (numpy and MuJoCo only: the CPU envs must not
need JAX)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

__all__ = ["RobotGymEnv"]


class RobotGymEnv(gym.Env):
    """
    Base of ``ElasticQuadrupedEnv`` and ``TendonNeckEnv``: a MuJoCo model built from ``task.xml``, an
    optional offscreen renderer, per-episode randomization factors and an action latency buffer.

    A subclass calls ``_setup`` from its ``__init__``, and defines ``_apply_params`` (how the factors
    change its model), ``CAMERA`` (the camera that ``render`` looks through) and ``ACTION_SIZE``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 60}
    CAMERA = ""
    ACTION_SIZE = 0

    def _setup(self, task: Any, render_mode: str | None, width: int, height: int, nominal_fields: tuple[str, ...]) -> None:
        """
        Build the model of ``task`` and the state every episode starts from.

        :param nominal_fields: the model arrays that randomization scales, copied so each episode starts
            from the nominal values
        """
        self.task = task
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(task.config.control_frequency))}
        self.model = mujoco.MjModel.from_xml_string(task.xml)
        self.data = mujoco.MjData(self.model)
        self._nominal = {name: getattr(self.model, name).copy() for name in nominal_fields}
        self._width, self._height = width, height
        self._renderer: mujoco.Renderer | None = None
        self._steps = 0
        self._action_buffer = np.zeros((task.action_latency, self.ACTION_SIZE))
        self._params = {"stiffness": 1.0, "mass": np.ones(self.model.nbody), "friction": 1.0}

    # --- randomization -------------------------------------------------------------------------------

    def _sample_params(self) -> dict[str, Any]:
        """One stiffness and one friction factor for the episode, and one mass factor per body."""
        r, rng = self.task.randomization, self.np_random
        return {
            "stiffness": float(rng.uniform(*r.stiffness)),
            "mass": rng.uniform(*r.mass, size=self.model.nbody),
            "friction": float(rng.uniform(*r.friction)),
        }

    def _apply_params(self, params: dict[str, Any]) -> None:
        """Scale the nominal model by the factors ``params`` (from ``_sample_params``) and keep them."""
        raise NotImplementedError

    def _randomize(self) -> None:
        if self.task.randomization.active:
            self._apply_params(self._sample_params())

    # --- rendering -----------------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self._height, width=self._width)
        self._renderer.update_scene(self.data, camera=self.CAMERA)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- state, shared with the MJX form -------------------------------------------------------------

    def _common_sim_state(self) -> dict[str, Any]:
        """The parts of ``get_sim_state`` both robots have: joints, step count, latency buffer, factors."""
        d = self.data
        return {
            "qpos": d.qpos.copy(),
            "qvel": d.qvel.copy(),
            "steps": self._steps,
            "action_buffer": self._action_buffer.copy(),
            "params": {k: np.copy(v) for k, v in self._params.items()},
        }

    def _restore(self, state: dict[str, Any], **arrays: np.ndarray) -> None:
        """
        The part of ``set_sim_state`` both robots share: factors, joints, ``arrays`` (data fields such as
        ``act`` or ``ctrl``), kinematics, step count and latency buffer.
        """
        m, d = self.model, self.data
        if "params" in state:
            self._apply_params({k: np.copy(v) for k, v in state["params"].items()})
        mujoco.mj_resetData(m, d)
        d.qpos[:] = state["qpos"]
        d.qvel[:] = state.get("qvel", np.zeros(m.nv))
        for name, value in arrays.items():
            getattr(d, name)[:] = value
        mujoco.mj_forward(m, d)
        self._steps = int(state.get("steps", 0))
        latency = (self.task.action_latency, self.ACTION_SIZE)
        self._action_buffer = np.array(state.get("action_buffer", np.zeros(latency)))
