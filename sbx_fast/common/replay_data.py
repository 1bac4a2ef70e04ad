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


class DrawnBatches(NamedTuple):
    """Minibatches whose rows (and, for Hindsight Experience Replay, new goals and rewards) were drawn on the host.

    Leading axis: one entry per gradient step (padded; the steps past the phase's count are never read). In each
    minibatch the last ``n_relabelled`` rows are relabelled: their ``goal_key`` entry of the observation and of the
    next observation is replaced by ``goals`` and their reward by ``rewards`` (SB3's HerReplayBuffer order: real
    transitions first, then virtual ones).
    """

    indices: Any  # (steps, batch) int32 rows of the ring
    envs: Any  # (steps, batch) int32 env columns
    goals: Any  # (steps, n_relabelled, *goal_shape) in the storage dtype of the goal entry
    rewards: Any  # (steps, n_relabelled) float32, as the env's compute_reward returned them


def drawn_transitions(
    data: ReplayData,
    drawn: DrawnBatches,
    step: jax.Array,
    gamma: float,
    goal_key: str = "desired_goal",
    stats: NormStats | None = None,
) -> Transitions:
    """Minibatch ``step`` of ``drawn`` gathered from the storage, relabelled rows substituted (pure; runs inside
    compiled code).

    The goal replaces the ``goal_key`` entry of both the observation and the next observation (the goal does not
    change within a transition); the reward replaces the stored one; dones are the stored terminations
    (time-outs bootstrap, as for any sample). VecNormalize's statistics apply after the substitution, as in SB3.

    :param data: the stored transitions (Dict observations; ``next_observations`` stored).
    :param drawn: the drawn minibatches.
    :param step: which of them (traced).
    :param gamma: discount of the bootstrapped value.
    :param goal_key: the observation entry that holds the goal.
    :param stats: VecNormalize statistics, or None.
    :return: the minibatch.
    """
    idx, env = drawn.indices[step], drawn.envs[step]
    goals, new_rewards = drawn.goals[step], drawn.rewards[step]
    n_relabelled = new_rewards.shape[0]
    batch_size = idx.shape[0]
    first = batch_size - n_relabelled

    def take(store: Any) -> Any:
        out = {key: value[idx, env] for key, value in store.items()}
        if n_relabelled:
            out[goal_key] = out[goal_key].at[first:].set(goals.astype(out[goal_key].dtype))
        return out

    rewards = data.rewards[idx, env]
    if n_relabelled:
        rewards = rewards.at[first:].set(new_rewards.astype(rewards.dtype))
    return Transitions(
        observations=normalize_obs(take(data.observations), stats),
        actions=data.actions[idx, env],
        next_observations=normalize_obs(take(data.next_observations), stats),
        rewards=normalize_reward(rewards, stats).astype(jnp.float32),
        dones=(data.dones[idx, env] * (1.0 - data.timeouts[idx, env])).astype(jnp.float32),
        discounts=jnp.full((batch_size,), gamma, jnp.float32),
    )
