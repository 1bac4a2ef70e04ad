"""The replay storage on the device and its pure functions: writing a chunk of staged transitions into the ring, and
sampling a minibatch (n-step returns, time-outs, VecNormalize statistics) inside the compiled training call."""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

tree_map = jax.tree_util.tree_map


class ReplayData(struct.PyTreeNode):
    """The stored transitions (device arrays, leading axes (size, n_envs)).

    ``next_observations`` is None with ``optimize_memory_usage``: then the next observation of row i is
    ``observations[i + 1]``.
    """

    observations: Any
    next_observations: Any
    actions: jax.Array
    rewards: jax.Array
    dones: jax.Array
    timeouts: jax.Array


class Transitions(NamedTuple):
    """A sampled minibatch. ``dones`` is 1 only for true terminations (time-outs are bootstrapped);
    ``discounts`` is the factor on the bootstrapped value (gamma, or gamma^k for an n-step return)."""

    observations: Any
    actions: jax.Array
    next_observations: Any
    rewards: jax.Array
    dones: jax.Array
    discounts: jax.Array


class NormStats(NamedTuple):
    """VecNormalize statistics, passed into compiled sampling as inputs (so they never recompile).

    ``obs_mean`` / ``obs_var`` are None for observations that are not normalized (per Dict key too).
    """

    obs_mean: Any
    obs_var: Any
    clip_obs: jax.Array
    reward_var: jax.Array | None
    clip_reward: jax.Array
    epsilon: jax.Array


def _zeros(spec: Any, lead: tuple[int, ...], make: Any = np.zeros) -> Any:
    if isinstance(spec, dict):
        return {key: _zeros(sub, lead, make) for key, sub in spec.items()}
    shape, dtype = spec
    return make((*lead, *shape), dtype=dtype)


def _shape_struct(shape: tuple[int, ...], dtype: Any) -> jax.ShapeDtypeStruct:
    return jax.ShapeDtypeStruct(shape, jax.dtypes.canonicalize_dtype(dtype))


def _device_zeros(layout: Any) -> Any:
    """Zeros of the shapes and dtypes of ``layout`` (a pytree of ``ShapeDtypeStruct``), written by XLA on the default
    device: no host copy first (numpy zeros, then a transfer, reserved the storage twice)."""
    leaves, treedef = jax.tree_util.tree_flatten(layout)
    return _zeros_of(treedef, tuple((tuple(leaf.shape), np.dtype(leaf.dtype).name) for leaf in leaves))


@partial(jax.jit, static_argnums=(0, 1))
def _zeros_of(treedef: Any, leaves: tuple[tuple[tuple[int, ...], str], ...]) -> Any:
    """One compiled program per storage layout (a second buffer of the same layout reuses it)."""
    return jax.tree_util.tree_unflatten(treedef, [jnp.zeros(shape, dtype) for shape, dtype in leaves])


def insert_chunk(data: ReplayData, chunk: ReplayData, count: jax.Array, pos: jax.Array) -> ReplayData:
    """Write the first ``count`` rows of ``chunk`` at ring positions pos, pos + 1, ... (pure).

    Padding rows get an out-of-range index and are dropped by the scatter.

    :param data: the stored transitions.
    :param chunk: rows to write, leading axes (chunk_size, n_envs); its next_observations are always set.
    :param count: number of valid rows in the chunk (traced).
    :param pos: ring position of the first row (traced).
    :return: the updated storage.
    """
    size = data.actions.shape[0]
    rows = jnp.arange(chunk.actions.shape[0])
    idx = jnp.where(rows < count, (pos + rows) % size, size)

    def put(store: jax.Array, values: jax.Array, at: jax.Array = idx) -> jax.Array:
        return store.at[at].set(values.astype(store.dtype), mode="drop")

    if data.next_observations is None:
        # Next observations go to the following row first, so that a later row's own observation
        # overwrites them (SB3's optimize_memory_usage layout).
        next_idx = jnp.where(rows < count, (pos + rows + 1) % size, size)
        observations = tree_map(lambda s, v: put(s, v, next_idx), data.observations, chunk.next_observations)
        observations = tree_map(put, observations, chunk.observations)
        next_observations = None
    else:
        observations = tree_map(put, data.observations, chunk.observations)
        next_observations = tree_map(put, data.next_observations, chunk.next_observations)
    return ReplayData(
        observations=observations,
        next_observations=next_observations,
        actions=put(data.actions, chunk.actions),
        rewards=put(data.rewards, chunk.rewards),
        dones=put(data.dones, chunk.dones),
        timeouts=put(data.timeouts, chunk.timeouts),
    )


def normalize_obs(obs: Any, stats: NormStats | None) -> Any:
    """VecNormalize's observation normalization: clip((obs - mean) / sqrt(var + eps), -clip, clip).

    :param obs: observations (a dict for Dict spaces).
    :param stats: the statistics, or None for no normalization.
    :return: the normalized observations.
    """
    if stats is None or stats.obs_mean is None:
        return obs

    def norm(x: jax.Array, mean: jax.Array | None, var: jax.Array | None) -> jax.Array:
        if mean is None:
            return x
        return jnp.clip((x - mean) / jnp.sqrt(var + stats.epsilon), -stats.clip_obs, stats.clip_obs).astype(jnp.float32)

    if isinstance(obs, dict):
        return {key: norm(obs[key], stats.obs_mean.get(key), stats.obs_var.get(key)) for key in obs}
    return norm(obs, stats.obs_mean, stats.obs_var)


def normalize_reward(reward: jax.Array, stats: NormStats | None) -> jax.Array:
    """VecNormalize's reward scaling: clip(r / sqrt(return_var + eps), -clip, clip).

    :param reward: rewards.
    :param stats: the statistics, or None for no normalization.
    :return: the scaled rewards.
    """
    if stats is None or stats.reward_var is None:
        return reward
    return jnp.clip(reward / jnp.sqrt(stats.reward_var + stats.epsilon), -stats.clip_reward, stats.clip_reward)


def sample_transitions(
    data: ReplayData,
    key: jax.Array,
    batch_size: int,
    pos: jax.Array,
    full: jax.Array,
    gamma: float,
    n_steps: int = 1,
    stats: NormStats | None = None,
) -> Transitions:
    """Sample a minibatch uniformly, as SB3's buffers do (pure; runs inside compiled code).

    With ``n_steps`` > 1 the reward is the discounted sum over the next n steps of the same env, cut at
    the first done or time-out and at the newest stored transition, and the bootstrap uses that last
    step's next observation with discount gamma^k (k the number of steps summed).

    :param data: the stored transitions.
    :param key: PRNG key.
    :param batch_size: minibatch size (static).
    :param pos: next write position in the ring (traced).
    :param full: whether the ring has wrapped (traced).
    :param gamma: discount factor (static).
    :param n_steps: length of the n-step return (static).
    :param stats: VecNormalize statistics, or None.
    :return: the minibatch.
    """
    size, n_envs = data.actions.shape[0], data.actions.shape[1]
    key_idx, key_env = jax.random.split(key)
    if data.next_observations is None:
        # The row at pos is being overwritten: its next observation is not valid yet.
        wrapped = (jax.random.randint(key_idx, (batch_size,), 1, size) + pos) % size
        fresh = jax.random.randint(key_idx, (batch_size,), 0, jnp.maximum(pos, 1))
        idx = jnp.where(full, wrapped, fresh)
    else:
        upper = jnp.where(full, size, jnp.maximum(pos, 1))
        idx = jax.random.randint(key_idx, (batch_size,), 0, upper)
    env = jax.random.randint(key_env, (batch_size,), 0, n_envs)

    def take(store: Any, at: jax.Array) -> Any:
        return tree_map(lambda s: s[at, env], store)

    rewards = normalize_reward(data.rewards[idx, env], stats)
    last = idx
    discounts = jnp.full((batch_size,), gamma, jnp.float32)
    if n_steps > 1:
        steps = jnp.arange(n_steps)
        seq = (idx[:, None] + steps[None, :]) % size
        ends = jnp.logical_or(data.dones[seq, env[:, None]] > 0, data.timeouts[seq, env[:, None]] > 0)
        # Steps past the newest transition (pos - 1) belong to no episode yet.
        newest = (pos - 1 - idx) % size
        ends = jnp.logical_or(ends, steps[None, :] >= newest[:, None])
        stop = jnp.where(ends.any(axis=1), jnp.argmax(ends, axis=1), n_steps - 1)
        mask = steps[None, :] <= stop[:, None]
        seq_rewards = normalize_reward(data.rewards[seq, env[:, None]], stats)
        rewards = jnp.sum(seq_rewards * (gamma**steps)[None, :] * mask, axis=1)
        last = (idx + stop) % size
        discounts = (gamma ** (stop + 1)).astype(jnp.float32)

    if data.next_observations is None:
        next_obs = take(data.observations, (last + 1) % size)
    else:
        next_obs = take(data.next_observations, last)
    dones = data.dones[last, env] * (1.0 - data.timeouts[last, env])
    return Transitions(
        observations=normalize_obs(take(data.observations, idx), stats),
        actions=data.actions[idx, env],
        next_observations=normalize_obs(next_obs, stats),
        rewards=rewards.astype(jnp.float32),
        dones=dones.astype(jnp.float32),
        discounts=discounts,
    )
