"""Gymnasium's Pendulum-v1 as a functional JAX env (:class:`sbx_fast.envs.jax_env.JaxEnv`).

Same dynamics, reward, bounds, initial-state distribution and 200-step time limit as
``gymnasium.make("Pendulum-v1")`` (gymnasium 1.x, ``g=10.0``), computed in float32, so a model trained on it
with the device driver is a model of Pendulum-v1: it loads and predicts on the gymnasium env.

Unlike the robots, whose actions are normalized to [-1, 1], this env keeps Pendulum-v1's spaces exactly
(torque in [-2, 2], observation ``(cos theta, sin theta, theta_dot)`` bounded by ``(1, 1, 8)``): drivers map
the policy's [-1, 1] actions into ``action_space`` as they do for a gymnasium env, and a saved model's spaces
equal gymnasium's.

    env = Pendulum()
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    state = jax.jit(env.step)(state, jnp.array([0.5]))
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from sbx_fast.envs.jax_env import JaxEnv, State

__all__ = ["Pendulum"]


def angle_normalize(x: jax.Array) -> jax.Array:
    """The angle wrapped to [-pi, pi), as gymnasium's ``angle_normalize``."""
    return ((x + jnp.pi) % (2 * jnp.pi)) - jnp.pi


class Pendulum(JaxEnv):
    """
    Swing a pendulum up and keep it upright: gymnasium's Pendulum-v1 on the functional interface.

    ``pipeline_state`` is ``(theta, theta_dot)``; ``info`` carries the episode's step count (``"steps"``),
    ``"truncation"`` and the random key (``"rng"``) that :class:`~sbx_fast.envs.jax_env.AutoResetWrapper`
    uses for the next episode. An episode ends only on the time limit (``done = truncation = 1``).

    :param max_episode_steps: the time limit (gymnasium's TimeLimit of Pendulum-v1: 200).
    :param g: gravitational acceleration (Pendulum-v1's default 10.0).
    """

    max_speed = 8.0
    max_torque = 2.0
    dt = 0.05
    m = 1.0
    length = 1.0

    def __init__(self, max_episode_steps: int = 200, g: float = 10.0) -> None:
        self.max_episode_steps = int(max_episode_steps)
        self.g = float(g)

    def _obs(self, th: jax.Array, thdot: jax.Array) -> jax.Array:
        return jnp.stack([jnp.cos(th), jnp.sin(th), thdot]).astype(jnp.float32)

    def reset(self, rng: jax.Array) -> State:
        """theta ~ U(-pi, pi), theta_dot ~ U(-1, 1), as Pendulum-v1's ``reset`` without options."""
        rng, init_key = jax.random.split(rng)
        high = jnp.array([jnp.pi, 1.0], jnp.float32)
        th_thdot = jax.random.uniform(init_key, (2,), jnp.float32, -high, high)
        zero = jnp.zeros((), jnp.float32)
        info = {"steps": jnp.zeros((), jnp.int32), "truncation": zero, "rng": rng}
        return State(pipeline_state=th_thdot, obs=self._obs(th_thdot[0], th_thdot[1]), reward=zero, done=zero, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        """One step of 0.05 s with torque ``action`` (clipped to [-2, 2]); reward -(theta^2 + 0.1 theta_dot^2 + 0.001 u^2)."""
        th, thdot = state.pipeline_state[0], state.pipeline_state[1]
        u = jnp.clip(jnp.reshape(action, (-1,))[0].astype(jnp.float32), -self.max_torque, self.max_torque)
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        newthdot = thdot + (3 * self.g / (2 * self.length) * jnp.sin(th) + 3.0 / (self.m * self.length**2) * u) * self.dt
        newthdot = jnp.clip(newthdot, -self.max_speed, self.max_speed)
        newth = th + newthdot * self.dt
        steps = state.info["steps"] + 1
        truncation = (steps >= self.max_episode_steps).astype(jnp.float32)
        info = {**state.info, "steps": steps, "truncation": truncation}
        return state.replace(
            pipeline_state=jnp.stack([newth, newthdot]),
            obs=self._obs(newth, newthdot),
            reward=(-costs).astype(jnp.float32),
            done=truncation,
            info=info,
        )

    @property
    def observation_size(self) -> int:
        return 3

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"

    @property
    def observation_space(self) -> spaces.Box:
        high = np.array([1.0, 1.0, self.max_speed], dtype=np.float32)
        return spaces.Box(low=-high, high=high, dtype=np.float32)

    @property
    def action_space(self) -> spaces.Box:
        return spaces.Box(low=-self.max_torque, high=self.max_torque, shape=(1,), dtype=np.float32)
