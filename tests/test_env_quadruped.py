"""The elastic quadruped on CPU MuJoCo: API conformance and physics sanity (series elastic legs that behave)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the elastic robots need the mujoco extra: pip install -e '.[mujoco]'")

import sbx_fast.envs  # noqa: E402,F401  (registers the gymnasium ids)
from sbx_fast.common.env_checker import check_env  # noqa: E402
from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv  # noqa: E402
from sbx_fast.envs.quadruped.model import JOINT_NAMES, QuadrupedConfig, make_xml  # noqa: E402
from sbx_fast.envs.quadruped.task import QuadrupedTask  # noqa: E402

STANCE = np.zeros(8)  # action 0: the motors at the standing pose


@pytest.mark.parametrize("env_id", ["sbx_fast/ElasticQuadruped-v0", "sbx_fast/ElasticQuadrupedPronk-v0"])
def test_passes_gymnasium_and_our_env_checkers(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env

    env = gym.make(env_id)
    gymnasium_check_env(env.unwrapped, skip_render_check=True)
    check_env(env.unwrapped)
    assert env.observation_space.shape == (42,) and env.action_space.shape == (8,)


def test_model_parameters() -> None:
    config = QuadrupedConfig()
    model = mujoco.MjModel.from_xml_string(make_xml(config))
    assert model.body_mass.sum() == pytest.approx(3.1, abs=1e-9)  # cat-sized, about 3.1 kg
    assert model.opt.timestep * config.n_substeps == pytest.approx(1 / 60, rel=1e-12)  # substeps divide 60 Hz
    heavy = QuadrupedConfig(spring_stiffness=3.1, extra_mass=1.4)  # the thesis's modified robot
    model = mujoco.MjModel.from_xml_string(make_xml(heavy))
    assert model.body_mass.sum() == pytest.approx(4.5, abs=1e-9)
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], 3.1)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -3.1)
    with pytest.raises(ValueError, match="spring_stiffness"):
        QuadrupedConfig(spring_stiffness=0.0)
    with pytest.raises(TypeError, match="Unknown quadruped env arguments"):
        ElasticQuadrupedEnv(stifness=3.0)


def _contact_joint_torques(env: ElasticQuadrupedEnv) -> tuple[np.ndarray, float]:
    """Generalized forces of the floor's contact forces on the legs' joints, and the total normal force."""
    m, d = env.model, env.data
    torques, normal = np.zeros(m.nv), 0.0
    for i in range(d.ncon):
        contact = d.contact[i]
        local = np.zeros(6)
        mujoco.mj_contactForce(m, d, i, local)
        frame = contact.frame.reshape(3, 3)  # rows: normal, tangents (world frame)
        force = frame.T @ local[:3]  # world-frame force on geom2's side, from geom1
        normal += local[0]
        for geom, sign in ((contact.geom1, -1.0), (contact.geom2, 1.0)):
            body = m.geom_bodyid[geom]
            if body == 0:
                continue
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, None, contact.pos, body)
            torques += sign * jacp.T @ force
    return torques[6:], normal


def test_standing_robot_settles_and_its_springs_carry_its_weight() -> None:
    env = ElasticQuadrupedEnv(reset_noise_scale=0.0)
    env.reset(seed=0)
    for _ in range(120):  # 2 s with the motors held at the stance
        env.step(STANCE)
    d, m = env.data, env.model
    assert np.abs(d.qvel[6:]).max() < 5e-3  # joints at rest (rad/s)
    assert np.linalg.norm(d.qvel[0:3]) < 2e-3  # trunk at rest (m/s)
    mujoco.mj_forward(m, d)
    weight = m.body_mass.sum() * 9.81
    contact_torques, normal = _contact_joint_torques(env)
    assert normal == pytest.approx(weight, rel=0.02)  # the feet carry the robot
    spring = d.actuator_force  # k (theta - q), one per joint
    np.testing.assert_allclose(spring, env.task.config.spring_stiffness * (d.act - d.qpos[7:15]), atol=1e-9)
    # static balance at every joint: spring torque + floor reaction = gravity (measured residual ~1e-4 Nm)
    gravity = d.qfrc_bias[6:]  # at rest the bias force is gravity alone
    np.testing.assert_allclose(spring + contact_torques, gravity, atol=5e-3)
    knees = [JOINT_NAMES.index(f"{leg}_knee") for leg in ("fl", "fr", "hl", "hr")]
    assert np.abs(spring[knees]).min() > 0.15  # the knee springs are loaded (Nm)...
    deflection = d.act - d.qpos[7:15]
    assert np.abs(deflection[knees]).min() > 0.05  # ... and visibly deflected (rad)


def _hanging_leg(config: QuadrupedConfig) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(make_xml(config, fixed_base=True))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_step(model, data, nstep=480)  # let the legs hang still
    return model, data


def test_series_elastic_joint_lags_the_motor_and_overshoots() -> None:
    config = QuadrupedConfig()
    task = QuadrupedTask(config=config)
    model, data = _hanging_leg(config)
    knee = JOINT_NAMES.index("fl_knee")
    start = data.act[knee]
    action = np.zeros(8)
    action[knee] = 0.75  # 0.6 rad above the stance: 0.15 s at the 4 rad/s cap
    target = task.desired_motor_angles(np, action)[knee]
    motor, joint = [], []
    for _ in range(60):  # 1 s
        data.ctrl[:] = task.motor_velocity_command(np, action, data.act)
        for _ in range(config.n_substeps):
            mujoco.mj_step(model, data)
            motor.append(data.act[knee])
            joint.append(data.qpos[knee])
    motor, joint, dt = np.array(motor), np.array(joint), model.opt.timestep
    moving = (motor - start) < 0.99 * (target - start)
    # the motor ramps at the speed cap and arrives after (target - start) / cap seconds
    assert moving.sum() * dt == pytest.approx((target - start) / config.motor_speed_limit, abs=2 * dt)
    lag = motor - joint
    assert (lag[moving][10:] > 0).all()  # while the motor turns, the joint trails behind it...
    assert lag[moving].max() > 0.05  # ... by a visible angle (rad)
    final = joint[-1]
    assert abs(final - target) < 0.01  # and then settles where the motor stopped (less a little sag)
    assert joint.max() - final > 0.02  # after overshooting it: the spring and the leg's inertia ring
    assert np.abs(np.diff(joint[-60:])).max() < 1e-4


@pytest.mark.parametrize("cap", [4.0, 2.0])
def test_motor_speed_never_exceeds_the_cap(cap: float) -> None:
    env = ElasticQuadrupedEnv(motor_speed_limit=cap)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    dt = env.model.opt.timestep
    for step in range(60):
        action = rng.choice([-1.0, 1.0], size=8) if step % 2 else rng.uniform(-1, 1, 8)
        before = env.data.act.copy()
        for _ in range(env.task.config.n_substeps):
            motor = env.data.act.copy()
            env.data.ctrl[:] = 1e3 * np.sign(rng.standard_normal(8))  # even a wild command is capped by MuJoCo
            mujoco.mj_step(env.model, env.data)
            assert np.abs(env.data.act - motor).max() <= cap * dt * (1 + 1e-9)
        env.data.act[:] = before
        _, _, terminated, _, info = env.step(action)
        assert np.abs(info["motor_velocity"]).max() <= cap
        assert np.abs(env.data.act - before).max() <= cap * env.task.config.control_dt * (1 + 1e-9)
        if terminated:
            env.reset()


def test_trot_reward_is_the_forward_speed_of_the_step() -> None:
    env = ElasticQuadrupedEnv()
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    x = env.data.qpos[0]
    for _ in range(20):
        _, reward, _, _, info = env.step(rng.uniform(-1, 1, 8))
        assert reward == pytest.approx((info["x_position"] - x) * 60.0, rel=1e-9, abs=1e-12)
        x = info["x_position"]


def test_pronk_reward_terms() -> None:
    env = ElasticQuadrupedEnv(task="pronk")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(STANCE)
    w1, w2, w3 = env.task.pronk_weights
    assert reward == pytest.approx(w1 * info["z_speed"] - info["rotation_cost"] - info["drift_cost"])
    # drift from where the episode started is penalized
    state = env.get_sim_state()
    state["origin"] = state["qpos"][0:2] + np.array([0.1, 0.0])
    env.set_sim_state(state)
    _, _, _, _, info = env.step(STANCE)
    assert info["drift_cost"] == pytest.approx(w3 * 0.01, rel=0.05)


def test_falling_terminates_and_the_time_limit_truncates() -> None:
    env = ElasticQuadrupedEnv(episode_seconds=0.1)
    env.reset(seed=0)
    for step in range(1, 7):
        _, _, terminated, truncated, _ = env.step(STANCE)
        assert not terminated
        assert truncated == (step == 6)  # 0.1 s at 60 Hz
    env = ElasticQuadrupedEnv()
    env.reset(seed=0)
    state = env.get_sim_state()
    state["qpos"][3:7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    state["qpos"][2] = 0.2
    env.set_sim_state(state)
    _, _, terminated, truncated, _ = env.step(STANCE)
    assert terminated and not truncated
    env.reset(seed=0)
    state = env.get_sim_state()
    state["qpos"][2] = 0.05  # trunk too low
    env.set_sim_state(state)
    _, _, terminated, truncated, _ = env.step(STANCE)
    assert terminated and not truncated


def _rollout(env: ElasticQuadrupedEnv, seed: int, n: int = 10) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(n):
        out.append(env.step(rng.uniform(-1, 1, 8))[0])
    return np.array(out)


def test_seeding_reproduces_episodes() -> None:
    options = dict(obs_noise_std=0.01, randomization=dict(stiffness=(0.8, 1.2), mass=(0.9, 1.1), friction=(0.5, 1.5)))
    a = _rollout(ElasticQuadrupedEnv(**options), seed=7)
    b = _rollout(ElasticQuadrupedEnv(**options), seed=7)
    c = _rollout(ElasticQuadrupedEnv(**options), seed=8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_sim_to_real_options() -> None:
    # sensor noise
    clean, _ = ElasticQuadrupedEnv().reset(seed=0)
    noisy, _ = ElasticQuadrupedEnv(obs_noise_std=0.05).reset(seed=0)
    assert 0.01 < np.std(noisy - clean) < 0.1
    # action latency of k control steps: the first k steps still apply the stance
    delayed = ElasticQuadrupedEnv(action_latency=2)
    prompt = ElasticQuadrupedEnv()
    delayed.reset(seed=0)
    prompt.reset(seed=0)
    push = np.full(8, 0.5)
    commands = [delayed.step(push)[4]["motor_velocity"] for _ in range(3)]
    np.testing.assert_allclose(commands[0], prompt.step(STANCE)[4]["motor_velocity"])
    assert np.abs(commands[2]).max() > np.abs(commands[1]).max() + 1.0
    # randomized stiffness, masses and friction: drawn per episode within their ranges
    env = ElasticQuadrupedEnv(randomization=dict(stiffness=(0.5, 0.6), mass=(1.2, 1.3), friction=(0.3, 0.4)))
    seen = set()
    for seed in range(3):
        env.reset(seed=seed)
        k = env.spring_stiffness
        assert np.all((k >= 0.5 * 2.75) & (k <= 0.6 * 2.75)) and np.ptp(k) == 0
        assert 1.2 * 3.1 <= env.model.body_mass.sum() <= 1.3 * 3.1
        assert 0.3 <= env.model.geom_friction[0, 0] <= 0.4
        seen.add(round(float(k[0]), 6))
    assert len(seen) == 3


def test_quadruped_metrics_speed_falls_and_return() -> None:
    from sbx_fast.envs.metrics import evaluate_quadruped

    env = ElasticQuadrupedEnv(episode_seconds=0.5)
    standing = evaluate_quadruped(env, lambda obs: np.zeros(8), n_episodes=2)
    assert standing.fall_fraction == 0.0 and standing.mean_seconds == pytest.approx(0.5)
    assert abs(standing.mean_speed) < 0.05 and standing.n_episodes == 2
    # the trot reward is each step's forward speed, so the return is the mean speed times the number of steps
    assert standing.mean_return == pytest.approx(standing.mean_speed * 30, abs=1e-6)
    # a robot put upside down at every reset falls at its first step: the fall counts, the episode is one step

    class UpsideDown(gym.Wrapper):
        def reset(self, **kwargs):
            super().reset(**kwargs)
            state = self.env.unwrapped.get_sim_state()
            state["qpos"][3:7] = [0.0, 1.0, 0.0, 0.0]
            self.env.unwrapped.set_sim_state(state)
            return self.env.unwrapped._observation(), {}

    fallen = evaluate_quadruped(UpsideDown(ElasticQuadrupedEnv()), lambda obs: np.zeros(8), n_episodes=2)
    assert fallen.fall_fraction == 1.0 and fallen.mean_seconds == pytest.approx(1 / 60)


def test_info_has_the_spring_metrics_inputs() -> None:
    from sbx_fast.envs.metrics import spring_energy

    env = ElasticQuadrupedEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(8, 0.5))
    d = env.data
    np.testing.assert_array_equal(info["joint_velocity"], d.qvel[6:14])
    assert info["spring_energy"] == pytest.approx(spring_energy(env.spring_stiffness, d.act, d.qpos[7:15]))
    assert info["spring_energy"] > 0
