"""The elastic quadruped as a gymnasium env on CPU MuJoCo (``sbx_fast/ElasticQuadruped-v0`` and ``...Pronk-v0``)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from sbx_fast.envs.quadruped.model import QuadrupedConfig
from sbx_fast.envs.quadruped.task import ACTION_SIZE, OBS_SIZE, QuadrupedTask, settled_stance
from sbx_fast.envs.robot_gym import RobotGymEnv

__all__ = ["ElasticQuadrupedEnv"]


class ElasticQuadrupedEnv(RobotGymEnv):
    """
    Bert, the cat-sized quadruped with series elastic legs, on CPU MuJoCo.

    Actions are the eight desired motor positions, normalized to [-1, 1] around the standing pose; each
    control step (60 Hz by default) moves the motors toward them no faster than the speed cap, and the
    springs carry the motion to the joints. Observations, rewards and options are described in
    ``sbx_fast.envs.quadruped.task``; the same model and code run batched on MJX in
    ``ElasticQuadrupedMJX``.

    :param task: ``"trot"`` (run forward) or ``"pronk"`` (jump in place)
    :param config: the robot's physical parameters (``QuadrupedConfig``)
    :param render_mode: None or ``"rgb_array"`` (needs an OpenGL context: set ``MUJOCO_GL=egl`` or
        ``osmesa`` on a headless machine)
    :param width: width of rendered frames (pixels)
    :param height: height of rendered frames (pixels)
    :param kwargs: task options (``episode_seconds``, ``obs_noise_std``, ``action_latency``,
        ``randomization``, ``reset_noise_scale``, ...) and ``QuadrupedConfig`` fields to override
        (``spring_stiffness=3.1``, ``extra_mass=1.4``, ``motor_speed_limit=4.0``, ...)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 60}
    CAMERA = "track"
    ACTION_SIZE = ACTION_SIZE

    def __init__(
        self,
        task: str = "trot",
        config: QuadrupedConfig | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 320,
        **kwargs: Any,
    ):
        nominal = ("actuator_gainprm", "actuator_biasprm", "body_mass", "body_inertia", "geom_friction")
        self._setup(QuadrupedTask.from_kwargs(task, config, **kwargs), render_mode, width, height, nominal)
        self._stance_qpos, self._stance_act = settled_stance(self.task.config)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)
        self._origin = np.zeros(2)

    # --- randomization -------------------------------------------------------------------------------

    def _apply_params(self, params: dict[str, Any]) -> None:
        nominal, m = self._nominal, self.model
        m.actuator_gainprm[:] = nominal["actuator_gainprm"]
        m.actuator_biasprm[:] = nominal["actuator_biasprm"]
        m.actuator_gainprm[:, 0] *= params["stiffness"]
        m.actuator_biasprm[:, 1] *= params["stiffness"]
        m.body_mass[:] = nominal["body_mass"] * params["mass"]
        m.body_inertia[:] = nominal["body_inertia"] * params["mass"][:, None]
        m.geom_friction[:] = nominal["geom_friction"]
        m.geom_friction[:, 0] *= params["friction"]
        self._params = params

    @property
    def spring_stiffness(self) -> np.ndarray:
        """The springs' stiffness in this episode (Nm/rad), randomization included."""
        return self.model.actuator_gainprm[:, 0].copy()

    # --- gymnasium API -------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._randomize()
        qpos, act = self._stance_qpos.copy(), self._stance_act.copy()
        noise = self.np_random.uniform(-self.task.reset_noise_scale, self.task.reset_noise_scale, size=ACTION_SIZE)
        qpos[7:15] += noise
        act += noise
        self.set_sim_state({"qpos": qpos, "qvel": np.zeros(self.model.nv), "act": act})
        return self._observation(self.task.resting_imu(np, self.data.qpos, self.data.qvel)), self._info({})

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        task, m, d = self.task, self.model, self.data
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(ACTION_SIZE), -1.0, 1.0)
        applied, self._action_buffer = task.delay(np, self._action_buffer, action)
        d.ctrl[:] = task.motor_velocity_command(np, applied, d.act)
        qpos_before = d.qpos.copy()
        mujoco.mj_step(m, d, nstep=task.config.n_substeps)
        reward, terms = task.reward(np, qpos_before, d.qpos, d.qvel, self._origin)
        self._steps += 1
        terminated = bool(task.fallen(np, d.qpos))
        truncated = self._steps >= task.max_episode_steps and not terminated
        return self._observation(), float(reward), terminated, truncated, self._info(terms)

    # --- state, shared with the MJX form -------------------------------------------------------------

    def get_sim_state(self) -> dict[str, Any]:
        """The full state of the episode (physics, latency buffer, origin, step count, randomized factors)."""
        return {**self._common_sim_state(), "act": self.data.act.copy(), "origin": self._origin.copy()}

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Restore a state from ``get_sim_state`` (missing entries: origin under the trunk, step 0, empty buffer)."""
        self._restore(state, act=state["act"])
        self._origin = np.array(state.get("origin", self.data.qpos[0:2]), dtype=np.float64)

    def _observation(self, sensordata: np.ndarray | None = None) -> np.ndarray:
        """The observation; ``sensordata`` replaces the IMU's reading (at reset: ``QuadrupedTask.resting_imu``)."""
        d = self.data
        sensordata = d.sensordata if sensordata is None else sensordata
        obs = self.task.observation(np, d.qpos, d.qvel, d.act, sensordata, self.model.actuator_gainprm[:, 0])
        if self.task.obs_noise_std > 0:
            obs = obs + self.np_random.normal(0.0, self.task.obs_noise_std, size=obs.shape)
        return obs.astype(np.float32)

    def _info(self, terms: dict[str, Any]) -> dict[str, Any]:
        """Positions, the motor and joint speeds (the spring-use ratio's inputs, eq. 6.6) and the spring energy (J)."""
        d = self.data
        deflection = d.act - d.qpos[7:15]
        return {
            "x_position": float(d.qpos[0]),
            "trunk_height": float(d.qpos[2]),
            "motor_velocity": d.ctrl.copy(),
            "joint_velocity": d.qvel[6:14].copy(),
            "spring_energy": float(0.5 * (self.model.actuator_gainprm[:, 0] * deflection**2).sum()),
            **{k: float(v) for k, v in terms.items()},
        }
