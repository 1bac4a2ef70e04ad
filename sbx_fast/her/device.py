"""Hindsight Experience Replay inside the compiled training loop, for JAX goal envs (the device driver).

With a JAX env (``TendonNeckMJX(goal_conditioned=True)``, or any :class:`~sbx_fast.envs.jax_env.JaxEnv` with a
Dict observation and a pure-JAX ``compute_reward``), the device driver keeps the episode index on the device and
draws the relabelled minibatches there, with the same distribution as :class:`~sbx_fast.her.HerReplayBuffer` on
the host (SB3's): only transitions of finished episodes whose first row is still stored are drawn, a fraction
``1 - 1 / (n_sampled_goal + 1)`` of each minibatch gets a goal achieved in the same episode (``future``: from
the transition itself to the episode's end, ``final``: the last one, ``episode``: any), and the env's
``compute_reward(next achieved goal, new goal, info)`` rewards them, in the same compiled call.

The index is lazy so that a step costs O(n_envs), not O(buffer): each stored row keeps the ring row where its
episode started (``ep_start``, SB3's), and the episode's length is written once, at its start row, when it ends
(``start_length``; 0 while it runs, and reset to 0 when the ring overwrites that row). A row is drawable when
its start row holds a length that reaches it (``(row - start) % size < length``): an episode is dropped whole
as soon as the ring overwrites its first row, as SB3's ``add`` drops it.

The JAX env's ``compute_reward`` contract: ``compute_reward(achieved_goal, desired_goal, info)`` on goals of
shape (batch, goal_dim), returning (batch,) rewards; ``info`` is ``{}``, or with ``copy_info_dict=True`` the
transitions' ``state.metrics`` (a dict of (batch,) arrays: a JAX env's per-step info), as SB3 passes copies of
the info dicts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from sbx_fast.common.buffers import DrawnBatches, ReplayData
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.her.goal_sampling import NO_EPISODE_MESSAGE, n_relabelled
from sbx_fast.her.goal_selection_strategy import GoalSelectionStrategy

__all__ = [
    "NO_EPISODE",
    "DeviceHerSpec",
    "after_chunk",
    "carried_index",
    "EpisodeIndex",
    "draw_relabelled",
    "drawable",
    "empty_index",
    "index_from_buffer",
    "index_to_buffer",
    "record_step",
    "spec_for",
]


#: The metric a device training phase adds with relabelling: 1 when no episode had ended (the phase did no update).
NO_EPISODE = "her_no_episode"


class EpisodeIndex(struct.PyTreeNode):
    """The device episode index of a replay ring (per env column).

    :param ep_start: (size, n_envs) int32: ring row where each stored row's episode started (SB3's ``ep_start``).
    :param start_length: (size, n_envs) int32: at an episode's start row, its length once it ended; else 0.
    :param current_start: (n_envs,) int32: start row of the running episodes.
    :param infos: with ``copy_info_dict``: the transitions' ``state.metrics``, leaves (size, n_envs, ...); else None.
    """

    ep_start: jax.Array
    start_length: jax.Array
    current_start: jax.Array
    infos: Any = None


@dataclass(frozen=True)
class DeviceHerSpec:
    """The static part of device relabelling (closed over by the compiled chunk).

    :param n_sampled_goal: virtual transitions per real one.
    :param strategy: the goal selection strategy.
    :param compute_reward: the JAX env's pure ``compute_reward(achieved_goal, desired_goal, info)``.
    :param copy_info_dict: store ``state.metrics`` per transition and pass it as ``info``.
    """

    n_sampled_goal: int
    strategy: GoalSelectionStrategy
    compute_reward: Any
    copy_info_dict: bool = False


def empty_index(size: int, n_envs: int, info_example: Any = None) -> EpisodeIndex:
    """An index with no episode.

    :param size: ring rows.
    :param n_envs: env columns.
    :param info_example: with ``copy_info_dict``: one step's ``state.metrics`` (leaves with leading axis n_envs).
    :return: the index.
    """
    infos = None
    if info_example is not None:
        infos = jax.tree_util.tree_map(lambda x: jnp.zeros((size, *jnp.shape(x)), jnp.asarray(x).dtype), info_example)
    zeros = jnp.zeros((size, n_envs), jnp.int32)
    return EpisodeIndex(ep_start=zeros, start_length=zeros, current_start=jnp.zeros((n_envs,), jnp.int32), infos=infos)


def record_step(index: EpisodeIndex, pos: jax.Array, dones: jax.Array, active: jax.Array, info: Any = None) -> EpisodeIndex:
    """The index after one vec-env step is written at ring row ``pos`` (SB3's ``HerReplayBuffer.add``; pure).

    The row's old episode (if ``pos`` was its start) is dropped, the row joins the running episode, and the
    episodes that ended at this step (``dones``: terminations and time-outs) get their length.

    :param index: the index before the step.
    :param pos: ring row written (traced).
    :param dones: (n_envs,) whether each env's episode ended at this step.
    :param active: whether the step happened (traced bool; False leaves the index as it is).
    :param info: with ``copy_info_dict``: the step's ``state.metrics``, stored at ``pos``.
    :return: the new index.
    """
    size, n_envs = index.ep_start.shape
    columns = jnp.arange(n_envs)
    row = jnp.where(active, pos, size)  # out of range: the scatters drop it
    ep_start = index.ep_start.at[row].set(index.current_start, mode="drop")
    start_length = index.start_length.at[row].set(0, mode="drop")
    next_pos = (pos + 1) % size
    ended = jnp.logical_and(active, dones.astype(bool))
    length = (next_pos - index.current_start) % size  # SB3: 0 for an episode as long as the ring
    at = jnp.where(ended, index.current_start, size)
    start_length = start_length.at[at, columns].set(length, mode="drop")
    current_start = jnp.where(ended, next_pos, index.current_start)
    infos = index.infos
    if infos is not None:
        infos = jax.tree_util.tree_map(lambda s, v: s.at[row].set(jnp.asarray(v, s.dtype), mode="drop"), infos, info)
    return EpisodeIndex(ep_start=ep_start, start_length=start_length, current_start=current_start, infos=infos)


def drawable(index: EpisodeIndex) -> tuple[jax.Array, jax.Array]:
    """Each stored row's episode length, 0 where the row cannot be drawn (SB3's ``ep_length``; pure).

    :param index: the index.
    :return: (lengths (size, n_envs) int32, offsets of each row in its episode (size, n_envs) int32).
    """
    size = index.ep_start.shape[0]
    length = jnp.take_along_axis(index.start_length, index.ep_start, axis=0)
    offset = (jnp.arange(size, dtype=jnp.int32)[:, None] - index.ep_start) % size
    return jnp.where(offset < length, length, 0), offset


def draw_relabelled(
    spec: DeviceHerSpec, index: EpisodeIndex, data: ReplayData, key: jax.Array, n_batches: int, batch_size: int
) -> tuple[DrawnBatches, jax.Array]:
    """``n_batches`` relabelled minibatches drawn as :meth:`HerReplayBuffer.draw_batches` draws them (pure).

    Rows are uniform with replacement among the drawable ones (an inverse-CDF draw over their count); the last
    ``n_relabelled(n_sampled_goal, batch_size)`` rows of each minibatch get a new goal and its reward. With no
    drawable row (no episode finished yet) the result is meaningless and the count says so.

    :param spec: the static relabelling spec.
    :param index: the episode index.
    :param data: the replay storage (Dict observations with ``achieved_goal``).
    :param key: PRNG key.
    :param n_batches: minibatches (static).
    :param batch_size: rows per minibatch (static).
    :return: (the minibatches, the number of drawable rows).
    """
    size, n_envs = index.ep_start.shape
    lengths, offsets = drawable(index)
    flat_lengths = lengths.reshape(-1)
    cumulative = jnp.cumsum((flat_lengths > 0).astype(jnp.int32))
    count = cumulative[-1]
    key_rows, key_goals = jax.random.split(key)
    u = jax.random.randint(key_rows, (n_batches, batch_size), 0, jnp.maximum(count, 1))
    flat = jnp.minimum(jnp.searchsorted(cumulative, u, side="right"), size * n_envs - 1).astype(jnp.int32)
    rows, envs = flat // n_envs, flat % n_envs
    n_virtual = n_relabelled(spec.n_sampled_goal, batch_size)
    achieved = data.next_observations["achieved_goal"]
    goal_shape = achieved.shape[2:]
    if n_virtual == 0:
        goals = jnp.zeros((n_batches, 0, *goal_shape), achieved.dtype)
        return DrawnBatches(rows, envs, goals, jnp.zeros((n_batches, 0), jnp.float32)), count
    v_rows, v_envs = rows[:, batch_size - n_virtual :], envs[:, batch_size - n_virtual :]
    length, current = flat_lengths[v_rows * n_envs + v_envs], offsets[v_rows, v_envs]
    if spec.strategy == GoalSelectionStrategy.FINAL:
        goal_offset = length - 1
    elif spec.strategy == GoalSelectionStrategy.FUTURE:
        goal_offset = jax.random.randint(key_goals, length.shape, current, jnp.maximum(length, current + 1))
    elif spec.strategy == GoalSelectionStrategy.EPISODE:
        goal_offset = jax.random.randint(key_goals, length.shape, 0, jnp.maximum(length, 1))
    else:
        raise ValueError(f"Strategy {spec.strategy} for sampling goals not supported!")
    goal_rows = (index.ep_start[v_rows, v_envs] + goal_offset) % size
    goals = achieved[goal_rows, v_envs]
    info: Any = {}
    if index.infos is not None:
        info = jax.tree_util.tree_map(lambda s: s[v_rows, v_envs].reshape(-1, *s.shape[2:]), index.infos)
    flat_goals = goals.reshape(-1, *goal_shape)
    rewards = spec.compute_reward(achieved[v_rows, v_envs].reshape(-1, *goal_shape), flat_goals, info)
    rewards = jnp.asarray(rewards, jnp.float32).reshape(n_batches, n_virtual)
    return DrawnBatches(rows, envs, goals, rewards), count


# ---------------------------------------------------------------------------------------------
# The host side: which buffers relabel on the device, and the index to and from the host buffer
# ---------------------------------------------------------------------------------------------


def spec_for(buffer: Any, env: Any) -> DeviceHerSpec | None:
    """The device relabelling of ``buffer`` on the JAX env ``env``, or None when ``buffer`` is not a HER buffer.

    :param buffer: the model's replay buffer.
    :param env: the batched JAX env (its ``unwrapped.compute_reward`` must be pure JAX).
    :return: the spec, or None.
    """
    from sbx_fast.her.her_replay_buffer import HerReplayBuffer

    if not isinstance(buffer, HerReplayBuffer):
        return None
    compute_reward = getattr(env.unwrapped, "compute_reward", None)
    if not callable(compute_reward):
        raise SbxFastInputError(
            f"HerReplayBuffer on a JAX env needs the env's compute_reward(achieved_goal, desired_goal, info) as a pure "
            f"JAX function; {type(env.unwrapped).__name__} has none: add it, or train on a gymnasium goal env"
        )
    _check_compute_reward(compute_reward, buffer.observation_space["achieved_goal"], type(env.unwrapped).__name__)
    return DeviceHerSpec(
        n_sampled_goal=int(buffer.n_sampled_goal),
        strategy=buffer.goal_selection_strategy,
        compute_reward=compute_reward,
        copy_info_dict=bool(buffer.copy_info_dict),
    )


def _check_compute_reward(compute_reward: Any, goal_space: Any, name: str) -> None:
    """Trace ``compute_reward`` on a batch of 2 goals: a clear error when it is not pure JAX or not vectorized."""
    goals = jax.ShapeDtypeStruct((2, *goal_space.shape), jnp.float32)
    try:
        out = jax.eval_shape(lambda a, d: compute_reward(a, d, {}), goals, goals)
    except Exception as error:  # noqa: BLE001 (any failure to trace is the user's function)
        raise SbxFastInputError(
            f"HerReplayBuffer on a JAX env traces {name}.compute_reward(achieved_goal, desired_goal, info) inside the "
            f"compiled loop: it must be a pure JAX function of (batch, goal_dim) goals (jax.numpy, no NumPy "
            f"conversion); tracing it failed with {type(error).__name__}: {error}"
        ) from error
    if getattr(out, "shape", None) not in ((2,), (2, 1)):
        raise SbxFastInputError(
            f"{name}.compute_reward must be vectorized (HER calls it on a batch): given 2 goals of shape "
            f"{goal_space.shape}, it returned {getattr(out, 'shape', out)}; return one reward per goal"
        )


def index_from_buffer(buffer: Any, info_example: Any = None) -> EpisodeIndex:
    """The device index of a host :class:`HerReplayBuffer`'s episode index (its ``ep_start`` / ``ep_length``).

    :param buffer: the buffer.
    :param info_example: with ``copy_info_dict``: one step's ``state.metrics`` (its stored infos start at zero:
        a gymnasium env's info dicts have no JAX form).
    :return: the index.
    """
    ep_start = np.asarray(buffer.ep_start, np.int64)
    ep_length = np.asarray(buffer.ep_length, np.int64)
    start_length = np.zeros(ep_start.shape, np.int32)
    rows, columns = np.nonzero(ep_length > 0)
    start_length[ep_start[rows, columns], columns] = ep_length[rows, columns]
    index = empty_index(ep_start.shape[0], ep_start.shape[1], info_example)
    return index.replace(
        ep_start=jnp.asarray(ep_start, jnp.int32),
        start_length=jnp.asarray(start_length),
        current_start=jnp.asarray(np.asarray(buffer._current_ep_start), jnp.int32),
    )


def index_to_buffer(buffer: Any, index: EpisodeIndex) -> None:
    """Write the device index back into the host buffer (so that it saves, loads and trains on the host as if it
    had stored the transitions itself).

    :param buffer: the :class:`HerReplayBuffer` whose storage the device wrote.
    :param index: the device index.
    """
    lengths, _ = drawable(index)
    buffer.ep_start = np.array(index.ep_start, np.int64)
    buffer.ep_length = np.array(lengths, np.int64)
    buffer._current_ep_start = np.array(index.current_start, np.int64)
    buffer._next_achieved = np.array(buffer.data.next_observations["achieved_goal"])
    buffer._valid = None


def carried_index(spec: DeviceHerSpec | None, buffer: Any, env_states: Any, previous: EpisodeIndex | None = None) -> Any:
    """The index a device run starts or goes on with: the host buffer's (which a loaded replay buffer may have
    replaced), the device infos of ``previous`` kept; None without relabelling.

    :param spec: the run's relabelling spec, or None.
    :param buffer: the model's replay buffer.
    :param env_states: the worlds' states (their ``metrics`` shape the stored infos).
    :param previous: the index the last run ended with, or None.
    :return: the index, or None.
    """
    if spec is None:
        return None
    index = index_from_buffer(buffer, env_states.metrics if spec.copy_info_dict else None)
    if previous is not None and previous.infos is not None and index.infos is not None:
        index = index.replace(infos=previous.infos)
    return index


def after_chunk(buffer: Any, index: EpisodeIndex, metrics: dict, trained: Any) -> None:
    """The host's side of a compiled chunk: the index back into the buffer, and SB3's error when a training phase
    came before any episode had ended (that phase did no update).

    :param buffer: the model's :class:`HerReplayBuffer`.
    :param index: the chunk's final index.
    :param metrics: the chunk's per-step metrics (with :data:`NO_EPISODE`).
    :param trained: per step, whether a training phase ran.
    """
    index_to_buffer(buffer, index)
    if np.any(np.asarray(metrics[NO_EPISODE])[np.asarray(trained)]):
        raise RuntimeError(NO_EPISODE_MESSAGE)
