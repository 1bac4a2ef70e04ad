"""The functional JAX env interface that the robots' MJX forms follow, and what they share.

An env is two pure functions over one pytree, ``State``::

    state = env.reset(key)              # key: a jax.random key
    state = env.step(state, action)     # action: in [-1, 1]^action_size

Both are jit-able and vmap over worlds (``jax.vmap(env.reset)(keys)``, ``jax.vmap(env.step)(states,
actions)``). The shapes follow Brax's ``Env`` and ``State`` (same field names, same conventions: ``done``
is 1.0 at a terminal or truncated step, ``info["truncation"]`` is 1.0 when the step ended on the time
limit), so Brax's wrappers and training code can drive these envs, but nothing here imports Brax.

The env does not reset itself after ``done``; wrap it in ``AutoResetWrapper`` for a training loop that
runs ``step`` forever.
"""

from __future__ import annotations

import abc
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnasium import spaces

__all__ = ["State", "JaxEnv", "AutoResetWrapper"]


@struct.dataclass
class State:
    """
    One world (or, under vmap, a batch of worlds) of a functional env.

    :param pipeline_state: the physics state (an ``mjx.Data``)
    :param obs: the observation after the last ``reset`` or ``step``
    :param reward: the reward of the last step (0 after ``reset``)
    :param done: 1.0 when the last step ended the episode, by termination or truncation
    :param metrics: scalars for logging (reward terms, speeds)
    :param info: what the env carries between steps (random key, step count, ``truncation``, delayed
        actions, randomized parameters, targets)
    """

    pipeline_state: Any
    obs: Any
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array] = struct.field(default_factory=dict)
    info: dict[str, Any] = struct.field(default_factory=dict)


class JaxEnv(abc.ABC):
    """Base class of the functional envs: ``reset(key) -> State`` and ``step(state, action) -> State``."""

    @abc.abstractmethod
    def reset(self, rng: jax.Array) -> State:
        """Start an episode: sample the initial state (and randomized parameters, targets) from ``rng``."""

    @abc.abstractmethod
    def step(self, state: State, action: jax.Array) -> State:
        """Advance one control step with ``action`` in [-1, 1]^action_size."""

    @property
    @abc.abstractmethod
    def observation_size(self) -> int:
        """Length of the (flat) observation vector."""

    @property
    @abc.abstractmethod
    def action_size(self) -> int:
        """Length of the action vector."""

    @property
    def backend(self) -> str:
        """The physics backend (``"mjx"``, as Brax names it)."""
        return "mjx"

    @property
    def unwrapped(self) -> JaxEnv:
        return self

    @property
    def observation_space(self) -> spaces.Box:
        """The observations as a gymnasium space, for drivers that build networks from spaces."""
        return spaces.Box(-np.inf, np.inf, shape=(self.observation_size,), dtype=np.float32)

    @property
    def action_space(self) -> spaces.Box:
        """The actions as a gymnasium space: every action is normalized to [-1, 1]."""
        return spaces.Box(-1.0, 1.0, shape=(self.action_size,), dtype=np.float32)


class AutoResetWrapper(JaxEnv):
    """
    Reset a world as soon as its episode ends, so that ``step`` can run forever inside ``lax.scan``.

    A world whose step returns ``done`` gets a fresh episode (new random start, new randomized
    parameters) drawn from its own carried key; its ``done``, ``reward`` and ``info["truncation"]`` keep
    the values of the ending step, and ``info["final_obs"]`` keeps its last observation, needed to
    bootstrap the value of a truncated episode. The reset is computed for every world and selected
    with ``jnp.where`` (under vmap there is no cheaper branch).

    :param env: the env to wrap
    """

    def __init__(self, env: JaxEnv):
        self.env = env

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        return state.replace(info={**state.info, "final_obs": state.obs})

    def step(self, state: State, action: jax.Array) -> State:
        info = {k: v for k, v in state.info.items() if k != "final_obs"}
        state = self.env.step(state.replace(info=info), action)
        reset_key, carry_key = jax.random.split(state.info["rng"])
        fresh = self.env.reset(reset_key)
        done = state.done.astype(bool)

        def pick(new, old):
            return jnp.where(jnp.reshape(done, done.shape + (1,) * (jnp.ndim(old) - jnp.ndim(done))), new, old)

        pipeline_state = jax.tree.map(pick, fresh.pipeline_state, state.pipeline_state)
        obs = jax.tree.map(pick, fresh.obs, state.obs)
        kept = {"truncation": state.info["truncation"], "rng": carry_key}
        new_info = {k: (v if k in kept else jax.tree.map(pick, fresh.info[k], v)) for k, v in state.info.items()}
        new_info.update(kept)
        new_info["final_obs"] = state.obs
        return state.replace(pipeline_state=pipeline_state, obs=obs, info=new_info)

    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def unwrapped(self) -> JaxEnv:
        return self.env.unwrapped

    def __getattr__(self, name: str) -> Any:
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)
