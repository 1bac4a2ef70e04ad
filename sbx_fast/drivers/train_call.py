"""The boundary around the off-policy training call, shared by the host and the device drivers.

One training phase is ONE compiled call: it writes the freshly collected transitions into the device replay
buffer, runs all ``gradient_steps`` updates in a ``lax.fori_loop`` (sampling each minibatch on the device), and
draws the next exploration action with the new actor. The number of steps and the learning rate are traced
inputs, so neither ``gradient_steps=-1`` nor a schedule ever recompiles. Every host input travels in one packed
buffer (:mod:`sbx_fast.common.host_transfer`). The algorithm enters only through its
:class:`~sbx_fast.drivers.contract.OffPolicyCore`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from sbx_fast.common.buffers import (
    DrawnBatches,
    NormStats,
    ReplayData,
    drawn_transitions,
    insert_chunk,
    sample_transitions,
)
from sbx_fast.common.finite import nonfinite_code
from sbx_fast.common.host_transfer import (
    PackedLayout,
    to_host_result,
    unpack,
)
from sbx_fast.drivers.contract import OffPolicyCore

NONFINITE = "nonfinite"  # the metric :func:`train_phase` adds: sbx_fast.common.finite.nonfinite_code of the phase


def train_phase(
    fns: OffPolicyCore,
    batch_size: int,
    gamma: float,
    n_steps: int,
    state: Any,
    data: ReplayData,
    chunk: ReplayData,
    chunk_count: jax.Array,
    chunk_pos: jax.Array,
    pos: jax.Array,
    full: jax.Array,
    gradient_steps: jax.Array,
    learning_rate: jax.Array,
    stats: NormStats | None,
    next_obs: Any,
    sde_noise: jax.Array | None = None,
    static_steps: int | None = None,
    drawn: DrawnBatches | None = None,
    reset: jax.Array | None = None,
) -> tuple[Any, ReplayData, dict[str, jax.Array], jax.Array, jax.Array | None]:
    """Insert the staged transitions, (with ``reset``) re-initialise the networks, run ``gradient_steps`` updates, then
    draw the exploration action for the envs' current observations with the new actor (pure; compiled by the driver).

    Drawing that action here saves the rollout's next ``predict()`` call, a separate device dispatch
    that would otherwise wait for these updates anyway. With gSDE that action is the first of the next rollout,
    which starts with fresh exploration matrices (SB3's ``reset_noise`` at the start of ``collect_rollouts``): they
    are drawn here, from the updated log_std, and returned for the driver to hold.

    :param fns: the algorithm's functions (an :class:`~sbx_fast.drivers.contract.OffPolicyCore`).
    :param batch_size: minibatch size (static).
    :param gamma: discount (static).
    :param n_steps: n-step return length (static).
    :param state: the algorithm state; its ``key`` drives sampling and updates.
    :param data: the replay storage.
    :param chunk: staged transitions to write first.
    :param chunk_count: valid rows of the chunk.
    :param chunk_pos: ring position of the chunk's first row.
    :param pos: ring write position after the chunk.
    :param full: whether the ring has wrapped.
    :param gradient_steps: number of updates (traced).
    :param learning_rate: learning rate (traced).
    :param stats: VecNormalize statistics or None.
    :param next_obs: the envs' current observations (as ``predict`` sees them).
    :param sde_noise: gSDE only: the matrices held now, shape (n_envs, latent_dim, action_dim) (only their shape
        is used); None without gSDE.
    :param static_steps: None, or ``gradient_steps`` known at compile time (the caller guarantees they are equal):
        the loop then has a fixed trip count (see :func:`sbx_fast.drivers.host_off_policy.static_loop_length`).
    :param drawn: minibatches the buffer drew on the host (Hindsight Experience Replay: rows, new goals and
        rewards; see ``ReplayBuffer.draw_batches``), one per gradient step; None to sample on the device.
    :param reset: ``param_resets`` only: a traced bool, whether this phase starts with ``fns.reset_networks`` (one
        ``lax.cond``: a reset never recompiles); None (no resets configured) adds nothing to the program.
    :return: (state, storage, metrics averaged over the updates (plus ``NONFINITE``), actions in [-1, 1] for
        ``next_obs``, the fresh gSDE matrices or None).
    """
    data = insert_chunk(data, chunk, chunk_count, chunk_pos)
    n_before = getattr(state, "n_updates", None)
    if reset is not None:
        state = jax.lax.cond(reset, fns.reset_networks, lambda s: s, state)

    def minibatch(step: jax.Array, sample_key: jax.Array) -> Any:
        if drawn is not None:
            return drawn_transitions(data, drawn, step, gamma, stats=stats)
        return sample_transitions(data, sample_key, batch_size, pos, full, gamma, n_steps, stats)

    def one_step(step: jax.Array, carry: tuple[Any, dict[str, jax.Array]]):
        state, sums = carry
        key, sample_key, update_key = update_keys(state.key)
        state, metrics = fns.update(state.replace(key=key), minibatch(step, sample_key), update_key, learning_rate, step)
        return state, jax.tree_util.tree_map(jnp.add, sums, metrics)

    metric_shapes = jax.eval_shape(lambda s: fns.update(s, minibatch(0, s.key), s.key, learning_rate, 0)[1], state)
    zeros = jax.tree_util.tree_map(lambda m: jnp.zeros(m.shape, m.dtype), metric_shapes)
    trip_count = gradient_steps if static_steps is None else static_steps
    state, sums = jax.lax.fori_loop(0, trip_count, one_step, (state, zeros))
    # Means over the steps that computed each value: actor and alpha losses exist on policy steps only.
    n_steps_done = jnp.maximum(gradient_steps, 1).astype(jnp.float32)
    metric_spec = fns.metrics
    flag = metric_spec.policy_flag
    n_policy = jnp.maximum(sums.pop(flag, n_steps_done), 1.0) if flag in sums else n_steps_done
    means = {name: value / (n_policy if name in metric_spec.policy_step else n_steps_done) for name, value in sums.items()}
    # One more scalar, in this same call: whether a loss or any parameter of the new state is NaN or inf (read by the
    # drivers once computed: no extra device sync; see sbx_fast.common.finite).
    means[NONFINITE] = nonfinite_code(means, state, parameter_check_due(n_before, state))
    key, act_key = jax.random.split(state.key)
    actor_variables = fns.actor_variables(state)
    if sde_noise is None:
        actions = fns.act(actor_variables, next_obs, act_key, False)
    else:
        key, noise_key = jax.random.split(key)
        sde_noise = fns.sample_exploration_noise(actor_variables, noise_key, sde_noise.shape[0])
        actions = fns.act(actor_variables, next_obs, act_key, False, matrices_for_batch(sde_noise, next_obs))
    return state.replace(key=key), data, means, actions, sde_noise


# The parameters are read for NaN/inf once every this many gradient steps (the losses at every call).
PARAMETER_CHECK_EVERY = 64


def parameter_check_due(n_before: jax.Array | None, state: Any) -> jax.Array | bool:
    """Whether this training call reads the new parameters for NaN/inf (traced): when its updates crossed a
    multiple of :data:`PARAMETER_CHECK_EVERY`; always for a state without an ``n_updates`` counter.

    :param n_before: the state's update counter before the call, or None.
    :param state: the state after the call.
    """
    if n_before is None:
        return True
    return (n_before // PARAMETER_CHECK_EVERY) != (state.n_updates // PARAMETER_CHECK_EVERY)


def reset_due(param_resets: list[int] | None, resets_done: int, num_timesteps: int) -> bool:
    """SBX's rule for ``param_resets``, checked at each training call: reset when the env step count has reached
    the next listed one (at most one reset per call; the list in increasing order).

    :param param_resets: the env steps of the resets, or None.
    :param resets_done: how many have been done.
    :param num_timesteps: the env steps so far.
    :return: whether this training call resets.
    """
    return bool(param_resets) and resets_done < len(param_resets) and num_timesteps >= param_resets[resets_done]


def reset_due_traced(param_resets: tuple[int, ...], resets_done: jax.Array, num_timesteps: jax.Array) -> jax.Array:
    """:func:`reset_due` on traced counters (the device driver's clock).

    :param param_resets: the env steps of the resets (static, not empty).
    :param resets_done: int32 scalar.
    :param num_timesteps: int32 scalar.
    :return: bool scalar.
    """
    thresholds = jnp.asarray((*param_resets, 2**31 - 1), jnp.int32)  # the sentinel is never reached
    return (resets_done < len(param_resets)) & (num_timesteps >= thresholds[jnp.minimum(resets_done, len(param_resets))])


def policy_steps_in(done: int, steps: int, delay: int) -> int:
    """How many of the updates ``done + 1 .. done + steps`` are policy steps: those whose 1-based index is a
    multiple of ``policy_delay`` (as the SAC family's ``update`` decides on the device)."""
    return (done + steps) // delay - done // delay


def update_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One gradient step's keys: (the state's next key, the minibatch's, the update's). The updates never change
    the state's key otherwise, so the key after n steps depends on n alone (see :func:`act_after_updates`)."""
    key, sample_key, update_key = jax.random.split(key, 3)
    return key, sample_key, update_key


def act_after_updates(
    fns: OffPolicyCore, actor_variables: Any, key: jax.Array, gradient_steps: jax.Array, next_obs: Any
) -> jax.Array:
    """The exploration action :func:`train_phase` draws after ``gradient_steps`` updates that leave the actor as it
    is (critic-only steps between policy steps), computed without them: same actor, same key, same values (pure).

    :param fns: the algorithm's functions.
    :param actor_variables: the actor's variables before (and so after) those updates.
    :param key: the state's key before them.
    :param gradient_steps: their number (traced).
    :param next_obs: the envs' current observations.
    :return: actions in [-1, 1].
    """
    key = jax.lax.fori_loop(0, gradient_steps, lambda _, k: update_keys(k)[0], key)
    _, act_key = jax.random.split(key)
    return fns.act(actor_variables, next_obs, act_key, False)


def train_phase_packed(
    fns: OffPolicyCore,
    batch_size: int,
    gamma: float,
    n_steps: int,
    layout: PackedLayout,
    state: Any,
    data: ReplayData,
    host_inputs: jax.Array,
    sde_noise: jax.Array | None = None,
    static_steps: int | None = None,
) -> tuple[Any, ReplayData, dict[str, jax.Array], jax.Array, jax.Array | None]:
    """:func:`train_phase` with every host input in one buffer (one host->device copy per call, see
    :mod:`sbx_fast.common.host_transfer`).

    :param layout: the buffer's layout (static): it packs (chunk, counters, learning_rate, stats, next_obs, drawn),
        counters being int32 [chunk_count, chunk_pos, pos, full, gradient_steps] and, with ``param_resets``, a sixth,
        the reset flag; drawn the host-drawn minibatches or None (see :func:`train_phase`).
    :param host_inputs: the packed buffer.
    :param static_steps: as in :func:`train_phase`.
    :return: as :func:`train_phase`.
    """
    chunk, counters, learning_rate, stats, next_obs, drawn = unpack(host_inputs, layout)
    chunk_count, chunk_pos, pos, full, gradient_steps = (counters[i] for i in range(5))
    reset = counters[5] != 0 if counters.shape[0] > 5 else None  # the layout is static: so is this test
    return train_phase(
        fns,
        batch_size,
        gamma,
        n_steps,
        state,
        data,
        chunk,
        chunk_count,
        chunk_pos,
        pos,
        full != 0,
        gradient_steps,
        learning_rate,
        stats,
        next_obs,
        sde_noise,
        static_steps,
        drawn,
        reset,
    )


def matrices_for_batch(sde_noise: jax.Array, obs: Any) -> jax.Array:
    """One gSDE matrix per observation when the batch has one row per env; otherwise the first env's matrix for
    all rows (SB3 uses its single ``exploration_mat`` when the batch size differs from the number of matrices).

    :param sde_noise: matrices, shape (n_envs, latent_dim, action_dim).
    :param obs: a batch of observations (array or dict of arrays).
    :return: (batch, latent_dim, action_dim) or (latent_dim, action_dim).
    """
    batch = jax.tree_util.tree_leaves(obs)[0].shape[0]
    return sde_noise if batch == sde_noise.shape[0] else sde_noise[0]


def compile_acting(fns: Any, host: Any) -> tuple[Any, Any]:
    """``predict()``'s two compiled calls, shared by every host driver: the mode, and a sample that also returns the
    advanced key. Their actions leave the call in host memory on a GPU (``host``: see
    :func:`sbx_fast.common.host_transfer.host_result_sharding`).

    :param fns: the algorithm's core (its ``act(variables, obs, key, deterministic)``).
    :param host: the host sharding, or None.
    :return: (jitted act_deterministic(variables, obs), jitted act_stochastic(variables, obs, key) -> (actions, key)).
    """

    def act_deterministic(variables: Any, obs: Any) -> jax.Array:
        return to_host_result(fns.act(variables, obs, None, True), host)

    def act_stochastic(variables: Any, obs: Any, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        key, sub = jax.random.split(key)
        return to_host_result(fns.act(variables, obs, sub, False), host), key

    return jax.jit(act_deterministic), jax.jit(act_stochastic)
