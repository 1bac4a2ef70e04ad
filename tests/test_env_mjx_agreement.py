"""The MJX forms of the robots: vmapped over worlds, and in agreement with the CPU MuJoCo forms.

Horizon and tolerances. MJX runs in float32 and MuJoCo in float64, with the same model, solver
settings and (for these geoms) the same analytic collision code. The neck has no contacts and is
strongly damped: the two forms agree to ~1e-5 over a whole second (30 control steps). The quadruped's
feet make and break contacts, and the moment a foot touches down shifts by a physics substep when two
states differ by float32 round-off; the difference then grows quickly (run with ``jax_enable_x64`` the
two agree to 1e-7 over 40 steps: see the expensive test below). So the quadruped is compared over 10
control steps (1/6 s) of random actions, with tolerances about ten times the largest difference seen
over six seeds (e.g. joint angles 6e-5 rad, joint velocities 4e-3 rad/s, rewards 2e-5 m/s).

MJX compiles slowly on a CPU (about 30 s for a step), so each robot's functions are compiled once, by
module-scoped fixtures, for a batch of two worlds.
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")
jnp = jax.numpy

from sbx_fast.envs.jax_env import AutoResetWrapper, JaxEnv, State  # noqa: E402


def _need_mjx() -> None:
    pytest.importorskip("mujoco", reason="the elastic robots need the mujoco extra: pip install -e '.[mujoco]'")
    pytest.importorskip("mujoco.mjx", reason="the MJX forms need mujoco-mjx: pip install -e '.[mujoco]'")


RANDOMIZATION = dict(stiffness=(0.8, 1.2), mass=(0.9, 1.1), friction=(0.6, 1.4))
NOMINAL_Q = {"stiffness": 1.0, "friction": 1.0}


def _stack(states: list[dict]) -> dict:
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *states)


def _world(tree, i: int):
    return jax.tree.map(lambda x: np.asarray(x[i]), tree)


# --- the quadruped -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quadruped():
    _need_mjx()
    from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    # randomization on, so that one compiled step serves every test; the agreement runs at nominal factors
    env = ElasticQuadrupedMJX(randomization=RANDOMIZATION)
    fns = {
        "reset": jax.jit(jax.vmap(env.reset)),
        "reset_to": jax.jit(jax.vmap(env.reset_to)),
        "step": jax.jit(jax.vmap(env.step)),
    }
    return env, fns, ElasticQuadrupedEnv


QUADRUPED_TOLERANCES = {  # obs block: (slice, atol)
    "joint angles": (slice(0, 8), 1e-3),
    "joint velocities": (slice(8, 16), 5e-2),
    "motor angles": (slice(16, 24), 1e-5),
    "spring torques": (slice(24, 32), 5e-3),
    "accelerometer": (slice(32, 35), 1e-2),
    "gyro": (slice(35, 38), 1e-2),
    "orientation": (slice(38, 42), 1e-3),
}


def test_quadruped_mjx_agrees_with_cpu_mujoco(quadruped) -> None:
    env, fns, cpu_class = quadruped
    cpu_envs = [cpu_class(), cpu_class()]
    first = [cpu.reset(seed=seed)[0] for seed, cpu in enumerate(cpu_envs)]
    sim_states = []
    for cpu in cpu_envs:
        sim = cpu.get_sim_state()
        sim["params"] = {**NOMINAL_Q, "mass": np.ones(cpu.model.nbody)}
        sim_states.append(sim)
    states = fns["reset_to"](jax.random.split(jax.random.key(0), 2), _stack(sim_states))
    np.testing.assert_allclose(np.asarray(states.obs), np.array(first), atol=1e-5)
    rng = np.random.default_rng(0)
    for _ in range(10):
        actions = rng.uniform(-1, 1, (2, 8)).astype(np.float32)
        states = fns["step"](states, jnp.asarray(actions))
        for i, cpu in enumerate(cpu_envs):
            obs, reward, terminated, truncated, _ = cpu.step(actions[i])
            mjx_obs = np.asarray(states.obs[i])
            for name, (block, atol) in QUADRUPED_TOLERANCES.items():
                np.testing.assert_allclose(mjx_obs[block], obs[block], atol=atol, err_msg=name)
            assert float(states.reward[i]) == pytest.approx(reward, abs=1e-3)
            assert bool(states.done[i]) == (terminated or truncated)


def test_quadruped_vmaps_over_worlds_with_per_world_randomization(quadruped) -> None:
    env, fns, _ = quadruped
    keys = jax.random.split(jax.random.key(1), 2)
    states = fns["reset"](keys)
    again = fns["reset"](keys)
    np.testing.assert_array_equal(np.asarray(states.obs), np.asarray(again.obs))  # seeded
    params = states.info["params"]
    assert states.obs.shape == (2, env.observation_size) and env.action_size == 8
    assert float(params["stiffness"][0]) != float(params["stiffness"][1])
    assert np.all((np.asarray(params["mass"]) >= 0.9) & (np.asarray(params["mass"]) <= 1.1))
    # each world's spring torque uses its own stiffness: k_i (theta - q)
    obs = np.asarray(states.obs)
    for i in range(2):
        k = 2.75 * float(params["stiffness"][i])
        np.testing.assert_allclose(obs[i, 24:32], k * (obs[i, 16:24] - obs[i, 0:8]), atol=1e-5)
    cap_dt = env.task.config.motor_speed_limit * env.task.config.control_dt
    states2 = fns["step"](states, jnp.ones((2, 8)))
    motion = np.abs(np.asarray(states2.pipeline_state.act - states.pipeline_state.act))
    assert motion.max() <= cap_dt * (1 + 1e-5)  # the speed cap holds in MJX too
    assert np.all(np.isfinite(np.asarray(states2.obs))) and not np.any(np.asarray(states2.done))
    assert int(states2.info["steps"][0]) == 1


# --- the neck ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def neck():
    _need_mjx()
    from sbx_fast.envs.neck.gym_env import TendonNeckEnv
    from sbx_fast.envs.neck.mjx_env import TendonNeckMJX

    env = TendonNeckMJX(randomization=dict(stiffness=(0.8, 1.2), mass=(0.8, 1.2)))
    fns = {
        "reset": jax.jit(jax.vmap(env.reset)),
        "reset_to": jax.jit(jax.vmap(env.reset_to)),
        "step": jax.jit(jax.vmap(env.step)),
    }
    return env, fns, TendonNeckEnv


def test_neck_mjx_agrees_with_cpu_mujoco_over_one_second(neck) -> None:
    env, fns, cpu_class = neck
    cpu_envs = [cpu_class(), cpu_class()]
    first = [cpu.reset(seed=seed)[0] for seed, cpu in enumerate(cpu_envs)]
    sim_states = []
    for cpu in cpu_envs:
        sim = cpu.get_sim_state()
        sim["params"] = {**NOMINAL_Q, "mass": np.ones(cpu.model.nbody)}
        sim_states.append(sim)
    states = fns["reset_to"](jax.random.split(jax.random.key(0), 2), _stack(sim_states))
    np.testing.assert_allclose(np.asarray(states.obs), np.array(first), atol=1e-5)
    rng = np.random.default_rng(0)
    for _ in range(30):  # 1 s at 30 Hz
        actions = rng.uniform(-1, 1, (2, 4)).astype(np.float32)
        states = fns["step"](states, jnp.asarray(actions))
        for i, cpu in enumerate(cpu_envs):
            obs, reward, terminated, _, info = cpu.step(actions[i])
            np.testing.assert_allclose(np.asarray(states.obs[i]), obs, atol=1e-4)
            assert float(states.reward[i]) == pytest.approx(reward, abs=1e-4)
            np.testing.assert_allclose(np.asarray(states.pipeline_state.ctrl[i]), info["forces"], atol=1e-4)
            if terminated:  # a success: both forms see it
                assert bool(states.info["is_success"][i])
                return


def test_neck_vmaps_over_worlds(neck) -> None:
    env, fns, _ = neck
    states = fns["reset"](jax.random.split(jax.random.key(2), 2))
    assert states.obs.shape == (2, 26)
    assert float(states.info["params"]["stiffness"][0]) != float(states.info["params"]["stiffness"][1])
    forces = np.asarray(states.pipeline_state.ctrl)
    states = fns["step"](states, jnp.asarray([[1.0, 1.0, 1.0, 1.0], [-100.0, 100.0, 0.0, 0.5]]))
    new = np.asarray(states.pipeline_state.ctrl)
    assert np.all((new >= 10.0) & (new <= 40.0)) and np.abs(new - forces).max() <= 5.0 + 1e-4
    assert np.all(np.isfinite(np.asarray(states.obs)))
    # the goal-conditioned reward recomputes the step's reward from the goals in the observation
    achieved, desired = states.obs[:, 12:19], states.obs[:, 19:26]
    recomputed = env.compute_reward(achieved, desired, states.metrics["continuity_cost"])
    np.testing.assert_allclose(np.asarray(recomputed), np.asarray(states.reward), atol=1e-6)


# --- the interface, on a toy env (no MuJoCo needed) ----------------------------------------------------


class _Counter(JaxEnv):
    """Counts steps; the episode ends after 3, by truncation."""

    def reset(self, rng: jax.Array) -> State:
        start = jax.random.uniform(rng, ())
        info = {"rng": rng, "steps": jnp.int32(0), "truncation": jnp.float32(0.0), "nested": {"start": start}}
        return State(
            pipeline_state=start, obs=jnp.stack([start, 0.0]), reward=jnp.float32(0.0), done=jnp.float32(0.0), info=info
        )

    def step(self, state: State, action: jax.Array) -> State:
        steps = state.info["steps"] + 1
        done = (steps >= 3).astype(jnp.float32)
        info = {**state.info, "steps": steps, "truncation": done}
        obs = jnp.stack([state.pipeline_state, steps.astype(jnp.float32)])
        return state.replace(obs=obs, reward=jnp.sum(action), done=done, info=info)

    @property
    def observation_size(self) -> int:
        return 2

    @property
    def action_size(self) -> int:
        return 1


def test_auto_reset_wrapper_starts_a_new_episode_and_keeps_the_final_observation() -> None:
    env = AutoResetWrapper(_Counter())
    step = jax.jit(jax.vmap(env.step))
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), 2))
    starts = np.asarray(states.pipeline_state)
    for _ in range(2):
        states = step(states, jnp.ones((2, 1)))
    assert not np.asarray(states.done).any() and np.asarray(states.info["steps"]).tolist() == [2, 2]
    states = step(states, jnp.ones((2, 1)))
    assert np.asarray(states.done).all() and np.asarray(states.info["truncation"]).all()
    np.testing.assert_allclose(np.asarray(states.info["final_obs"])[:, 1], 3.0)  # the ending observation
    np.testing.assert_allclose(np.asarray(states.obs)[:, 1], 0.0)  # the new episode's first one
    assert np.asarray(states.info["steps"]).tolist() == [0, 0]
    assert not np.allclose(np.asarray(states.pipeline_state), starts)  # a fresh random start
    np.testing.assert_allclose(np.asarray(states.info["nested"]["start"]), np.asarray(states.pipeline_state))
    assert env.observation_space.shape == (2,) and env.action_space.shape == (1,)


@pytest.mark.expensive
def test_quadruped_mjx_in_float64_matches_cpu_mujoco_for_a_second() -> None:
    """With x64, MJX and MuJoCo agree to 1e-6 over 40 steps: the float32 divergence is round-off, not physics."""
    _need_mjx()
    from jax.experimental import enable_x64

    from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    with enable_x64():
        env = ElasticQuadrupedMJX()
        step = jax.jit(env.step)
        cpu = ElasticQuadrupedEnv()
        cpu.reset(seed=0)
        state = jax.jit(env.reset_to)(jax.random.key(0), cpu.get_sim_state())
        rng = np.random.default_rng(0)
        for _ in range(40):
            action = rng.uniform(-1, 1, 8)
            obs, reward, *_ = cpu.step(action)
            state = step(state, jnp.asarray(action))
            np.testing.assert_allclose(np.asarray(state.obs), obs, atol=1e-6)
            assert float(state.reward) == pytest.approx(reward, abs=1e-9)
