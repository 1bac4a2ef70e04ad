"""The batched form of a functional JAX env: ``n_envs`` worlds stepped by one vmapped, auto-resetting call.

:class:`BatchedJaxEnv` is what an algorithm holds as ``model.env`` when it is given a JAX env
(``SAC("MlpPolicy", Pendulum(), n_envs=16)``): its pure ``reset_fn`` / ``step_fn`` run inside the device
driver's compiled loop, and its VecEnv-shaped attributes (``num_envs``, spaces, ``seed``, ``reset``) let
the SB3-shaped shell treat it like any other env.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from sbx_fast.envs.jax_env import AutoResetWrapper, JaxEnv, State

__all__ = ["BatchedJaxEnv", "batch_jax_env", "is_jax_env"]


def is_jax_env(env: Any) -> bool:
    """Whether ``env`` is a functional JAX env (an instance of :class:`sbx_fast.envs.jax_env.JaxEnv`).

    Detection is by class, not by duck typing: a gymnasium env also has ``reset`` and ``step``.

    :param env: the object.
    :return: True for a ``JaxEnv`` (wrapped or not).
    """
    return isinstance(env, JaxEnv)


def batch_jax_env(env: Any, n_envs: int | None = None) -> BatchedJaxEnv:
    """The env an algorithm holds for a JAX env: ``BatchedJaxEnv(env, n_envs)`` (``n_envs`` None: 1).

    :param env: a :class:`~sbx_fast.envs.jax_env.JaxEnv`, or a :class:`BatchedJaxEnv` (kept as is).
    :param n_envs: number of worlds; only valid with a JAX env.
    :return: the batched env.
    """
    from sbx_fast.common.errors import SbxFastInputError

    if isinstance(env, BatchedJaxEnv):
        if n_envs is not None and n_envs != env.num_envs:
            raise SbxFastInputError(f"n_envs={n_envs!r} differs from the BatchedJaxEnv's {env.num_envs} worlds")
        return env
    if not is_jax_env(env):
        raise SbxFastInputError(
            f"n_envs={n_envs!r} is only valid with a JAX env (a sbx_fast.envs.jax_env.JaxEnv such as "
            f"sbx_fast.envs.pendulum.Pendulum, trained by the device driver), got {type(env).__name__}; "
            "for several gymnasium envs pass a VecEnv, e.g. make_vec_env(env_id, n_envs=...)"
        )
    if n_envs is not None and (not isinstance(n_envs, (int, np.integer)) or isinstance(n_envs, bool) or n_envs < 1):
        raise SbxFastInputError(f"n_envs must be an int >= 1, got {n_envs!r}")
    return BatchedJaxEnv(env, 1 if n_envs is None else int(n_envs))


class BatchedJaxEnv:
    """
    ``n_envs`` worlds of a JAX env under ``jax.vmap``, reset automatically at the end of each episode.

    :param env: the functional env (wrapped in :class:`~sbx_fast.envs.jax_env.AutoResetWrapper` unless it
        already is).
    :param n_envs: number of worlds stepped together.
    """

    def __init__(self, env: JaxEnv, n_envs: int = 1) -> None:
        if not is_jax_env(env):
            raise TypeError(f"BatchedJaxEnv needs a sbx_fast.envs.jax_env.JaxEnv, got {type(env).__name__}")
        if not isinstance(n_envs, (int, np.integer)) or isinstance(n_envs, bool) or n_envs < 1:
            raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
        self.env = env if isinstance(env, AutoResetWrapper) else AutoResetWrapper(env)
        self.num_envs = int(n_envs)
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.states: State | None = None  # the worlds' current states, kept between learn() calls
        self._seed: int | None = None
        self._jit_reset = jax.jit(self.reset_fn)

    @property
    def unwrapped(self) -> JaxEnv:
        return self.env.unwrapped

    # -- pure functions (traced by the drivers) ---------------------------------------------------
    def reset_fn(self, key: jax.Array) -> State:
        """Fresh episodes in every world, each from its own key split from ``key``.

        :param key: PRNG key.
        :return: batched states (leading axis n_envs).
        """
        return jax.vmap(self.env.reset)(jax.random.split(key, self.num_envs))

    def step_fn(self, states: State, actions: jax.Array) -> State:
        """One step of every world; a world whose episode ended starts a new one (``info["final_obs"]``
        keeps its last observation).

        :param states: batched states.
        :param actions: shape (n_envs, action_size), in ``action_space``'s bounds.
        :return: the next batched states.
        """
        return jax.vmap(self.env.step)(states, actions)

    # -- host side, for the shell -----------------------------------------------------------------
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next :meth:`reset` (a random seed if None).

        :param seed: the seed.
        :return: the seed for each world (SB3's VecEnv convention).
        """
        self._seed = seed
        return [seed] * self.num_envs

    def reset_key(self) -> jax.Array:
        """:return: the key of the next reset (from the seed, or random), then forget the seed as VecEnvs do."""
        seed = self._seed if self._seed is not None else int(np.random.randint(2**31 - 1))
        self._seed = None
        # Folded so that the env's stream differs from the algorithm's, which starts from PRNGKey(seed) too.
        return jax.random.fold_in(jax.random.PRNGKey(seed), 1)

    def reset(self) -> np.ndarray:
        """Reset every world (seeded by :meth:`seed`) and return their observations.

        :return: observations, shape (n_envs, observation_size).
        """
        self.states = self._jit_reset(self.reset_key())
        return np.asarray(self.states.obs)

    def close(self) -> None:
        """Nothing to release."""

    def __repr__(self) -> str:
        return f"BatchedJaxEnv({self.unwrapped!r}, n_envs={self.num_envs})"
