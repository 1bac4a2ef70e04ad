"""Device driver: whole training runs compiled on the accelerator, for one seed or many at once.

When an algorithm is given a JAX env (``SAC("MlpPolicy", Pendulum(), n_envs=16)``; see
:func:`sbx_fast.envs.batched.is_jax_env`), ``learn()`` comes here instead of the host loop. It compiles
one *chunk* of K vec-env steps as a ``lax.scan``: each step picks the action (uniform before
``learning_starts``, else the policy's), steps the N worlds, writes the transition into the device replay
buffer and, every ``train_freq`` steps, runs ``gradient_steps`` updates through the very function the host
driver compiles (:func:`sbx_fast.drivers.train_call.train_phase`), so both drivers apply the same updates to
the same transitions. Between chunks the host replays the chunk's per-step records to the callbacks (one
``on_step`` per vec-env step, as SB3 counts them), the episode statistics and the logger.

What differs from the host loop, on purpose:

- callbacks and the logger see the model as it is at the end of its chunk (``model.device_chunk_steps``,
  default ``min(1000, steps / 4)`` vec-env steps, bounds that lag); a callback that stops training stops it
  at the end of the chunk;
- the learning-rate schedule is evaluated on the host for every step of the chunk and passed in, so any
  Python schedule works and a changing rate never recompiles;
- ``train_freq`` must count steps (an episode count differs between worlds and seeds), and ``action_noise``
  is not supported;
- ``HerReplayBuffer`` relabels inside the chunk (:mod:`sbx_fast.her.device`: the episode index on the device, the
  env's pure-JAX ``compute_reward``), and the host buffer's index is brought up to date after each chunk.

Many seeds (:func:`sbx_fast.drivers.seeds.train_seeds`) vmap the same chunk over a leading seed axis. Everything that decides
control flow stays *outside* that axis: the step clock, the ring position, the "was there a training
phase" flag and the algorithm's update counter ``n_updates`` (which times ``policy_delay``) are shared, so
every ``lax.cond`` (warm-up, train every ``train_freq``, policy delay) stays a branch instead of becoming a
select that runs both sides. Keys are threefry (JAX's default), whose streams under vmap are those of each
key alone; with several devices the seed axis is sharded across them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from sbx_fast.common.buffers import ReplayBuffer, ReplayData, insert_chunk
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.finite import check_device_code, get_nonfinite_policy
from sbx_fast.common.interrupts import critical_section
from sbx_fast.common.type_aliases import TrainFrequencyUnit
from sbx_fast.drivers.base import begin_learn
from sbx_fast.drivers.contract import LearnCall
from sbx_fast.drivers.device_replay import ChunkRecord, replay_chunk
from sbx_fast.drivers.host_off_policy import HostOffPolicyDriver
from sbx_fast.drivers.schedule import learning_rates_after
from sbx_fast.drivers.train_call import NONFINITE, reset_due_traced, train_phase
from sbx_fast.drivers.train_log import phase_means, record_train_metrics
from sbx_fast.envs.batched import BatchedJaxEnv
from sbx_fast.envs.jax_env import State
from sbx_fast.her import device as her_device

__all__ = [
    "ChunkRecord",
    "DeviceOffPolicyDriver",
    "Clock",
    "OffPolicyCarry",
    "OffPolicySpec",
    "learn_off_policy",
    "off_policy_chunk",
]


class OffPolicyCarry(struct.PyTreeNode):
    """What one seed carries from step to step (vmapped over seeds by :func:`sbx_fast.drivers.seeds.train_seeds`)."""

    algo: Any  # the algorithm's state; its n_updates is shared between seeds (see shared_axes)
    data: ReplayData  # replay storage, leading axes (buffer_size // n_envs, n_envs)
    env: State  # the worlds' states, leading axis n_envs
    action: jax.Array  # (n_envs, action_dim): the policy's action for env.obs, drawn by the last training phase
    ep_return: jax.Array  # (n_envs,) float32: return of the running episodes
    ep_length: jax.Array  # (n_envs,) int32
    key: jax.Array  # warm-up actions (apart from algo.key, as the host draws them from NumPy)
    episodes: her_device.EpisodeIndex | None = None  # HerReplayBuffer: the episode index on the device; else None


class Clock(struct.PyTreeNode):
    """Counters shared by every seed: they decide the control flow, so they are never vmapped."""

    num_timesteps: jax.Array  # int32: env steps over all worlds, as model.num_timesteps
    rollout_steps: jax.Array  # int32: vec-env steps since learn() started (train_freq counts them)
    pos: jax.Array  # int32: ring write position of the replay buffer
    full: jax.Array  # bool: whether the ring has wrapped
    prefetched: jax.Array  # bool: the last step ended with a training phase, so carry.action is fresh
    resets_done: jax.Array | None = None  # int32 with param_resets (model.reset_idx), else None (nothing in the program)


@dataclass(frozen=True)
class OffPolicySpec:
    """Static description of a device-driver run of a replay-buffer algorithm (closed over by the chunk).

    :param fns: the algorithm's functions (``init`` / ``act`` / ``update`` / ``actor_variables``).
    :param env: the batched env.
    :param batch_size: minibatch size.
    :param gamma: discount.
    :param n_steps: n-step return length.
    :param learning_starts: env steps with uniform random actions, before any update.
    :param train_freq: vec-env steps between training phases.
    :param gradient_steps: updates per training phase (already resolved from -1).
    :param handle_timeouts: store time-outs apart from terminations (bootstrap truncated episodes).
    :param low: lower action bounds (float32).
    :param high: upper action bounds (float32).
    :param param_resets: env steps of SBX's network resets (see :func:`sbx_fast.drivers.train_call.reset_due`); ().
    :param her: HerReplayBuffer: the relabelling drawn on the device (:mod:`sbx_fast.her.device`); else None.
    """

    fns: Any
    env: BatchedJaxEnv
    batch_size: int
    gamma: float
    n_steps: int
    learning_starts: int
    train_freq: int
    gradient_steps: int
    handle_timeouts: bool
    low: np.ndarray = field(repr=False)
    high: np.ndarray = field(repr=False)
    param_resets: tuple[int, ...] = ()
    her: her_device.DeviceHerSpec | None = None


def off_policy_chunk(
    spec: OffPolicySpec, carry: OffPolicyCarry, clock: Clock, learning_rates: jax.Array, n_active: jax.Array
) -> tuple[OffPolicyCarry, Clock, ChunkRecord, jax.Array]:
    """Run ``len(learning_rates)`` vec-env steps of collection and training as one ``lax.scan`` (pure).

    Steps past ``n_active`` do nothing, so the last, shorter chunk of a run reuses the same program. The replay
    storage is written at the top level of the scan's body and only read inside its branches: a branch that
    returned it would make XLA copy the whole buffer at every step.

    :param spec: the static description.
    :param carry: per-seed state.
    :param clock: shared counters.
    :param learning_rates: the learning rate of a training phase at each step, shape (K,).
    :param n_active: how many of the K steps to run (traced).
    :return: (carry, clock, per-step records, per-step "a training phase ran" flags, shape (K,)).
    """
    fns, n_envs = spec.fns, spec.env.num_envs
    low, high = jnp.asarray(spec.low), jnp.asarray(spec.high)
    n_actions = low.shape[-1]
    buffer_size = carry.data.actions.shape[0]

    def train(
        algo: Any,
        data: ReplayData,
        clock: Clock,
        lr: jax.Array,
        obs: Any,
        reset: jax.Array | None = None,
        episodes: Any = None,
    ) -> tuple[Any, dict, jax.Array]:
        # The transition is in the storage already: the phase inserts an empty chunk (a no-op XLA removes).
        empty = _row(carry, obs, carry.action, carry.env)
        drawn, gradient_steps = None, jnp.int32(spec.gradient_steps)
        if spec.her is not None:  # relabelled minibatches; no update before an episode has ended (host: an error)
            algo_key, her_key = jax.random.split(algo.key)
            algo = algo.replace(key=algo_key)
            drawn, count = her_device.draw_relabelled(spec.her, episodes, data, her_key, spec.gradient_steps, spec.batch_size)
            gradient_steps = jnp.where(count > 0, gradient_steps, 0)
        state, _, metrics, actions = train_phase(
            fns,
            spec.batch_size,
            spec.gamma,
            spec.n_steps,
            algo,
            data,
            empty,
            jnp.int32(0),
            clock.pos,
            clock.pos,
            clock.full,
            gradient_steps,
            lr,
            None,
            obs,
            drawn=drawn,
            reset=reset,
        )[:4]  # (state, data, metric means, next actions[, gSDE matrices])
        if spec.her is not None:
            metrics = {**metrics, her_device.NO_EPISODE: (count == 0).astype(jnp.int32)}
        return state, metrics, actions

    metric_shapes = jax.eval_shape(
        lambda c: train(c.algo, c.data, clock, learning_rates[0], c.env.obs, None, c.episodes)[1], carry
    )
    zero_metrics = jax.tree_util.tree_map(lambda m: jnp.zeros(m.shape, m.dtype), metric_shapes)

    def env_step(light: OffPolicyCarry, clock: Clock) -> tuple[OffPolicyCarry, Clock, ReplayData, ChunkRecord]:
        key, warm_key = jax.random.split(light.key)

        # The action, chosen as the host driver chooses it (the branch index is shared: a real branch).
        def uniform(algo: Any) -> tuple[Any, jax.Array]:
            return algo, jax.random.uniform(warm_key, (n_envs, n_actions), jnp.float32, -1.0, 1.0)

        def prefetched(algo: Any) -> tuple[Any, jax.Array]:
            return algo, light.action

        def sample(algo: Any) -> tuple[Any, jax.Array]:
            algo_key, sub = jax.random.split(algo.key)
            return algo.replace(key=algo_key), fns.act(fns.actor_variables(algo), light.env.obs, sub, False)

        branch = jnp.where(clock.num_timesteps < spec.learning_starts, 0, jnp.where(clock.prefetched, 1, 2))
        algo, policy_action = jax.lax.switch(branch, (uniform, prefetched, sample), light.algo)
        # The host's round trip: predict() unscales to the env's bounds, the buffer keeps it rescaled to [-1, 1].
        unscaled = low + 0.5 * (policy_action + 1.0) * (high - low)
        # A dimension with low == high is the constant low: scaled to 0, no 0 / 0 (as Policy.scale_action).
        span = high - low
        buffer_action = jnp.where(span > 0, 2.0 * ((unscaled - low) / jnp.where(span > 0, span, 1.0)) - 1.0, 0.0)
        env_action = low + 0.5 * (buffer_action + 1.0) * (high - low)

        env_state = spec.env.step_fn(light.env, env_action)
        row = _row(light, env_state.info["final_obs"], buffer_action, env_state, spec.handle_timeouts)
        clock_after = clock.replace(
            num_timesteps=clock.num_timesteps + n_envs,
            rollout_steps=clock.rollout_steps + 1,
            pos=(clock.pos + 1) % buffer_size,
            full=jnp.logical_or(clock.full, clock.pos + 1 == buffer_size),
        )
        ep_return = light.ep_return + env_state.reward
        ep_length = light.ep_length + 1
        done = env_state.done.astype(bool)
        record = ChunkRecord(
            rewards=env_state.reward,
            dones=env_state.done,
            ep_returns=jnp.where(done, ep_return, 0.0),
            ep_lengths=jnp.where(done, ep_length, 0),
            metrics=zero_metrics,
        )
        light = light.replace(
            algo=algo,
            env=env_state,
            ep_return=jnp.where(done, 0.0, ep_return),
            ep_length=jnp.where(done, 0, ep_length),
            key=key,
        )
        return light, clock_after, row, record

    def skip(light: OffPolicyCarry, clock: Clock) -> tuple[OffPolicyCarry, Clock, ReplayData, ChunkRecord]:
        zeros = jnp.zeros((n_envs,), jnp.float32)
        row = jax.tree_util.tree_map(jnp.zeros_like, _row(light, light.env.obs, light.action, light.env))
        record = ChunkRecord(zeros, zeros, zeros, jnp.zeros((n_envs,), jnp.int32), zero_metrics)
        return light, clock, row, record

    def body(pair: tuple[OffPolicyCarry, Clock], xs: tuple[jax.Array, jax.Array]):
        carry, clock = pair
        lr, index = xs
        active = index < n_active
        light, clock_after, row, record = jax.lax.cond(active, env_step, skip, carry.replace(data=None, episodes=None), clock)
        data = insert_chunk(carry.data, row, active.astype(jnp.int32), clock.pos)
        episodes = carry.episodes  # written at the top level too, as the storage
        if spec.her is not None:
            info = light.env.metrics if spec.her.copy_info_dict else None
            episodes = her_device.record_step(episodes, clock.pos, row.dones[0], active, info)
        do_train = active & (clock_after.rollout_steps % spec.train_freq == 0)
        do_train = do_train & (clock_after.num_timesteps > spec.learning_starts) & (spec.gradient_steps > 0)
        reset = None
        if spec.param_resets:  # shared by the seeds (the clock is): a real branch inside the phase
            reset = do_train & reset_due_traced(spec.param_resets, clock.resets_done, clock_after.num_timesteps)
            clock_after = clock_after.replace(resets_done=clock.resets_done + reset.astype(jnp.int32))

        def with_training(algo: Any) -> tuple[Any, dict, jax.Array]:
            return train(algo, data, clock_after, lr, light.env.obs, reset, episodes)

        def without(algo: Any) -> tuple[Any, dict, jax.Array]:
            return algo, zero_metrics, light.action

        algo, metrics, next_action = jax.lax.cond(do_train, with_training, without, light.algo)
        carry = light.replace(algo=algo, data=data, action=next_action, episodes=episodes)
        record = record.replace(metrics=metrics)
        return (carry, clock_after.replace(prefetched=jnp.where(active, do_train, clock.prefetched))), (record, do_train)

    steps = jnp.arange(learning_rates.shape[0])
    (carry, clock), (records, trained) = jax.lax.scan(body, (carry, clock), (learning_rates, steps))
    return carry, clock, records, trained


def _row(carry: OffPolicyCarry, next_obs: Any, action: jax.Array, env_state: State, handle_timeouts: bool = True) -> Any:
    """One vec-env step as a one-row chunk for :func:`insert_chunk` (leading axes (1, n_envs))."""
    timeouts = env_state.info["truncation"] if handle_timeouts else jnp.zeros_like(env_state.done)
    return jax.tree_util.tree_map(
        lambda x: jnp.asarray(x)[None],
        ReplayData(
            observations=carry.env.obs,
            next_observations=next_obs,
            actions=action,
            rewards=env_state.reward.astype(jnp.float32),
            dones=env_state.done.astype(jnp.float32),
            timeouts=timeouts.astype(jnp.float32),
        ),
    )


def shared_axes(carry: OffPolicyCarry) -> OffPolicyCarry:
    """vmap axes of a carry over seeds: 0 everywhere but the algorithm's update counter, which is shared.

    :param carry: a carry (of one seed, or stacked).
    :return: the same structure with 0 / None leaves, for ``in_axes`` / ``out_axes``.
    """
    axes = jax.tree_util.tree_map(lambda _: 0, carry)
    if hasattr(carry.algo, "n_updates"):
        axes = axes.replace(algo=axes.algo.replace(n_updates=None))
    return axes


# ---------------------------------------------------------------------------------------------
# The host side: learn() of one model
# ---------------------------------------------------------------------------------------------


@dataclass
class DeviceRun:
    """What a model keeps between device-driver learn() calls (attribute ``_jit_device``: the ``_jit``
    prefix keeps it out of saved files, as compiled functions are)."""

    spec: OffPolicySpec
    chunk: Any  # the jitted chunk
    carry: OffPolicyCarry | None = None
    clock: Clock | None = None


def make_spec(model: Any) -> OffPolicySpec:
    """The static description of ``model``'s device-driver run (checks what the device driver supports).

    :param model: an off-policy algorithm whose env is a :class:`BatchedJaxEnv`.
    :return: the spec.
    """
    if model.train_freq.unit != TrainFrequencyUnit.STEP:
        raise SbxFastInputError(
            f"The device driver needs train_freq in steps, got {model.train_freq}: episodes end at different "
            "steps in different worlds; use train_freq=(n, 'step')"
        )
    her = her_device.spec_for(model.replay_buffer, model.env)
    if her is None and type(model.replay_buffer).draw_batches is not ReplayBuffer.draw_batches:
        raise SbxFastInputError(
            f"{type(model.replay_buffer).__name__} draws its minibatches on the host: not supported with a JAX env "
            "(device driver); use a gymnasium env or VecEnv (HerReplayBuffer itself relabels on the device)"
        )
    if getattr(model, "use_sde", False):
        raise SbxFastInputError("gSDE (use_sde=True) is not supported with a JAX env (device driver) yet: use use_sde=False")
    if model.action_noise is not None:
        raise SbxFastInputError("action_noise is not supported with a JAX env (device driver): use action_noise=None")
    env: BatchedJaxEnv = model.env
    gradient_steps = model.gradient_steps if model.gradient_steps >= 0 else model.train_freq.frequency * env.num_envs
    space = model.action_space
    return OffPolicySpec(
        fns=model._fns,
        env=env,
        batch_size=int(model.batch_size),
        gamma=float(model.gamma),
        n_steps=int(getattr(model.replay_buffer, "n_steps", 1)),
        learning_starts=int(model.learning_starts),
        train_freq=int(model.train_freq.frequency),
        gradient_steps=int(gradient_steps),
        handle_timeouts=bool(model.replay_buffer.handle_timeout_termination),
        low=np.asarray(space.low, np.float32).reshape(-1),
        high=np.asarray(space.high, np.float32).reshape(-1),
        param_resets=tuple(getattr(model, "param_resets", None) or ()),
        her=her,
    )


def _same_spec(a: OffPolicySpec, b: OffPolicySpec) -> bool:
    fields = (
        "fns",
        "env",
        "batch_size",
        "gamma",
        "n_steps",
        "learning_starts",
        "train_freq",
        "gradient_steps",
        "param_resets",
        "her",
    )
    return all(getattr(a, f) is getattr(b, f) or getattr(a, f) == getattr(b, f) for f in fields) and (
        a.handle_timeouts == b.handle_timeouts and np.array_equal(a.low, b.low) and np.array_equal(a.high, b.high)
    )


def run_for(model: Any) -> DeviceRun:
    spec = make_spec(model)
    run = getattr(model, "_jit_device", None)
    if run is None or not _same_spec(run.spec, spec):
        # A changed hyperparameter compiles a new chunk; the run goes on from where it was.
        chunk = jax.jit(partial(off_policy_chunk, spec), donate_argnums=(0,))
        run = DeviceRun(spec=spec, chunk=chunk, carry=None if run is None else run.carry)
        model._jit_device = run
    return run


def fresh_carry(model: Any, env_states: State, key: jax.Array) -> OffPolicyCarry:
    n_envs = model.env.num_envs
    buffer = model.replay_buffer
    buffer.flush()
    return OffPolicyCarry(
        algo=model.state,
        data=buffer.data,
        env=env_states,
        action=jnp.zeros((n_envs, model.action_space.shape[0]), jnp.float32),
        ep_return=jnp.zeros((n_envs,), jnp.float32),
        ep_length=jnp.zeros((n_envs,), jnp.int32),
        key=key,
        episodes=her_device.carried_index(her_device.spec_for(buffer, model.env), buffer, env_states),
    )


def chunk_steps_for(model: Any, remaining_vec_steps: int) -> int:
    chosen = getattr(model, "device_chunk_steps", None)
    if chosen is not None:
        if not isinstance(chosen, (int, np.integer)) or chosen < 1:
            raise SbxFastInputError(f"device_chunk_steps must be an int >= 1, got {chosen!r}")
        return int(chosen)
    return int(min(1000, max(1, -(-remaining_vec_steps // 4))))


def learn_off_policy(model: Any, call: LearnCall) -> Any:
    """``learn()`` of a replay-buffer algorithm on a JAX env (arguments as ``OffPolicyAlgorithm.learn``).

    :return: the model.
    """
    run = run_for(model)
    total_timesteps, callback, fresh_env = begin_learn(model, call)
    env: BatchedJaxEnv = model.env
    n_envs, log_interval = env.num_envs, call.log_interval
    if fresh_env or run.carry is None:
        warm_key = jax.random.fold_in(model._key_from_seed(), 2)
        run.carry = fresh_carry(model, env.states, warm_key)
    else:
        episodes = her_device.carried_index(run.spec.her, model.replay_buffer, env.states, run.carry.episodes)
        run.carry = run.carry.replace(algo=model.state, data=model.replay_buffer.data, episodes=episodes)
    buffer = model.replay_buffer
    run.clock = Clock(
        num_timesteps=jnp.int32(model.num_timesteps),
        rollout_steps=jnp.int32(0),
        pos=jnp.int32(buffer.pos),
        full=jnp.bool_(buffer.full),
        prefetched=jnp.bool_(False),
        resets_done=jnp.int32(model.reset_idx) if run.spec.param_resets else None,
    )
    callback.on_training_start(locals(), globals())
    remaining = -(-(total_timesteps - model.num_timesteps) // n_envs)
    k = chunk_steps_for(model, remaining)
    delay = model._fns.metrics.policy_delay
    spec = run.spec
    while model.num_timesteps < total_timesteps:
        n_active = min(k, -(-(total_timesteps - model.num_timesteps) // n_envs))
        start = model.num_timesteps
        lrs = learning_rates_after(model, start, n_envs, k)
        callback.on_rollout_start()
        with critical_section():  # the carry (state, storage, envs) is donated: hold the new one before a Ctrl-C
            carry, clock, records, trained = run.chunk(run.carry, run.clock, lrs, np.int32(n_active))
            run.carry, run.clock = carry, clock
            model.state = carry.algo
            buffer.data = carry.data
            buffer.pos, buffer.full = int(clock.pos), bool(clock.full)
            if clock.resets_done is not None:
                model.reset_idx = int(clock.resets_done)
            if spec.her is not None:
                her_device.after_chunk(buffer, carry.episodes, records.metrics, trained)
        trained = np.asarray(trained)
        if trained.any():
            _record_train(model, records.metrics, trained, lrs, spec.gradient_steps, delay)
        continue_training = replay_chunk(model, callback, records, start, n_active, n_envs, log_interval)
        model.num_timesteps = start + n_active * n_envs
        model._update_current_progress_remaining(model.num_timesteps, total_timesteps)
        callback.on_rollout_end()
        if not continue_training:
            break
    env.states = run.carry.env
    model._last_obs = np.asarray(run.carry.env.obs)
    callback.on_training_end()
    return model


def _record_train(model: Any, metrics: dict, trained: np.ndarray, lrs: np.ndarray, gradient_steps: int, delay: int) -> None:
    """Log the chunk's training as the host driver logs a phase, averaged over the chunk's phases (policy-step
    metrics over the phases that had a policy step)."""
    phases = np.nonzero(trained)[0]
    before = model._n_updates + gradient_steps * np.arange(len(phases))
    had_policy = (before + gradient_steps) // delay > before // delay
    model._n_updates += gradient_steps * len(phases)
    model.logger.record("train/learning_rate", float(lrs[phases[-1]]))
    model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
    spec = model._fns.metrics
    record_train_metrics(model.logger, spec, phase_means(spec, metrics, phases, had_policy), bool(had_policy.any()))
    codes = np.asarray(metrics.get(NONFINITE, np.zeros(len(trained), np.int32)))[phases]
    if codes.any() and get_nonfinite_policy(model) != "off":  # NaN/inf in a loss or a parameter (train_phase's flag)
        first = int(np.flatnonzero(codes)[0])
        bad = {name: np.asarray(value)[phases[first]] for name, value in metrics.items()}
        check_device_code(model, int(codes[first]), bad, int(before[first] + gradient_steps), model.num_timesteps)


class DeviceOffPolicyDriver(HostOffPolicyDriver):
    """The device driver of a replay-buffer model: ``learn()`` compiled on the device; ``predict()`` and a manual
    ``train()`` are the host driver's (the same compiled calls)."""

    on_device = True

    def learn(self, model: Any, call: LearnCall) -> Any:
        """As :func:`learn_off_policy` (arguments as ``model.learn``)."""
        return learn_off_policy(model, call)
