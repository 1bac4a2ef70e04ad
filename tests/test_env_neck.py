"""The tendon-driven neck on CPU MuJoCo: API conformance, the goal-conditioned form, and physics sanity."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the elastic robots need the mujoco extra: pip install -e '.[mujoco]'")

import sbx_fast.envs  # noqa: E402,F401  (registers the gymnasium ids)
from sbx_fast.common.env_checker import check_env  # noqa: E402
from sbx_fast.envs.neck.gym_env import TendonNeckEnv, TendonNeckGoalEnv  # noqa: E402
from sbx_fast.envs.neck.task import platform_pose_euler  # noqa: E402

HOLD = np.zeros(4)


@pytest.mark.parametrize("goal_conditioned", [False, True])
def test_passes_gymnasium_and_our_env_checkers(goal_conditioned: bool) -> None:
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env

    env = gym.make("sbx_fast/TendonNeck-v0", goal_conditioned=goal_conditioned)
    assert isinstance(env.unwrapped, TendonNeckGoalEnv if goal_conditioned else TendonNeckEnv)
    gymnasium_check_env(env.unwrapped, skip_render_check=True)
    check_env(env.unwrapped)
    if goal_conditioned:
        assert set(env.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    else:
        assert env.observation_space.shape == (26,) and not hasattr(env.unwrapped, "compute_reward")


def _neutral(env: TendonNeckEnv) -> None:
    """Put the neck at rest with every tension at mid-range (25 N)."""
    env.reset(seed=0)
    env.set_sim_state({"qpos": env.model.qpos0.copy(), "forces": np.full(4, 25.0), "target": env.poses.neutral_pose})
    for _ in range(30):
        env.step(HOLD)


def _pose(env: TendonNeckEnv) -> np.ndarray:
    """x, y, z (m), theta_x, theta_y, theta_z (rad)."""
    return platform_pose_euler(env._pose())


@pytest.mark.parametrize(
    "tendon, moves",
    [
        (0, {0: +1, 4: +1}),  # tendon at +x: the platform moves to +x and tilts toward it (theta_y > 0)
        (2, {0: -1, 4: -1}),  # tendon at -x
        (1, {1: +1, 3: -1}),  # tendon at +y: to +y, tilting toward it (theta_x < 0)
        (3, {1: -1, 3: +1}),  # tendon at -y
    ],
)
def test_platform_bends_toward_the_tendon_pulled_harder(tendon: int, moves: dict[int, int]) -> None:
    env = TendonNeckEnv()
    _neutral(env)
    before = _pose(env)
    action = np.zeros(4)
    action[tendon] = 1.0
    for _ in range(3):  # +15 N on one tendon
        env.step(action)
    for _ in range(10):
        env.step(HOLD)
    change = _pose(env) - before
    for axis, sign in moves.items():
        threshold = 2e-3 if axis < 3 else np.deg2rad(3.0)  # at least 2 mm and 3 degrees
        assert sign * change[axis] > threshold, (axis, change)


def test_pulling_all_tendons_shortens_the_neck_and_pulling_a_diagonal_pair_twists_it() -> None:
    env = TendonNeckEnv()
    _neutral(env)
    before = _pose(env)
    for _ in range(3):
        env.step(np.ones(4))
    for _ in range(10):
        env.step(HOLD)
    change = _pose(env) - before
    assert change[2] < -5e-3  # at least 5 mm shorter
    assert np.abs(change[[0, 1]]).max() < 1e-4 and np.abs(change[3:]).max() < 1e-3  # and nothing else
    _neutral(env)
    for _ in range(3):
        env.step(np.array([1.0, -1.0, 1.0, -1.0]))
    for _ in range(10):
        env.step(HOLD)
    twist = _pose(env)[5] - before[5]
    assert twist < -np.deg2rad(3.0)


def test_tensions_stay_within_10_to_40_newtons_whatever_the_action() -> None:
    env = TendonNeckEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    forces = env.data.ctrl.copy()
    for step in range(200):
        kind = step % 4
        action = [rng.uniform(-1, 1, 4), np.ones(4), -np.ones(4), rng.uniform(-100, 100, 4)][kind]
        _, _, terminated, truncated, info = env.step(action)
        new = info["forces"]
        assert np.all(new >= 10.0) and np.all(new <= 40.0)
        assert np.abs(new - forces).max() <= 5.0 + 1e-12  # at most 5 N a step
        np.testing.assert_allclose(-env.data.actuator_force, new)  # the actuators pull with exactly these
        forces = new
        if terminated or truncated:
            env.reset()
            forces = env.data.ctrl.copy()


def test_targets_are_reachable_equilibria() -> None:
    env = TendonNeckEnv()
    poses = env.poses
    for i in range(5):
        start, goal = i, (i + 7) % len(poses.forces)
        env.set_sim_state({"qpos": poses.qpos[start], "forces": poses.forces[start], "target": poses.pose[goal]})
        env.data.ctrl[:] = poses.forces[goal]  # apply the goal's tensions at once, then wait
        for _ in range(20):
            mujoco.mj_step(env.model, env.data, nstep=env.task.config.n_substeps)
        mujoco.mj_forward(env.model, env.data)
        np.testing.assert_allclose(env._pose()[:3], poses.pose[goal][:3], atol=1e-4)
    # and they span the workspace: centimetres of travel, tens of degrees of tilt
    euler = np.array([platform_pose_euler(p) for p in poses.pose])
    assert np.ptp(euler[:, 0]) > 0.03 and np.ptp(euler[:, 2]) > 0.02
    assert np.ptp(euler[:, 3]) > np.deg2rad(40) and np.ptp(euler[:, 5]) > np.deg2rad(10)


def test_success_detection_and_termination() -> None:
    env = TendonNeckEnv()
    env.reset(seed=0)
    state = env.get_sim_state()
    state["target"] = env._pose()  # at rest on the target: the next step succeeds
    env.set_sim_state(state)
    _, reward, terminated, truncated, info = env.step(HOLD)
    assert info["is_success"] and terminated and not truncated
    assert info["position_error"] < 1e-4 and reward > -0.01
    # tolerances: 10 mm and 5 degrees
    task = env.task
    goal = task.goal(np, env.poses.neutral_pose)

    def shifted(dx_mm: float, angle_deg: float) -> np.ndarray:
        half = np.deg2rad(angle_deg) / 2
        rotation = np.array([np.cos(half), np.sin(half), 0.0, 0.0])  # about x
        w1, v1, w2, v2 = rotation[0], rotation[1:], goal[3], goal[4:]
        quat = np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])
        return np.concatenate([goal[:3] + [dx_mm / 10, 0, 0], quat])  # goal positions are in cm

    assert task.success(np, shifted(9.0, 4.8), goal)
    assert not task.success(np, shifted(11.0, 0.0), goal)
    assert not task.success(np, shifted(0.0, 5.2), goal)
    distance, angle = task.errors(np, shifted(7.0, 3.0), goal)
    assert distance == pytest.approx(0.007) and angle == pytest.approx(np.deg2rad(3.0), rel=1e-4)


def test_time_limit_truncates() -> None:
    env = TendonNeckEnv(episode_seconds=0.2)
    env.reset(seed=3)
    for step in range(1, 7):
        _, _, terminated, truncated, info = env.step(HOLD)
        assert not terminated and not info["is_success"]
        assert truncated == (step == 6)  # 0.2 s at 30 Hz


def test_reward_terms_and_hindsight_relabelling() -> None:
    env = TendonNeckGoalEnv()
    obs, _ = env.reset(seed=1)
    previous = np.zeros(4)
    for action in ([1.0, 0.0, -1.0, 0.5], [1.0, 0.0, -1.0, 0.5], [-1.0, 1.0, 0.0, 0.0]):
        action = np.array(action)
        obs, reward, _, _, info = env.step(action)
        distance, angle = info["position_error"], info["orientation_error"]
        continuity = env.task.continuity_weight * np.mean(((action - previous) / 2) ** 2)
        assert info["continuity_cost"] == pytest.approx(continuity)
        assert reward == pytest.approx(-angle - env.task.position_weight * distance - continuity, rel=1e-6)
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        previous = action
    # relabelled with the achieved goal as the wanted one, only the continuity cost is left
    batch = np.stack([obs["achieved_goal"]] * 3)
    rewards = env.compute_reward(batch, batch, [info] * 3)
    np.testing.assert_allclose(rewards, -info["continuity_cost"], atol=1e-6)


def test_seeding_reproduces_episodes() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = TendonNeckEnv(obs_noise_std=0.01, randomization=dict(stiffness=(0.8, 1.2), mass=(0.8, 1.2)))
        out = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(0)
        for _ in range(5):
            out.append(env.step(rng.uniform(-1, 1, 4))[0])
        return np.array(out)

    np.testing.assert_array_equal(rollout(4), rollout(4))
    assert np.abs(rollout(4) - rollout(5)).max() > 1e-2


def test_sim_to_real_options() -> None:
    delayed, prompt = TendonNeckEnv(action_latency=1), TendonNeckEnv()
    delayed.reset(seed=0)
    prompt.reset(seed=0)
    forces = delayed.data.ctrl.copy()
    info = delayed.step(np.ones(4))[4]
    np.testing.assert_allclose(info["forces"], forces)  # the first action arrives one step late
    info = delayed.step(np.zeros(4))[4]
    np.testing.assert_allclose(info["forces"], np.clip(forces + 5.0, 10, 40))
    env = TendonNeckEnv(randomization=dict(stiffness=(0.5, 0.6), friction=(0.5, 2.0)), tendon_frictionloss=0.2)
    env.reset(seed=0)
    nominal = prompt.model.jnt_stiffness
    factor = env.model.jnt_stiffness[0] / nominal[0]
    assert 0.5 <= factor <= 0.6
    np.testing.assert_allclose(env.model.jnt_stiffness, factor * nominal)  # one factor for every spring
    assert np.all((env.model.tendon_frictionloss[:4] >= 0.1) & (env.model.tendon_frictionloss[:4] <= 0.4))
    noisy, _ = TendonNeckEnv(obs_noise_std=0.05).reset(seed=0)
    clean, _ = prompt.reset(seed=0)
    assert 0.01 < np.std((noisy - clean)[:19]) < 0.1
    np.testing.assert_array_equal(noisy[19:], clean[19:])  # the target is known exactly


def test_workspace_spans_the_tolerance_in_all_four_controllable_directions() -> None:
    # height and twist must vary by more than the 10 mm / 5 degree tolerance, or reaching is a 2-D problem
    euler = np.array([platform_pose_euler(p) for p in TendonNeckEnv().poses.pose])
    assert np.std(euler[:, 2]) > 0.010 and np.std(euler[:, 5]) > np.deg2rad(8.0)
    assert np.std(euler[:, 3]) > np.deg2rad(12.0) and np.std(euler[:, 4]) > np.deg2rad(12.0)


def test_neck_metrics_success_rate_time_and_continuity() -> None:
    from sbx_fast.envs.metrics import continuity_cost, evaluate_neck

    assert continuity_cost(np.array([[1.0, -1.0], [-1.0, -1.0]])) == pytest.approx(100 * 0.5)
    assert np.isnan(continuity_cost(np.zeros((1, 4))))  # no pair of actions
    # a tolerance that every pose meets: each episode succeeds at its first step
    easy = evaluate_neck(TendonNeckEnv(success_distance=1.0, success_angle=np.pi), lambda obs: HOLD, n_episodes=3)
    assert easy.success_rate == 1.0 and easy.mean_time_to_target == pytest.approx(1 / 30)
    assert easy.continuity_cost == 0.0 and easy.n_episodes == 3
    # the real task: a random policy rarely reaches the target (about 5% with the default neck)
    rng = np.random.default_rng(0)
    random = evaluate_neck(TendonNeckEnv(), lambda obs: rng.uniform(-1, 1, 4), n_episodes=40)
    assert random.success_rate <= 0.15
    assert random.continuity_cost == pytest.approx(100 * 2 / 3 / 4, rel=0.1)  # E[(u - v)^2] / 4 for u, v ~ U(-1, 1)
    assert np.isnan(random.mean_time_to_target) or 0 < random.mean_time_to_target <= 5.0


def test_every_target_is_reached_by_driving_the_tensions_to_its_own() -> None:
    # reachable by construction: each target is the equilibrium of tensions in the table
    from sbx_fast.envs.metrics import evaluate_neck

    env = TendonNeckEnv()
    poses = env.poses

    def to_target_tensions(obs: np.ndarray) -> np.ndarray:
        entry = int(np.argmin(np.abs(poses.pose - env._target).sum(axis=1)))
        return np.clip((poses.forces[entry] - env.data.ctrl) / env.task.max_force_change, -1.0, 1.0)

    result = evaluate_neck(env, to_target_tensions, n_episodes=20)
    assert result.success_rate == 1.0 and result.mean_time_to_target < 1.0
