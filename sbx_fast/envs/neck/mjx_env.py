"""The tendon-driven neck as a functional JAX env on MJX: ``reset(key) -> State``, ``step(state, action) -> State``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from sbx_fast.envs.jax_env import State
from sbx_fast.envs.neck.model import NeckConfig
from sbx_fast.envs.neck.task import ACTION_SIZE, GOAL_SIZE, OBS_SIZE, NeckTask
from sbx_fast.envs.robot_mjx import RobotMJX

__all__ = ["TendonNeckMJX"]


class TendonNeckMJX(RobotMJX):
    """
    David's tendon-driven neck, batched on MJX: the same MJCF, observations, rewards and targets as
    ``TendonNeckEnv`` (CPU MuJoCo), as pure functions that ``jax.vmap`` over worlds.

    ``state.info`` carries the target pose, the previous action (for the continuity cost), the latency
    buffer, the randomized parameters and ``is_success``. With ``goal_conditioned=True`` the observation
    is a dict (``observation``, ``achieved_goal``, ``desired_goal``) and ``compute_reward`` recomputes
    rewards of relabelled goals.

    :param config: the neck's physical parameters (``NeckConfig``)
    :param impl: MJX implementation, ``"jax"`` (CPU, GPU, TPU) or ``"warp"`` (NVIDIA GPUs)
    :param kwargs: the same task options and ``NeckConfig`` overrides as ``TendonNeckEnv``, and
        ``goal_conditioned``
    """

    OBS_SIZE = OBS_SIZE
    ACTION_SIZE = ACTION_SIZE

    def __init__(self, config: NeckConfig | None = None, impl: str = "jax", **kwargs: Any):
        self._setup(NeckTask.from_kwargs(config, **kwargs), impl)
        self._platform = self.mj_model.body("platform").id
        poses = self.task.poses
        self._table = {
            "qpos": jnp.asarray(poses.qpos, self._dtype),
            "forces": jnp.asarray(poses.forces, self._dtype),
            "pose": jnp.asarray(poses.pose, self._dtype),
            "tendon_length": jnp.asarray(poses.tendon_length, self._dtype),
        }

    # --- per-world parameters ------------------------------------------------------------------------

    def world_model(self, params: Mapping[str, jax.Array]) -> mjx.Model:
        """The MJX model of one world, with its randomized joint stiffness, masses and tendon friction."""
        m = self.mjx_model
        if not self.task.randomization.active:
            return m
        return m.tree_replace(
            {
                "jnt_stiffness": jnp.asarray(m.jnt_stiffness) * params["stiffness"],
                "body_mass": m.body_mass * params["mass"],
                "body_inertia": m.body_inertia * params["mass"][:, None],
                "tendon_frictionloss": jnp.asarray(m.tendon_frictionloss) * params["friction"],
            }
        )

    # --- JaxEnv --------------------------------------------------------------------------------------

    def reset(self, rng: jax.Array) -> State:
        rng, k_start, k_target, k_params = jax.random.split(rng, 4)
        n = self._table["qpos"].shape[0]
        start = jax.random.randint(k_start, (), 0, n)
        target = (start + 1 + jax.random.randint(k_target, (), 0, n - 1)) % n
        sim_state = {
            "qpos": self._table["qpos"][start],
            "forces": self._table["forces"][start],
            "target": self._table["pose"][target],
            "pose": self._table["pose"][start],
            "tendon_length": self._table["tendon_length"][start],
            "params": self._sample_params(k_params),
        }
        return self.reset_to(rng, sim_state)

    def reset_to(self, rng: jax.Array, sim_state: Mapping[str, Any]) -> State:
        """
        Start from a given state, such as ``TendonNeckEnv.get_sim_state()`` (the CPU form's).

        :param rng: key for the observation noise of the episode
        :param sim_state: ``qpos``, ``forces``, ``target`` and optionally ``qvel``, ``previous_action``,
            ``steps``, ``action_buffer``, ``params``, and the measured ``pose`` and ``tendon_length``
            (without them, one kinematics pass computes them)
        """
        nq, nv = self.mj_model.nq, self.mj_model.nv
        params = self._params(sim_state)
        data = self._data_template.replace(
            qpos=jnp.asarray(sim_state["qpos"], self._dtype).reshape(nq),
            qvel=jnp.asarray(sim_state.get("qvel", np.zeros(nv)), self._dtype).reshape(nv),
            ctrl=jnp.asarray(sim_state["forces"], self._dtype).reshape(ACTION_SIZE),
        )
        if "pose" in sim_state and "tendon_length" in sim_state:
            pose = jnp.asarray(sim_state["pose"], self._dtype)
            tendon_length = jnp.asarray(sim_state["tendon_length"], self._dtype)
        else:
            model = self.world_model(params)
            measured = mjx.tendon(model, mjx.com_pos(model, mjx.kinematics(model, data)))
            pose, tendon_length = self._pose(measured), measured.ten_length
        rng, k_obs = jax.random.split(rng)
        info = self._common_info(rng, sim_state, params)
        info["target"] = jnp.asarray(sim_state["target"], self._dtype)
        info["previous_action"] = jnp.asarray(sim_state.get("previous_action", np.zeros(ACTION_SIZE)), self._dtype)
        obs, achieved, desired = self._observe(pose, tendon_length, data.ctrl, info["target"], k_obs)
        info["is_success"] = self.task.success(jnp, achieved, desired).astype(jnp.float32)
        zero = jnp.zeros((), self._dtype)
        metrics = {"reward": zero, "position_error": zero, "orientation_error": zero, "continuity_cost": zero}
        return State(pipeline_state=data, obs=obs, reward=zero, done=jnp.float32(0.0), metrics=metrics, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        task, info = self.task, state.info
        action = jnp.clip(jnp.asarray(action, self._dtype).reshape(ACTION_SIZE), -1.0, 1.0)
        applied, buffer = task.delay(jnp, info["action_buffer"], action)
        data = state.pipeline_state
        data = self._physics_step(info["params"], data.replace(ctrl=task.next_forces(jnp, data.ctrl, applied)))
        continuity = task.continuity_cost(jnp, action, info["previous_action"])
        rng, k_obs = jax.random.split(info["rng"])
        obs, achieved, desired = self._observe(self._pose(data), data.ten_length, data.ctrl, info["target"], k_obs)
        # reward and success come from the measured pose, as on the robot (and as compute_reward sees it)
        reward = task.goal_reward(jnp, achieved, desired) - continuity
        distance, angle = task.errors(jnp, achieved, desired)
        success = task.success(jnp, achieved, desired)
        steps = info["steps"] + 1
        truncated = (steps >= task.max_episode_steps) & ~success
        info = {
            **info,
            "rng": rng,
            "steps": steps,
            "truncation": truncated.astype(jnp.float32),
            "previous_action": action,
            "action_buffer": buffer,
            "is_success": success.astype(jnp.float32),
        }
        metrics = {"reward": reward, "position_error": distance, "orientation_error": angle, "continuity_cost": continuity}
        done = (success | truncated).astype(jnp.float32)
        return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done, metrics=metrics, info=info)

    def compute_reward(
        self, achieved_goal: jax.Array, desired_goal: jax.Array, continuity_cost: jax.Array | Mapping[str, Any] = 0.0
    ) -> jax.Array:
        """The reward of (relabelled) goals, batched over leading axes; ``continuity_cost`` from ``metrics``, or
        the stored ``metrics`` dict itself (HER on the device driver passes it, or ``{}``: no continuity cost)."""
        if isinstance(continuity_cost, Mapping):
            continuity_cost = continuity_cost.get("continuity_cost", 0.0)
        return self.task.goal_reward(jnp, achieved_goal, desired_goal) - continuity_cost

    def _pose(self, data: mjx.Data) -> jax.Array:
        return jnp.concatenate([data.xpos[self._platform], data.xquat[self._platform]])

    def _observe(
        self, pose: jax.Array, tendon_length: jax.Array, forces: jax.Array, target: jax.Array, rng: jax.Array
    ) -> tuple[Any, jax.Array, jax.Array]:
        task = self.task
        proprioception = task.proprioception(jnp, tendon_length, forces)
        achieved = task.goal(jnp, pose)
        if task.obs_noise_std > 0:
            k_prop, k_goal = jax.random.split(rng)
            proprioception = proprioception + task.obs_noise_std * jax.random.normal(k_prop, proprioception.shape)
            achieved = achieved + task.obs_noise_std * jax.random.normal(k_goal, achieved.shape)
        desired = task.goal(jnp, target)
        proprioception, achieved, desired = (x.astype(self._dtype) for x in (proprioception, achieved, desired))
        return task.observation(jnp, proprioception, achieved, desired), achieved, desired

    @property
    def observation_space(self) -> Any:
        if not self.task.goal_conditioned:
            return super().observation_space
        from gymnasium import spaces

        goal = spaces.Box(-np.inf, np.inf, shape=(GOAL_SIZE,), dtype=np.float32)
        observation = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE - GOAL_SIZE,), dtype=np.float32)
        return spaces.Dict({"observation": observation, "achieved_goal": goal, "desired_goal": goal})
