"""Open-loop oscillators (thesis eq. 6.1-6.4): kinematics, phase dynamics, the policy's predict and save/load."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sbx_fast.envs.quadruped.model import QuadrupedConfig, norbert
from sbx_fast.oscillators import GAITS, JointSpaceOscillator, OscillatorPolicy, TaskSpaceOscillator
from sbx_fast.oscillators.kinematics import forward_kinematics, inverse_kinematics
from sbx_fast.oscillators.phase import advance_phase, in_swing
from sbx_fast.oscillators.policy import load_oscillator_policy

L = 0.08


def test_inverse_kinematics_inverts_forward_kinematics() -> None:
    rng = np.random.default_rng(0)
    # targets inside the reachable annulus, in front of and behind the hip, below it
    r = rng.uniform(0.2, 0.95, 200) * 2 * L
    angle = rng.uniform(-1.0, 1.0, 200)
    x, z = r * np.sin(angle), -r * np.cos(angle)
    for sign in (-1.0, 1.0):
        hip, knee = inverse_kinematics(np, x, z, L, sign)
        assert (np.sign(knee) == sign).all()  # the requested branch: front knees back, hind knees forward
        fx, fz = forward_kinematics(np, hip, knee, L)
        np.testing.assert_allclose(fx, x, atol=1e-12)
        np.testing.assert_allclose(fz, z, atol=1e-12)
    # and angles -> foot -> the same angles on their branch
    hip, knee = rng.uniform(-1.0, 1.0, 50), -rng.uniform(0.2, 2.5, 50)
    ih, ik = inverse_kinematics(np, *forward_kinematics(np, hip, knee, L), L, -1.0)
    np.testing.assert_allclose(ih, hip, atol=1e-9)
    np.testing.assert_allclose(ik, knee, atol=1e-9)


def test_inverse_kinematics_of_the_standing_pose_and_out_of_reach_targets() -> None:
    c = QuadrupedConfig()
    x, z = forward_kinematics(np, c.stance_hip, c.stance_knee, c.segment_length)
    assert x == pytest.approx(0.0, abs=1e-12)  # the stance puts the foot under the hip
    osc = TaskSpaceOscillator()
    joints = osc.joint_targets(np, np.zeros(4), np.full(4, z))
    np.testing.assert_allclose(joints, c.stance, atol=1e-12)  # hind legs mirror the front ones
    hip, knee = inverse_kinematics(np, np.array([0.0, 0.5]), np.array([-0.5, 0.0]), L, -1.0)
    assert np.isfinite(hip).all() and np.isfinite(knee).all()  # out of reach: stretched, finite


def test_phase_rate_switches_between_swing_and_stance() -> None:
    swing, stance, dt = 2.0, 6.0, 1e-4
    psi, phi = np.zeros(1), np.zeros(1)
    # one step: the rate is the swing's where sin(psi + phi) > 0, else the stance's
    assert advance_phase(np, np.array([1.0]), phi, swing, stance, 0.01)[0] == pytest.approx(1.0 + 0.01 * swing)
    assert advance_phase(np, np.array([4.0]), phi, swing, stance, 0.01)[0] == pytest.approx(4.0 + 0.01 * stance)
    assert advance_phase(np, np.array([4.0]), np.array([math.pi]), swing, stance, 0.01)[0] == pytest.approx(4.0 + 0.01 * swing)
    # over one cycle (until the phase wraps around): pi / omega seconds in each half
    t_swing = t_stance = 0.0
    psi = np.array([1e-9])
    while True:
        swinging = in_swing(np, psi, phi)[0]
        nxt = advance_phase(np, psi, phi, swing, stance, dt)
        t_swing, t_stance = (t_swing + dt, t_stance) if swinging else (t_swing, t_stance + dt)
        if nxt[0] < psi[0]:
            break
        psi = nxt
    assert t_swing == pytest.approx(math.pi / swing, abs=2 * dt)
    assert t_stance == pytest.approx(math.pi / stance, abs=2 * dt)
    assert 0.0 <= psi[0] < 2 * math.pi  # kept on the circle


def test_joint_space_variants_of_eq_6_2() -> None:
    n = 3
    counts = {"full": 2 + 3 * n, "no_swing": 1 + 3 * n, "no_phase": 2 + 2 * n, "neither": 1 + 2 * n}
    for variant, count in counts.items():
        osc = JointSpaceOscillator(n_joints=n, variant=variant)
        assert osc.n_params == count == len(osc.bounds) == len(osc.defaults)
    # eq. 6.1 written out
    osc = JointSpaceOscillator(n_joints=2)
    params = osc.check_params({"omega_swing": 3.0, "omega_stance": 5.0, "a_0": 0.5, "a_1": 0.2, "b_0": 0.1, "b_1": -0.1,
                               "phi_0": 0.3, "phi_1": 2.0})  # fmt: skip
    psi = np.array([0.4, 1.7])
    expected = np.array([0.5 * np.sin(0.7) + 0.1, 0.2 * np.sin(3.7) - 0.1])
    np.testing.assert_allclose(osc.action(np, params, psi), expected)
    rates = np.where(np.sin(psi + [0.3, 2.0]) > 0, 3.0, 5.0)
    np.testing.assert_allclose(osc.advance(np, params, psi, 0.01), psi + 0.01 * rates)
    # no omega_swing: a_i sin(omega t + phi_i) + b_i, one frequency at every phase
    osc = JointSpaceOscillator(n_joints=1, variant="no_swing")
    p = np.array([2.0, 0.5, 0.0, 1.0])
    psi = np.zeros(1)
    for step in range(100):
        np.testing.assert_allclose(osc.action(np, p, psi), 0.5 * np.sin(2.0 * step * 0.01 + 1.0), atol=1e-12)
        psi = osc.advance(np, p, psi, 0.01)
    with pytest.raises(ValueError, match="variant"):
        JointSpaceOscillator(n_joints=2, variant="half")
    with pytest.raises(ValueError, match="takes 8 parameters"):
        JointSpaceOscillator(n_joints=2).check_params(np.zeros(3))
    with pytest.raises(ValueError, match="missing"):
        JointSpaceOscillator(n_joints=1).check_params({"omega_swing": 1.0})


def test_task_space_foot_trajectory_is_eq_6_3() -> None:
    osc = TaskSpaceOscillator(gait="trot")
    dx, clear, pen = 0.03, 0.02, 0.01
    params = np.array([dx, clear, pen, 10.0, 12.0])
    x0, z0 = osc.nominal_foot
    for theta, ex, ez in ((0.0, -dx, 0.0), (math.pi / 2, 0.0, clear), (math.pi, dx, 0.0), (1.5 * math.pi, 0.0, -pen)):
        x, z = osc.foot_targets(np, params, np.full(4, theta) - np.array(GAITS["trot"]))
        np.testing.assert_allclose(x, x0 + ex, atol=1e-12)
        np.testing.assert_allclose(z, z0 + ez, atol=1e-12)
    # swing (lifted) moves the foot forward, stance backward: a positive step walks forward
    a, b = (osc.foot_targets(np, params, np.full(4, t) - np.array(GAITS["trot"]))[0][0] for t in (0.4, 0.5))
    assert b > a
    # trot: the diagonals in phase, the pairs half a period apart
    x, z = osc.foot_targets(np, params, np.full(4, 1.0))
    assert x[0] == pytest.approx(x[3]) and x[1] == pytest.approx(x[2]) and x[0] != pytest.approx(x[1])
    assert TaskSpaceOscillator(learn_phase_shifts=True).n_params == 9
    # a fixed step length leaves the parameters (the thesis's pronk: 0)
    fixed = TaskSpaceOscillator(gait="pronk", step_length=0.0, learn_phase_shifts=True)
    assert fixed.param_names == ("dz_clear", "dz_pen", "omega_swing", "omega_stance", "phi_0", "phi_1", "phi_2", "phi_3")
    p = fixed.unpack(np, fixed.defaults)
    assert p["dx_len"] == 0.0 and p["dz_clear"] == fixed.defaults[0]
    np.testing.assert_allclose(fixed.foot_targets(np, fixed.defaults, np.full(4, 0.7))[0], fixed.nominal_foot[0])
    action = osc.action(np, params, np.full(4, 0.3))
    assert action.shape == (8,) and np.abs(action).max() <= 1.0


def test_numpy_and_jax_compute_the_same_actions() -> None:
    jax = pytest.importorskip("jax")
    jnp = jax.numpy
    for osc in (TaskSpaceOscillator(), JointSpaceOscillator.for_quadruped(), TaskSpaceOscillator(learn_phase_shifts=True)):
        psi = np.linspace(0.0, 6.0, osc.n_oscillators)
        p = osc.defaults
        action, advance = jax.jit(lambda p, psi, o=osc: (o.action(jnp, p, psi), o.advance(jnp, p, psi, 1 / 60)))(p, psi)
        np.testing.assert_allclose(np.asarray(action), osc.action(np, p, psi), atol=1e-5)
        np.testing.assert_allclose(np.asarray(advance), osc.advance(np, p, psi, 1 / 60), atol=1e-5)


def test_predict_keeps_the_phases_in_state_and_restarts_them_at_episode_starts() -> None:
    policy = OscillatorPolicy(TaskSpaceOscillator())
    obs = np.zeros((2, 42), np.float32)
    a0, state = policy.predict(obs, state=None, episode_start=np.ones(2, bool))
    assert a0.shape == (2, 8) and state.shape == (2, 4) and a0.dtype == np.float32
    a1, state = policy.predict(obs, state=state, episode_start=np.zeros(2, bool))
    assert not np.allclose(a0, a1)
    a2, state2 = policy.predict(obs, state=state, episode_start=np.array([True, False]))
    np.testing.assert_allclose(a2[0], a0[0])  # env 0 restarted
    assert not np.allclose(a2[1], a0[1])
    # without state: phases kept inside, reset() starts them over
    single = [policy.predict(np.zeros(42))[0] for _ in range(3)]
    np.testing.assert_allclose(single[0], a0[0])
    np.testing.assert_allclose(single[1], a1[0])
    policy.reset()
    np.testing.assert_allclose(policy(np.zeros(42)), a0[0])


def test_save_and_load_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(1)
    policies = [
        OscillatorPolicy(TaskSpaceOscillator(gait="pronk", config=norbert(), learn_phase_shifts=True), dt=1 / 30),
        OscillatorPolicy(JointSpaceOscillator(n_joints=6, variant="no_phase", low=-0.4, high=0.4)),
        OscillatorPolicy(JointSpaceOscillator.for_quadruped(variant="no_swing")),
    ]
    for i, policy in enumerate(policies):
        low, high = policy.oscillator.bounds.T
        policy.params = rng.uniform(low, high)
        path = tmp_path / f"policy_{i}.json"
        policy.save(path)
        json.loads(path.read_text())  # plain JSON
        loaded = OscillatorPolicy.load(path)
        assert loaded.oscillator == policy.oscillator and loaded.dt == policy.dt
        np.testing.assert_array_equal(loaded.params, policy.params)
        starts = np.array([True])
        a, s = policy.predict(np.zeros((1, 1)), None, starts)
        b, t = loaded.predict(np.zeros((1, 1)), None, starts)
        for _ in range(20):
            np.testing.assert_array_equal(a, b)
            a, s = policy.predict(np.zeros((1, 1)), s, ~starts)
            b, t = loaded.predict(np.zeros((1, 1)), t, ~starts)
    (tmp_path / "other.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="not an oscillator policy"):
        load_oscillator_policy(tmp_path / "other.json")
    (tmp_path / "garbage.json").write_bytes(b"\x80\x04pickle")
    with pytest.raises(ValueError, match="not an oscillator policy"):
        load_oscillator_policy(tmp_path / "garbage.json")


def test_hand_tuned_oscillators_walk_and_evaluate_policy_runs_them() -> None:
    pytest.importorskip("mujoco", reason="the quadruped needs the mujoco extra")
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.common.evaluation import evaluate_policy
    from sbx_fast.common.vec_env import DummyVecEnv
    from sbx_fast.envs.metrics import evaluate_quadruped

    env = gym.make("sbx_fast/ElasticQuadruped-v0")
    speeds = {}
    for kind in ("task_space", "joint_space"):
        policy = OscillatorPolicy.for_env(env, kind=kind)
        result = evaluate_quadruped(env, policy, n_episodes=1)
        speeds[kind] = result.mean_speed
        assert result.fall_fraction == 0.0
    assert speeds["task_space"] > 0.15 and speeds["joint_space"] > 0.1  # measured 0.24 and 0.18 m/s (seed 100)
    vec_env = DummyVecEnv([lambda: gym.make("sbx_fast/ElasticQuadruped-v0", episode_seconds=1.0)] * 2)
    mean, _ = evaluate_policy(OscillatorPolicy.for_env(vec_env.envs[0]), vec_env, n_eval_episodes=2, warn=False)
    assert mean > 0.1 * 60  # the return is the sum of per-step speeds: > 0.1 m/s over 60 steps
    pronk = OscillatorPolicy.for_env(gym.make("sbx_fast/ElasticQuadrupedPronk-v0"))
    assert pronk.oscillator.gait == "pronk" and pronk.oscillator.step_length == 0.0 and pronk.params.shape == (4,)
    with pytest.raises(ValueError, match="joint_space"):
        OscillatorPolicy.for_env(gym.make("Pendulum-v1"), kind="task_space")
    assert OscillatorPolicy.for_env(gym.make("Pendulum-v1"), kind="joint_space").oscillator.high == 2.0


def test_oscillators_plus_rl_adds_foot_offsets_before_the_inverse_kinematics() -> None:
    pytest.importorskip("mujoco", reason="the quadruped needs the mujoco extra")
    from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv
    from sbx_fast.oscillators.residual import oscillators_plus_rl

    policy = OscillatorPolicy.for_env(ElasticQuadrupedEnv())
    env = oscillators_plus_rl(ElasticQuadrupedEnv(), policy, offset_scale=(0.02, 0.01))
    assert env.action_space.shape == (8,) and env.observation_space.shape == (50,)
    obs, info = env.reset(seed=0)
    osc = policy.oscillator
    policy.reset()
    np.testing.assert_allclose(info["base_action"], policy(obs[:42]), atol=1e-6)
    policy.reset()
    for step in range(5):
        expected_base = policy(obs[:42])  # the oscillators alone
        np.testing.assert_allclose(obs[42:], expected_base, atol=1e-6)  # observed: the base action of this step
        delta = np.zeros(8)
        delta[2 * (step % 4) + 1] = 1.0  # lift one foot by 1 cm
        x, z = osc.foot_targets(np, policy.params, _phase_at(policy, step))
        z[step % 4] += 0.01
        obs, _, _, _, info = env.step(delta)
        np.testing.assert_allclose(info["base_action"], expected_base, atol=1e-6)
        np.testing.assert_allclose(info["env_action"], osc.motor_action(np, osc.joint_targets(np, x, z)), atol=1e-12)
        changed = np.flatnonzero(np.abs(info["env_action"] - info["base_action"]) > 1e-9)
        assert set(changed) <= {2 * (step % 4), 2 * (step % 4) + 1}  # only that leg's hip and knee
    with pytest.raises(TypeError, match="task-space"):
        oscillators_plus_rl(ElasticQuadrupedEnv(), OscillatorPolicy(JointSpaceOscillator(n_joints=8)))


def _phase_at(policy: OscillatorPolicy, step: int) -> np.ndarray:
    phase = policy.oscillator.initial_phase(np)
    for _ in range(step):
        phase = policy.oscillator.advance(np, policy.params, phase, policy.dt)
    return phase
