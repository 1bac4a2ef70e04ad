"""The quadruped model closer to the robot (issue 23 part 1): servo torque limit, joint ranges, norbert's off-centre
payload; and the spring-use metrics of thesis 6.2.3 (eq. 6.6, energies)."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the elastic robots need the mujoco extra: pip install -e '.[mujoco]'")

from sbx_fast.envs.metrics import (  # noqa: E402
    gravitational_energy,
    kinetic_energy,
    record_quadruped,
    spring_energy,
    spring_use_ratio,
)
from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv  # noqa: E402
from sbx_fast.envs.quadruped.model import QuadrupedConfig, make_xml, norbert  # noqa: E402


def test_spring_torque_never_exceeds_the_servo_limit() -> None:
    env = ElasticQuadrupedEnv(motor_torque_limit=0.6)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    peak = 0.0
    for step in range(90):
        _, _, terminated, _, _ = env.step(rng.choice([-1.0, 1.0], size=8))
        mujoco.mj_forward(env.model, env.data)  # the actuator forces of the state reached
        force = env.data.actuator_force
        peak = max(peak, np.abs(force).max())
        # the torque is the spring's, clipped at the limit
        spring = env.spring_stiffness * (env.data.act - env.data.qpos[7:15])
        np.testing.assert_allclose(force, np.clip(spring, -0.6, 0.6), atol=1e-12)
        if terminated:
            env.reset(seed=step)
    assert peak == pytest.approx(0.6)  # bang-bang commands reach it
    unlimited = mujoco.MjModel.from_xml_string(make_xml(QuadrupedConfig(motor_torque_limit=None)))
    assert not unlimited.actuator_forcelimited.any()
    with pytest.raises(ValueError, match="motor_torque_limit"):
        QuadrupedConfig(motor_torque_limit=0.0)


def test_joint_ranges_mirror_front_to_hind_and_hold() -> None:
    config = QuadrupedConfig()
    model = mujoco.MjModel.from_xml_string(make_xml(config))
    ranges = model.jnt_range[1:]  # joint 0 is the free joint
    np.testing.assert_allclose(ranges[0], config.hip_joint_range)
    np.testing.assert_allclose(ranges[1], config.knee_joint_range)
    np.testing.assert_allclose(ranges[4], [-config.hip_joint_range[1], -config.hip_joint_range[0]])
    assert all(lo <= s <= hi for (lo, hi), s in zip(ranges, config.stance, strict=True))
    # the motor range fits inside the joint range (the springs swing further than the motors turn)
    motor_low, motor_high = config.stance - config.motor_half_range, config.stance + config.motor_half_range
    assert (ranges[:, 0] <= motor_low + 1e-9).all() and (motor_high <= ranges[:, 1] + 1e-9).all()
    free = mujoco.MjModel.from_xml_string(make_xml(QuadrupedConfig(hip_joint_range=None, knee_joint_range=None)))
    assert not free.jnt_limited[1:].any()
    with pytest.raises(ValueError, match="knee_joint_range"):
        QuadrupedConfig(knee_joint_range=(0.0, 1.0))  # the stance knee (-1) outside it


def test_norbert_is_heavier_stiffer_and_off_centre() -> None:
    config = norbert()
    assert config.spring_stiffness == 3.1 and config.total_mass == pytest.approx(4.5)
    env = ElasticQuadrupedEnv(config=config)
    env.reset(seed=0)
    mujoco.mj_forward(env.model, env.data)
    com = env.data.subtree_com[1] - env.data.xpos[1]  # the robot's centre of mass relative to the trunk's
    nominal = ElasticQuadrupedEnv()
    nominal.reset(seed=0)
    mujoco.mj_forward(nominal.model, nominal.data)
    nominal_com = nominal.data.subtree_com[1] - nominal.data.xpos[1]
    assert com[0] - nominal_com[0] > 0.005 and com[1] - nominal_com[1] > 0.001  # shifted forward and to the left
    for _ in range(60):  # and it stands on its stiffer springs
        _, _, terminated, _, _ = env.step(np.zeros(8))
        assert not terminated


def test_spring_use_ratio_and_energies() -> None:
    t = np.linspace(0, 1, 101)[:, None]
    motor = np.hstack([np.sin(6 * t), 2 * np.cos(6 * t), np.zeros_like(t)])
    joint = np.hstack([1.8 * np.sin(6 * t - 0.3), 2 * np.cos(6 * t), np.ones_like(t)])
    ratio = spring_use_ratio(joint, motor)
    np.testing.assert_allclose(ratio[:2], [1.8, 1.0], rtol=1e-3)
    assert np.isnan(ratio[2])  # a motor that never moved
    assert spring_energy(2.0, [[0.5, 0.1]], [[0.0, 0.1]])[0] == pytest.approx(0.25)
    assert kinetic_energy(2.0, [3.0, 4.0, 0.0]) == pytest.approx(25.0)
    assert gravitational_energy(2.0, 0.5, 10.0) == pytest.approx(10.0)


def test_record_quadruped_trajectory() -> None:
    from sbx_fast.oscillators import OscillatorPolicy

    env = ElasticQuadrupedEnv()
    policy = OscillatorPolicy.for_env(env)
    trajectory = record_quadruped(env, policy, seed=0, max_steps=120)
    assert trajectory.joint_velocities.shape == (120, 8) and trajectory.spring.shape == (120,)
    mass = env.model.body_mass.sum()
    np.testing.assert_allclose(trajectory.gravitational, mass * 9.81 * trajectory.com_position[:, 2])
    np.testing.assert_allclose(
        np.diff(trajectory.com_position[:, 0]).sum() * 60 / 119, trajectory.com_velocity[1:, 0].mean(), atol=0.05
    )
    assert 1.0 < trajectory.mean_spring_use_ratio < 5.0  # the springs outrun the motors (measured 2.0)
    assert np.abs(trajectory.motor_velocities).max() <= env.task.config.motor_speed_limit
    assert 0.0 < trajectory.continuity_cost < 100.0
    assert not trajectory.fell
