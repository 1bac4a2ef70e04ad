"""The JAX Pendulum equals gymnasium's Pendulum-v1: same observations, rewards, bounds and time limit."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from sbx_fast.envs.batched import BatchedJaxEnv
from sbx_fast.envs.pendulum import Pendulum


def test_spaces_equal_gymnasium():
    env, ref = Pendulum(), gym.make("Pendulum-v1")
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    assert env.max_episode_steps == ref.spec.max_episode_steps == 200


def test_steps_equal_gymnasium_from_the_same_state():
    env, ref = Pendulum(), gym.make("Pendulum-v1")
    ref.reset(seed=0)
    step = jax.jit(env.step)
    rng = np.random.default_rng(0)
    state = env.reset(jax.random.PRNGKey(0))
    for t in range(200):
        # gymnasium gets the JAX env's state (in float64) each step: float32 and float64 then agree closely.
        ref.unwrapped.state = np.asarray(state.pipeline_state, np.float64)
        action = rng.uniform(-3.0, 3.0, size=(1,)).astype(np.float32)  # beyond the bounds too: both clip
        obs_ref, reward_ref, terminated, truncated, _ = ref.step(action)
        state = step(state, jnp.asarray(action))
        np.testing.assert_allclose(np.asarray(state.obs), obs_ref, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(float(state.reward), reward_ref, rtol=1e-5, atol=1e-5)
        assert not terminated
        assert bool(state.done) == truncated == (t == 199)
        assert float(state.info["truncation"]) == float(truncated)


def test_free_running_trajectory_matches():
    env, ref = Pendulum(), gym.make("Pendulum-v1")
    ref.reset(seed=1)
    state = env.reset(jax.random.PRNGKey(3))
    ref.unwrapped.state = np.asarray(state.pipeline_state, np.float64)
    step = jax.jit(env.step)
    for t in range(50):
        action = np.array([np.sin(0.3 * t) * 2.0], np.float32)
        obs_ref, reward_ref, *_ = ref.step(action)
        state = step(state, jnp.asarray(action))
        np.testing.assert_allclose(np.asarray(state.obs), obs_ref, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(float(state.reward), reward_ref, rtol=1e-4, atol=1e-4)


def test_initial_state_distribution():
    env = Pendulum()
    states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4096))
    th, thdot = np.asarray(states.pipeline_state).T
    assert th.min() >= -np.pi and th.max() <= np.pi and thdot.min() >= -1 and thdot.max() <= 1
    # Uniform: the quartiles of U(-a, a) sit at -a/2 and a/2.
    np.testing.assert_allclose(np.quantile(th, [0.25, 0.75]), [-np.pi / 2, np.pi / 2], atol=0.1)
    np.testing.assert_allclose(np.quantile(thdot, [0.25, 0.75]), [-0.5, 0.5], atol=0.05)
    assert np.all(np.asarray(states.reward) == 0) and np.all(np.asarray(states.done) == 0)


def test_batched_auto_reset():
    env = BatchedJaxEnv(Pendulum(max_episode_steps=5), n_envs=3)
    states = env.reset_fn(jax.random.PRNGKey(0))
    step = jax.jit(env.step_fn)
    actions = jnp.zeros((3, 1))
    for t in range(12):
        previous = states
        states = step(states, actions)
        assert states.obs.shape == (3, 3)
        ended = (t + 1) % 5 == 0
        assert np.all(np.asarray(states.done) == ended)
        assert np.all(np.asarray(states.info["truncation"]) == ended)
        if ended:
            # A fresh episode starts (step count 0) while final_obs keeps the terminal observation.
            assert np.all(np.asarray(states.info["steps"]) == 0)
            assert not np.allclose(np.asarray(states.info["final_obs"]), np.asarray(states.obs))
        else:
            np.testing.assert_array_equal(np.asarray(states.info["final_obs"]), np.asarray(states.obs))
        del previous
