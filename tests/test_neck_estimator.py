"""The neck's pose estimator: least squares exact on noiseless polynomial data, the mask ensemble's layout,
failure detection picking the faulty sensor on the simulated neck, the fault injection, the tracker along a
trajectory, and pose conversions."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

from sbx_fast.envs.neck.estimator import (
    FaultTracker,
    estimate,
    fit_fault_tolerant,
    fit_regressors,
    polynomial_features,
)
from sbx_fast.envs.neck.estimator_data import (
    SensorFault,
    euler_to_quaternion,
    inject_faults,
    pose_errors,
)


def _quadratic_data(n: int, seed: int, used: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Readings and poses that are an exact second-order polynomial of the readings (of ``used`` only)."""
    rng = np.random.default_rng(seed)
    lengths = 0.12 + 0.02 * rng.standard_normal((n, 8))
    x = (lengths - 0.12) / 0.02 * (np.ones(8) if used is None else used)
    feats = polynomial_features(x, 2)
    weights = np.random.default_rng(100).standard_normal((feats.shape[1], 6)) * 0.01
    return lengths, feats @ weights


def test_polynomial_features_are_the_constant_the_inputs_and_their_products():
    x = np.array([[2.0, 3.0, 5.0]])
    np.testing.assert_allclose(polynomial_features(x, 1), [[1, 2, 3, 5]])
    np.testing.assert_allclose(polynomial_features(x, 2), [[1, 2, 3, 5, 4, 6, 10, 9, 15, 25]])
    assert polynomial_features(np.zeros((4, 8)), 2).shape == (4, 45)  # 45 x 6 = 270 weights (thesis: 276)
    with pytest.raises(ValueError, match="degree"):
        polynomial_features(x, 3)


@pytest.mark.parametrize("degree", [1, 2])
def test_least_squares_is_exact_on_noiseless_polynomial_data(degree: int):
    lengths, poses = _quadratic_data(80, seed=0)
    if degree == 1:
        rng = np.random.default_rng(1)
        poses = 0.3 + (lengths - 0.12) @ rng.standard_normal((8, 6))
    regressor = fit_regressors(lengths, poses, degree=degree, ridge=0.0)
    test_lengths, _ = _quadratic_data(30, seed=2)
    expected = 0.3 + (test_lengths - 0.12) @ np.random.default_rng(1).standard_normal((8, 6)) if degree == 1 else None
    if degree == 2:
        x = (test_lengths - 0.12) / 0.02
        expected = polynomial_features(x, 2) @ (np.random.default_rng(100).standard_normal((45, 6)) * 0.01)
    np.testing.assert_allclose(regressor.predict(test_lengths)[:, 0], expected, atol=1e-9)


def test_a_masked_model_ignores_its_masked_sensors_and_stays_exact_when_they_carry_no_information():
    used = np.array([1, 1, 1, 0, 1, 1, 0, 1], bool)
    lengths, poses = _quadratic_data(80, seed=3, used=used)
    regressor = fit_regressors(lengths, poses, used=used[None], ridge=0.0)
    test_lengths, test_poses = _quadratic_data(20, seed=4, used=used)
    scrambled = test_lengths.copy()
    scrambled[:, ~used] = 0.0  # a masked sensor's reading does not matter
    np.testing.assert_allclose(regressor.predict(scrambled)[:, 0], test_poses, atol=1e-9)
    np.testing.assert_allclose(regressor.predict(test_lengths)[:, 0], test_poses, atol=1e-9)


def test_the_ensemble_has_one_model_per_mask_grouped_by_the_sensors_left_out():
    lengths, poses = _quadratic_data(20, seed=5)
    est = fit_fault_tolerant(lengths, poses)
    detecting = sum(comb(8, m) for m in range(2, 6))
    assert detecting == 210 and est.ensemble.n_models == 8 + detecting
    assert len(est.nominal_models) == 28 and est.max_failures == 4
    for stage in est.stages:
        h = stage.n_failures
        assert stage.groups.shape == (comb(8, h), 8 - h) and stage.failed.sum(1).tolist() == [h] * comb(8, h)
        for group, failed, exact in zip(stage.groups, stage.failed, stage.exact, strict=True):
            used = est.ensemble.used[group]
            # no model of the sub-ensemble reads a sensor it leaves out; each leaves out exactly one more
            assert not used[:, failed].any() and (used.sum(1) == 7 - h).all()
            np.testing.assert_array_equal(est.ensemble.used[exact], ~failed)


@pytest.fixture(scope="module")
def neck_data():
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    from sbx_fast.envs.neck.estimator_data import static_poses

    data = static_poses(n=200)
    index = np.random.default_rng(0).permutation(len(data))
    train, test = data.subset(index[:20]), data.subset(index[20:])
    return train, test, fit_fault_tolerant(train.lengths, train.pose)


def test_the_polynomial_is_more_accurate_than_the_linear_model_on_the_simulated_neck(neck_data):
    train, test, est = neck_data
    linear = fit_regressors(train.lengths, train.pose, degree=1)
    lin_p, lin_o = pose_errors(linear.predict(test.lengths)[:, 0], test.pose)
    poly_p, poly_o = pose_errors(est.nominal.predict(test.lengths)[:, 0], test.pose)
    assert poly_p.mean() < 0.5 * lin_p.mean() and poly_o.mean() < lin_o.mean()
    assert poly_p.mean() < 2.0 and poly_o.mean() < 5.0  # mm, degrees
    nominal = estimate(est, test.lengths)
    assert not nominal.failed.any() and nominal.reliable.all()  # no false alarm on the 180 test poses


@pytest.mark.parametrize("sensor", range(8))
def test_detection_picks_the_slack_sensor_and_keeps_the_pose(neck_data, sensor: int):
    train, test, est = neck_data
    faulty = inject_faults(test.lengths, [SensorFault(sensor, "slack")])
    out = estimate(est, faulty)
    expected = np.zeros(8, bool)
    expected[sensor] = True
    assert np.mean(np.all(out.failed == expected, axis=1)) > 0.95
    handled_p, handled_o = pose_errors(out.pose, test.pose)
    nominal_p, nominal_o = pose_errors(est.nominal.predict(test.lengths)[:, 0], test.pose)
    raw_p, _ = pose_errors(est.nominal.predict(faulty)[:, 0], test.pose)
    assert np.median(handled_p) < 2.5 * np.median(nominal_p) + 0.5 and np.median(handled_o) < 2.5 * np.median(nominal_o) + 1
    assert np.median(raw_p) > 20 * np.median(handled_p)  # without the handling the estimate is lost


def test_detection_finds_two_to_four_slack_sensors(neck_data):
    train, test, est = neck_data
    rng = np.random.default_rng(7)
    for n_faults in (2, 3, 4):
        sensors = [sorted(rng.choice(8, n_faults, replace=False)) for _ in range(30)]
        found = []
        for row, chosen in zip(test.lengths[:30], sensors, strict=True):
            out = estimate(est, inject_faults(row[None], [SensorFault(int(s)) for s in chosen])[0])
            found.append(sorted(np.flatnonzero(out.failed).tolist()) == [int(s) for s in chosen])
        assert np.mean(found) > 0.85, (n_faults, np.mean(found))


def test_the_tracker_accumulates_failures_along_a_trajectory():
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    from sbx_fast.envs.neck.estimator_data import dynamic_trajectory, static_poses

    train = static_poses(n=20, seed=3)
    est = fit_fault_tolerant(train.lengths, train.pose)
    trajectory = dynamic_trajectory(n_waypoints=12, hold_steps=15)
    faults = [SensorFault(5, "slack", start=20), SensorFault(2, "slack", start=100)]
    tracker = FaultTracker(est)
    failed = []
    for reading in inject_faults(trajectory.lengths, faults):
        tracker(reading)
        failed.append(np.flatnonzero(tracker.failed).tolist())
    assert failed[19] == [] and failed[30] == [5] and failed[99] == [5] and failed[-1] == [2, 5]
    tracker.reset()
    assert not tracker.failed.any()


def test_fault_injection_slack_frozen_and_noise():
    lengths = np.tile(np.arange(8, dtype=float), (5, 1)) + np.arange(5)[:, None]
    out = inject_faults(
        lengths, [SensorFault(0, "slack", 2), SensorFault(3, "frozen", 1), SensorFault(6, "noise", 3, noise_std=0.1)]
    )
    np.testing.assert_array_equal(out[:, 0], [0, 1, 0, 0, 0])
    np.testing.assert_array_equal(out[:, 3], [3, 4, 4, 4, 4])
    np.testing.assert_array_equal(out[:3, 6], lengths[:3, 6])
    assert np.all(out[3:, 6] != lengths[3:, 6])
    np.testing.assert_array_equal(np.delete(out, [0, 3, 6], axis=1), np.delete(lengths, [0, 3, 6], axis=1))
    frozen = inject_faults(lengths, [SensorFault(1, "frozen")], frozen_values=np.full(8, -1.0))
    np.testing.assert_array_equal(frozen[:, 1], -1.0)
    with pytest.raises(ValueError, match="kind"):
        SensorFault(0, "broken")
    with pytest.raises(ValueError, match="sensor"):
        SensorFault(8)


def test_euler_to_quaternion_inverts_platform_pose_euler_and_errors_are_geodesic():
    from sbx_fast.envs.neck.task import platform_pose_euler

    rng = np.random.default_rng(0)
    euler = rng.uniform(-1.0, 1.0, size=(50, 3))
    quat = euler_to_quaternion(euler)
    back = np.array([platform_pose_euler(np.concatenate([np.zeros(3), q]))[3:] for q in quat])
    np.testing.assert_allclose(back, euler, atol=1e-12)
    pose = np.concatenate([np.zeros((50, 3)), euler], axis=1)
    moved = pose.copy()
    moved[:, 0] += 0.003
    moved[:, 5] += np.deg2rad(2.0)  # a rotation about the base's z axis (extrinsic): 2 degrees away
    position, orientation = pose_errors(moved, pose)
    np.testing.assert_allclose(position, 3.0)
    np.testing.assert_allclose(orientation, 2.0, atol=1e-9)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="readings"):
        fit_regressors(np.zeros((10, 7)), np.zeros((10, 6)))
    lengths, poses = _quadratic_data(20, seed=0)
    with pytest.raises(ValueError, match="max_failures"):
        fit_fault_tolerant(lengths, poses, max_failures=6)
    est = fit_fault_tolerant(lengths, poses, max_failures=1)
    with pytest.raises(ValueError, match="pose_from"):
        estimate(est, lengths[0], pose_from="best")


# --- the env option: the pose from the estimator, faulty sensors, the thesis' 4-D goal ------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(pose_source="estimator"),
        dict(pose_source="estimator", goal_conditioned=True),
        dict(thesis_observation=True),
        dict(thesis_observation=True, goal_conditioned=True, pose_source="estimator", sensor_faults=2),
    ],
    ids=["estimator", "estimator-goal", "thesis", "thesis-goal-estimator-faults"],
)
def test_sensed_neck_passes_the_env_checkers(kwargs):
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.common.env_checker import check_env
    from sbx_fast.envs.neck.sensed_env import SensedNeckEnv, SensedNeckGoalEnv

    env = gym.make("sbx_fast/TendonNeck-v0", **kwargs)
    goal = kwargs.get("goal_conditioned", False)
    assert isinstance(env.unwrapped, SensedNeckGoalEnv if goal else SensedNeckEnv)
    check_env(env.unwrapped)
    gymnasium_check_env(env.unwrapped, skip_render_check=True)
    size = 4 if kwargs.get("thesis_observation") else 7
    if goal:
        assert env.observation_space["desired_goal"].shape == (size,)
        assert env.observation_space["observation"].shape == ((12,) if size == 4 else (19,))
    else:
        assert env.observation_space.shape == ((16,) if size == 4 else (26,))


def test_the_estimated_pose_is_observed_and_the_true_pose_stays_in_info():
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    from sbx_fast.envs.neck.sensed_env import SensedNeckGoalEnv

    env = SensedNeckGoalEnv(pose_source="estimator")
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
    true_goal = env.task.goal(np, env._pose())
    assert not np.allclose(obs["achieved_goal"], true_goal, atol=1e-6)  # not the simulator's pose ...
    np.testing.assert_allclose(obs["achieved_goal"][:3], true_goal[:3], atol=0.5)  # ... but close to it (cm)
    assert abs(info["true_position_error"] - info["position_error"]) < 0.005
    assert abs(info["true_orientation_error"] - info["orientation_error"]) < np.deg2rad(8)
    np.testing.assert_allclose(reward, env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info), rtol=1e-5)


def test_a_slack_sensor_in_the_env_is_found_and_masked():
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    from sbx_fast.envs.neck.sensed_env import SensedNeckEnv

    faulty = SensedNeckEnv(pose_source="estimator", sensor_faults=[SensorFault(6, "slack", start=5)])
    blind = SensedNeckEnv(
        pose_source="estimator", sensor_faults=[SensorFault(6, "slack", start=5)], estimator={"fault_tolerant": False}
    )
    for env in (faulty, blind):
        env.reset(seed=2)
        for _ in range(15):
            obs, _, _, _, info = env.step(np.zeros(4, np.float32))
        env.info = info
    assert faulty.info["failed_sensors"].tolist() == [6]
    assert abs(faulty.info["position_error"] - faulty.info["true_position_error"]) < 0.005
    assert abs(blind.info["position_error"] - blind.info["true_position_error"]) > 0.02  # lost without the handling


def test_the_thesis_goal_is_the_euler_angles_and_the_height():
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    from sbx_fast.envs.neck.sensed_env import SensedNeckEnv
    from sbx_fast.envs.neck.task import platform_pose_euler

    env = SensedNeckEnv(thesis_observation=True)
    obs, info = env.reset(seed=3)
    euler = platform_pose_euler(env._pose())
    np.testing.assert_allclose(obs[8:11], euler[3:6], atol=1e-6)
    np.testing.assert_allclose(obs[11], 100 * (euler[2] - env.poses.neutral_pose[2]), atol=1e-5)
    target = platform_pose_euler(env._target)
    np.testing.assert_allclose(obs[12:15], target[3:6], atol=1e-6)
    np.testing.assert_allclose(info["position_error"], abs(euler[2] - target[2]), atol=1e-6)
    with pytest.raises(ValueError, match="pose_source"):
        SensedNeckEnv(pose_source="camera")


# --- the feedforward controller and the residual neck ----------------------------------------------------


def test_the_inverse_models_are_exact_on_linear_data():
    from sbx_fast.envs.neck.feedforward import fit_inverse, invert_linear_estimator

    rng = np.random.default_rng(0)
    forces = rng.uniform(10, 40, size=(20, 4))
    g = rng.standard_normal((4, 6)) * 0.01
    poses = 0.1 + (forces - 25) @ g
    lengths = 0.12 + (forces - 25) @ rng.standard_normal((4, 8)) * 1e-3
    for inverse in (fit_inverse(poses, forces, ridge=0.0), invert_linear_estimator(lengths, poses, forces, ridge=0.0)):
        np.testing.assert_allclose(inverse.forces(poses), forces, atol=1e-6)


def test_feedforward_alone_reaches_some_targets_and_is_the_zero_residual():
    pytest.importorskip("mujoco", reason="the neck needs the mujoco extra")
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.common.env_checker import check_env
    from sbx_fast.envs.neck.estimator_data import static_poses
    from sbx_fast.envs.neck.feedforward import FeedforwardController, fit_inverse
    from sbx_fast.envs.residual import ResidualAction

    data = static_poses(n=20, seed=1)
    controller = FeedforwardController(fit_inverse(data.pose, data.forces))
    plain = gym.make("sbx_fast/TendonNeck-v0")
    residual = ResidualAction(gym.make("sbx_fast/TendonNeck-v0"), controller)
    check_env(residual)
    assert residual.observation_space.shape == (30,)
    successes = 0
    for episode in range(6):
        obs, _ = plain.reset(seed=100 + episode)
        r_obs, _ = residual.reset(seed=100 + episode)
        done = False
        while not done:
            action = controller(obs, plain)
            np.testing.assert_allclose(r_obs[26:], action, atol=1e-6)  # the base action is observed
            obs, _, terminated, truncated, info = plain.step(action.astype(np.float32))
            r_obs, _, r_terminated, _, r_info = residual.step(np.zeros(4, np.float32))
            np.testing.assert_allclose(r_info["forces"], info["forces"])
            done = terminated or truncated
        successes += int(info["is_success"])
    assert successes >= 2  # about 60% of the targets on 200 episodes (bench/neck.py estimator)
