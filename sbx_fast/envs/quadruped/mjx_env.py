"""The elastic quadruped as a functional JAX env on MJX: ``reset(key) -> State``, ``step(state, action) -> State``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from sbx_fast.envs.jax_env import State
from sbx_fast.envs.quadruped.model import QuadrupedConfig
from sbx_fast.envs.quadruped.task import ACTION_SIZE, OBS_SIZE, QuadrupedTask, settled_stance
from sbx_fast.envs.robot_mjx import RobotMJX

__all__ = ["ElasticQuadrupedMJX"]


class ElasticQuadrupedMJX(RobotMJX):
    """
    Bert, the elastic quadruped, batched on MJX: the same MJCF, observations and rewards as
    ``ElasticQuadrupedEnv`` (CPU MuJoCo), as pure functions that ``jax.vmap`` over worlds::

        env = ElasticQuadrupedMJX()
        states = jax.jit(jax.vmap(env.reset))(jax.random.split(key, 1024))
        states = jax.jit(jax.vmap(env.step))(states, actions)

    Randomized parameters (spring stiffness, masses, friction) are drawn per world at ``reset`` and
    carried in ``state.info["params"]``; the step rebuilds that world's model from them.

    :param task: ``"trot"`` or ``"pronk"``
    :param config: the robot's physical parameters (``QuadrupedConfig``)
    :param impl: MJX implementation, ``"jax"`` (CPU, GPU, TPU) or ``"warp"`` (NVIDIA GPUs, needs
        ``mujoco-mjx[warp]``)
    :param kwargs: the same task options and ``QuadrupedConfig`` overrides as ``ElasticQuadrupedEnv``
    """

    OBS_SIZE = OBS_SIZE
    ACTION_SIZE = ACTION_SIZE

    def __init__(self, task: str = "trot", config: QuadrupedConfig | None = None, impl: str = "jax", **kwargs: Any):
        self._setup(QuadrupedTask.from_kwargs(task, config, **kwargs), impl)
        stance_qpos, stance_act = settled_stance(self.task.config)
        self._stance_qpos = jnp.asarray(stance_qpos, dtype=self._dtype)
        self._stance_act = jnp.asarray(stance_act, dtype=self._dtype)

    # --- per-world parameters ------------------------------------------------------------------------

    def world_model(self, params: Mapping[str, jax.Array]) -> mjx.Model:
        """The MJX model of one world, with its randomized stiffness, masses and friction."""
        m = self.mjx_model
        if not self.task.randomization.active:
            return m
        k = params["stiffness"]
        return m.tree_replace(
            {
                "actuator_gainprm": jnp.asarray(m.actuator_gainprm).at[:, 0].multiply(k),
                "actuator_biasprm": jnp.asarray(m.actuator_biasprm).at[:, 1].multiply(k),
                "body_mass": m.body_mass * params["mass"],
                "body_inertia": m.body_inertia * params["mass"][:, None],
                "geom_friction": jnp.asarray(m.geom_friction).at[:, 0].multiply(params["friction"]),
            }
        )

    def _stiffness(self, params: Mapping[str, jax.Array]) -> jax.Array:
        return jnp.asarray(self.mj_model.actuator_gainprm[:, 0]) * params["stiffness"]

    # --- JaxEnv --------------------------------------------------------------------------------------

    def reset(self, rng: jax.Array) -> State:
        rng, k_noise, k_params = jax.random.split(rng, 3)
        scale = self.task.reset_noise_scale
        noise = jax.random.uniform(k_noise, (ACTION_SIZE,), minval=-scale, maxval=scale)
        sim_state = {
            "qpos": self._stance_qpos.at[7:15].add(noise),
            "act": self._stance_act + noise,
            "params": self._sample_params(k_params),
        }
        return self.reset_to(rng, sim_state)

    def reset_to(self, rng: jax.Array, sim_state: Mapping[str, Any]) -> State:
        """
        Start from a given state, such as ``ElasticQuadrupedEnv.get_sim_state()`` (the CPU form's), so that
        the two forms can be compared step by step.

        :param rng: key for the observation noise of the episode
        :param sim_state: ``qpos``, ``act`` and optionally ``qvel``, ``origin``, ``steps``, ``action_buffer``
            and ``params`` (the randomization factors; missing: nominal)
        """
        nq, nv = self.mj_model.nq, self.mj_model.nv
        params = self._params(sim_state)
        qpos = jnp.asarray(sim_state["qpos"], dtype=self._dtype).reshape(nq)
        qvel = jnp.asarray(sim_state.get("qvel", np.zeros(nv)), dtype=self._dtype).reshape(nv)
        act = jnp.asarray(sim_state["act"], dtype=self._dtype).reshape(ACTION_SIZE)
        # no mjx.forward here: the step begins with one, and the observation needs only the IMU
        data = self._data_template.replace(qpos=qpos, qvel=qvel, act=act)
        info = self._common_info(rng, sim_state, params)
        info["origin"] = jnp.asarray(sim_state.get("origin", qpos[0:2]), dtype=self._dtype)
        rng, k_obs = jax.random.split(rng)
        info["rng"] = rng
        obs = self._observation(data, params, k_obs, self.task.resting_imu(jnp, qpos, qvel))
        zero = jnp.zeros((), self._dtype)
        metrics = {name: zero for name in self._metric_names()}
        return State(pipeline_state=data, obs=obs, reward=zero, done=jnp.float32(0.0), metrics=metrics, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        task, info = self.task, state.info
        action = jnp.clip(jnp.asarray(action, dtype=self._dtype).reshape(ACTION_SIZE), -1.0, 1.0)
        applied, buffer = task.delay(jnp, info["action_buffer"], action)
        data = state.pipeline_state
        data = self._physics_step(info["params"], data.replace(ctrl=task.motor_velocity_command(jnp, applied, data.act)))
        reward, terms = task.reward(jnp, state.pipeline_state.qpos, data.qpos, data.qvel, info["origin"])
        steps = info["steps"] + 1
        terminated = task.fallen(jnp, data.qpos)
        truncated = (steps >= task.max_episode_steps) & ~terminated
        rng, k_obs = jax.random.split(info["rng"])
        obs = self._observation(data, info["params"], k_obs)
        info = {**info, "rng": rng, "steps": steps, "truncation": truncated.astype(jnp.float32), "action_buffer": buffer}
        metrics = {**state.metrics, "reward": reward, **terms}
        done = (terminated | truncated).astype(jnp.float32)
        return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done, metrics=metrics, info=info)

    def _metric_names(self) -> tuple[str, ...]:
        if self.task.task == "trot":
            return ("reward", "forward_velocity")
        return ("reward", "z_speed", "rotation_cost", "drift_cost")

    def _observation(
        self, data: mjx.Data, params: Mapping[str, jax.Array], rng: jax.Array, sensordata: jax.Array | None = None
    ) -> jax.Array:
        sensordata = data.sensordata if sensordata is None else sensordata
        obs = self.task.observation(jnp, data.qpos, data.qvel, data.act, sensordata, self._stiffness(params))
        if self.task.obs_noise_std > 0:
            obs = obs + self.task.obs_noise_std * jax.random.normal(rng, obs.shape)
        return obs.astype(self._dtype)
