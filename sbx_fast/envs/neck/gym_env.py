"""The tendon-driven neck as a gymnasium env on CPU MuJoCo (``sbx_fast/TendonNeck-v0``)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from sbx_fast.envs.neck.model import NeckConfig
from sbx_fast.envs.neck.task import ACTION_SIZE, GOAL_SIZE, OBS_SIZE, NeckTask, platform_pose_euler
from sbx_fast.envs.robot_gym import RobotGymEnv

__all__ = ["TendonNeckEnv", "TendonNeckGoalEnv", "make_tendon_neck"]


class TendonNeckEnv(RobotGymEnv):
    """
    David's tendon-driven elastic neck, reaching target poses of its platform, on CPU MuJoCo.

    Each action changes the four tendon tensions by at most 5 N (action +-1); tensions stay within
    10..40 N whatever the action. Control at 30 Hz. An episode succeeds (and terminates) when the platform
    is within 10 mm and 5 degrees of the target, and is truncated after 5 s. Observations and reward are
    described in ``sbx_fast.envs.neck.task``; the same model and code run batched on MJX in
    ``TendonNeckMJX``.

    ``TendonNeckGoalEnv`` is the goal-conditioned form (a Dict observation and ``compute_reward``);
    ``gym.make("sbx_fast/TendonNeck-v0", goal_conditioned=True)`` makes it.

    :param config: the neck's physical parameters (``NeckConfig``)
    :param render_mode: None or ``"rgb_array"`` (needs an OpenGL context: set ``MUJOCO_GL=egl`` or
        ``osmesa`` on a headless machine)
    :param width: width of rendered frames (pixels)
    :param height: height of rendered frames (pixels)
    :param kwargs: task options (``episode_seconds``, ``obs_noise_std``, ``action_latency``,
        ``randomization``, ``position_weight``, ``continuity_weight``, ...) and ``NeckConfig`` fields to
        override (``bend_stiffness=8.0``, ``tendon_frictionloss=0.5``, ...)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    CAMERA = "side"
    ACTION_SIZE = ACTION_SIZE
    _goal_conditioned = False

    def __init__(
        self,
        config: NeckConfig | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        **kwargs: Any,
    ):
        if "goal_conditioned" in kwargs:
            raise TypeError(
                f"{type(self).__name__} does not take goal_conditioned; use TendonNeckGoalEnv, or "
                "gym.make('sbx_fast/TendonNeck-v0', goal_conditioned=True)"
            )
        task = NeckTask.from_kwargs(config, goal_conditioned=self._goal_conditioned, **kwargs)
        self._setup(task, render_mode, width, height, ("jnt_stiffness", "body_mass", "body_inertia", "tendon_frictionloss"))
        self._platform = self.model.body("platform").id
        self.poses = self.task.poses
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)
        if self.task.goal_conditioned:
            goal = spaces.Box(-np.inf, np.inf, shape=(GOAL_SIZE,), dtype=np.float32)
            self.observation_space = spaces.Dict(
                {
                    "observation": spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE - GOAL_SIZE,), dtype=np.float32),
                    "achieved_goal": goal,
                    "desired_goal": goal,
                }
            )
        else:
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)
        self._target = self.poses.neutral_pose.copy()
        self._previous_action = np.zeros(ACTION_SIZE)

    # --- randomization -------------------------------------------------------------------------------

    def _apply_params(self, params: dict[str, Any]) -> None:
        nominal, m = self._nominal, self.model
        m.jnt_stiffness[:] = nominal["jnt_stiffness"] * params["stiffness"]
        m.body_mass[:] = nominal["body_mass"] * params["mass"]
        m.body_inertia[:] = nominal["body_inertia"] * params["mass"][:, None]
        m.tendon_frictionloss[:] = nominal["tendon_frictionloss"] * params["friction"]
        self._params = params

    # --- gymnasium API -------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self._randomize()
        n = len(self.poses.forces)
        start = int(self.np_random.integers(n))
        target = (start + 1 + int(self.np_random.integers(n - 1))) % n
        self.set_sim_state(
            {"qpos": self.poses.qpos[start], "forces": self.poses.forces[start], "target": self.poses.pose[target]}
        )
        obs, achieved, desired = self._observe()
        return obs, self._info(achieved, desired)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        task, m, d = self.task, self.model, self.data
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(ACTION_SIZE), -1.0, 1.0)
        applied, self._action_buffer = task.delay(np, self._action_buffer, action)
        d.ctrl[:] = task.next_forces(np, d.ctrl, applied)
        mujoco.mj_step(m, d, nstep=task.config.n_substeps)
        continuity = float(task.continuity_cost(np, action, self._previous_action))
        self._previous_action = action
        self._steps += 1
        # reward and success come from the measured pose, as on the robot (and as compute_reward sees it)
        obs, achieved, desired = self._observe()
        info = self._info(achieved, desired, continuity)
        reward = self._reward(achieved, desired, info)
        terminated = info["is_success"]
        truncated = self._steps >= task.max_episode_steps and not terminated
        return obs, reward, terminated, truncated, info

    def _reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray | float:
        """
        The reward for (possibly relabelled) goals, vectorized over a leading batch axis.

        :param achieved_goal: goals reached, shape (7,) or (batch, 7)
        :param desired_goal: goals wanted, same shape
        :param info: the step's info dict, or one per batch entry (their ``continuity_cost`` is subtracted)
        """
        reward = self.task.goal_reward(
            np, np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        )
        if isinstance(info, dict):
            continuity = info.get("continuity_cost", 0.0)
        else:
            continuity = np.array([i.get("continuity_cost", 0.0) for i in info]) if len(info) else 0.0
        reward = reward - continuity
        return float(reward) if np.ndim(reward) == 0 else reward

    # --- state, shared with the MJX form -------------------------------------------------------------

    def get_sim_state(self) -> dict[str, Any]:
        """
        The full state of the episode (physics, tensions, target, latency buffer, step count, factors), and
        the measured ``pose`` and ``tendon_length`` (``set_sim_state`` recomputes those).
        """
        return {
            **self._common_sim_state(),
            "forces": self.data.ctrl.copy(),
            "target": self._target.copy(),
            "pose": self._pose(),
            "tendon_length": self.data.ten_length.copy(),
            "previous_action": self._previous_action.copy(),
        }

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Restore a state from ``get_sim_state`` (missing entries: at rest, step 0, no previous action)."""
        self._restore(state, ctrl=state["forces"])
        self._target = np.array(state["target"], dtype=np.float64)
        self._previous_action = np.array(state.get("previous_action", np.zeros(ACTION_SIZE)), dtype=np.float64)

    def _pose(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.xpos[self._platform], d.xquat[self._platform]])

    def _observe(self) -> tuple[Any, np.ndarray, np.ndarray]:
        """The observation, and the achieved and desired goals in it (float32, noise included)."""
        return self._assemble(self.task.proprioception(np, self.data.ten_length, self.data.ctrl), self._pose())

    def _assemble(self, proprioception: np.ndarray, pose: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
        """
        The observation of a measured (or estimated) state: observation noise, then the task's layout.

        :param proprioception: what the policy senses of the tendons (``task.proprioception``, or a part of it)
        :param pose: the platform's pose (position, quaternion) the policy is told
        :return: the observation, and the achieved and desired goals in it (float32)
        """
        task = self.task
        achieved = task.goal(np, pose)
        if task.obs_noise_std > 0:  # proprioception first: the order of the draws is part of a seeded episode
            proprioception = proprioception + self.np_random.normal(0.0, task.obs_noise_std, size=proprioception.shape)
            achieved = achieved + self.np_random.normal(0.0, task.obs_noise_std, size=achieved.shape)
        proprioception, achieved = proprioception.astype(np.float32), achieved.astype(np.float32)
        desired = task.goal(np, self._target).astype(np.float32)
        return task.observation(np, proprioception, achieved, desired), achieved, desired

    def _info(self, achieved: np.ndarray, desired: np.ndarray, continuity: float = 0.0) -> dict[str, Any]:
        achieved, desired = achieved.astype(np.float64), desired.astype(np.float64)
        distance, angle = self.task.errors(np, achieved, desired)
        return {
            "is_success": bool(self.task.success(np, achieved, desired)),
            "position_error": float(distance),
            "orientation_error": float(angle),
            "continuity_cost": continuity,
            "forces": self.data.ctrl.copy(),
            "pose_euler": platform_pose_euler(self._pose()),
        }


class TendonNeckGoalEnv(TendonNeckEnv):
    """
    The neck as a goal-conditioned env: Dict observations (``observation``: tendon lengths, tensions and
    platform pose; ``achieved_goal``: the platform pose; ``desired_goal``: the target pose) and
    ``compute_reward(achieved_goal, desired_goal, info)``, so that hindsight relabelling can recompute
    rewards. Arguments as ``TendonNeckEnv``.
    """

    _goal_conditioned = True

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray | float:
        return self._reward(achieved_goal, desired_goal, info)

    compute_reward.__doc__ = TendonNeckEnv._reward.__doc__


def make_tendon_neck(goal_conditioned: bool = False, **kwargs: Any) -> TendonNeckEnv:
    """Entry point of ``sbx_fast/TendonNeck-v0``: the Box form, or with ``goal_conditioned=True`` the Dict form."""
    return TendonNeckGoalEnv(**kwargs) if goal_conditioned else TendonNeckEnv(**kwargs)
