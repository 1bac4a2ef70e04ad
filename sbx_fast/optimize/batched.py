"""The whole population evaluated in one compiled call: oscillators driving a JAX env (the quadruped's MJX
form), vmapped over candidates and episodes, each episode a ``lax.scan`` over its control steps.

An episode runs its full length; once it is done (a fall) its rewards stop counting, so every candidate
costs the same and the batch has one shape. The objective is ``sbx_fast.optimize.objective``'s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from sbx_fast.optimize.objective import Objective, objective_of

__all__ = ["make_batch_evaluator", "episode_return"]


def episode_return(env: Any, oscillator: Any, params: jax.Array, key: jax.Array, n_steps: int, dt: float) -> jax.Array:
    """
    One episode's return: ``env.reset(key)``, then ``n_steps`` steps of the oscillator's actions.

    :param env: a ``JaxEnv`` (``reset(key)``, ``step(state, action)``)
    :param oscillator: a ``TaskSpaceOscillator`` or ``JointSpaceOscillator`` matching its actions
    :param params: the oscillator's parameter vector
    :param key: the episode's key (its start and noise)
    :param n_steps: control steps of the episode (its time limit)
    :param dt: the control period (s)
    :return: the sum of the rewards until the episode is done
    """
    params = jnp.asarray(params)

    def body(carry: tuple, _: Any) -> tuple[tuple, None]:
        state, psi, alive, total = carry
        state = env.step(state, oscillator.action(jnp, params, psi))
        total = total + jnp.where(alive, state.reward, 0.0)
        alive = alive & (state.done == 0)
        return (state, oscillator.advance(jnp, params, psi, dt), alive, total), None

    state = env.reset(key)
    carry = (state, oscillator.initial_phase(jnp).astype(params.dtype), jnp.bool_(True), jnp.zeros((), state.reward.dtype))
    (_, _, _, total), _ = jax.lax.scan(body, carry, None, length=n_steps)
    return total


def make_batch_evaluator(
    env: Any,
    oscillator: Any,
    n_episodes: int = 1,
    objective: Objective | None = None,
    n_steps: int | None = None,
    dt: float | None = None,
) -> Callable[[Any, jax.Array], jax.Array]:
    """
    A jitted ``evaluate(population, key) -> values``: the objective of each candidate, averaged over
    ``n_episodes`` episodes (the same starts for every candidate).

    :param env: the JAX env, e.g. ``ElasticQuadrupedMJX(task="trot")``; its ``task`` gives the episode
        length, the control period and the objective
    :param oscillator: the oscillator whose parameters are searched
    :param n_episodes: episodes per candidate and call
    :param objective: the value of a return (default: ``objective_of(env.task)``)
    :param n_steps: control steps of an episode (default: ``env.task.max_episode_steps``, else
        ``env.max_episode_steps``)
    :param dt: the control period (s) (default: ``env.task.config.control_dt``, else ``env.dt``)
    :return: ``evaluate(population of shape (P, n_params), key) -> (P,)`` values; one compilation per
        population size
    """
    if int(n_episodes) != n_episodes or n_episodes < 1:
        raise ValueError(f"n_episodes must be a positive integer, got {n_episodes}")
    task = getattr(env, "task", None)
    if n_steps is None:
        n_steps = getattr(task, "max_episode_steps", None) or getattr(env, "max_episode_steps", None)
    if dt is None:
        dt = getattr(getattr(task, "config", None), "control_dt", None) or getattr(env, "dt", None)
    if n_steps is None or dt is None:
        raise ValueError(f"{type(env).__name__} has no episode length or control period: pass n_steps and dt")
    n_steps, dt = int(n_steps), float(dt)
    objective = objective or objective_of(task)
    dtype = getattr(env, "_dtype", jnp.float32)

    def one(params: jax.Array, key: jax.Array) -> jax.Array:
        return episode_return(env, oscillator, params, key, n_steps, dt)

    over_episodes = jax.vmap(one, in_axes=(None, 0))
    over_population = jax.vmap(over_episodes, in_axes=(0, None))

    @jax.jit
    def evaluate(population: jax.Array, key: jax.Array) -> jax.Array:
        population = jnp.asarray(population, dtype=dtype)
        keys = jax.random.split(key, n_episodes)
        return objective(over_population(population, keys).mean(axis=1))

    return evaluate
