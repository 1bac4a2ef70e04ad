"""Host driver of the replay-buffer algorithms: envs step on the host (gymnasium / VecEnv), training runs on the device.

``learn()`` alternates the model's ``collect_rollouts`` (SB3's loop, with the model's own hooks) and training
phases; each phase is one call of :func:`sbx_fast.drivers.train_call.train_phase_packed`. Acting (``predict``,
the exploration action, gSDE's matrices) goes through the functions compiled here, which the device driver
reuses for ``predict`` between its runs.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sbx_fast.common.buffers import norm_stats_from_env
from sbx_fast.common.flat_state import FlatSpec, flatten, unflatten
from sbx_fast.common.host_transfer import compute_platform, pack, start_host_copy, to_host_result
from sbx_fast.common.interrupts import critical_section, guarded_section
from sbx_fast.common.preprocessing import batch_observation
from sbx_fast.common.type_aliases import TrainFrequencyUnit
from sbx_fast.drivers.base import BaseDriver, begin_learn
from sbx_fast.drivers.contract import LearnCall
from sbx_fast.drivers.schedule import current_learning_rate
from sbx_fast.drivers.train_call import (
    NONFINITE,
    act_after_updates,
    matrices_for_batch,
    policy_steps_in,
    reset_due,
    train_phase_packed,
)
from sbx_fast.drivers.train_log import record_train_metrics

# The model: a sbx_fast.common.off_policy_algorithm.OffPolicyAlgorithm (drivers sit below the SB3 classes: never imported).
OffPolicyAlgorithm = Any

__all__ = ["HostOffPolicyDriver"]


class HostOffPolicyDriver(BaseDriver):
    """The host driver of a replay-buffer model (see :class:`~sbx_fast.drivers.base.BaseDriver`)."""

    def __init__(self, model: OffPolicyAlgorithm) -> None:
        super().__init__(model)
        fns, host = model._fns, self.host

        def act_sde(
            actor_params: Any, obs: Any, key: jax.Array, sde_noise: jax.Array, resample: jax.Array
        ) -> tuple[jax.Array, jax.Array, jax.Array]:
            key, noise_key, act_key = jax.random.split(key, 3)
            fresh = fns.sample_exploration_noise(actor_params, noise_key, sde_noise.shape[0])
            sde_noise = jnp.where(resample, fresh, sde_noise)
            actions = fns.act(actor_params, obs, act_key, False, matrices_for_batch(sde_noise, obs))
            return to_host_result(actions, host), sde_noise, key

        buffer = model.replay_buffer
        batch_size, gamma, n_steps = int(model.batch_size), float(model.gamma), int(getattr(buffer, "n_steps", 1))

        def train(
            layout: Any,
            static_steps: int | None,
            spec: FlatSpec,
            flat_state: tuple[jax.Array, ...],
            data: Any,
            host_inputs: jax.Array,
            sde_noise: Any,
        ):
            state = unflatten(flat_state, spec)
            state, data, metrics, actions, sde_noise = train_phase_packed(
                fns, batch_size, gamma, n_steps, layout, state, data, host_inputs, sde_noise, static_steps
            )
            flat_state = flatten(state, spec)
            # The metrics go to host memory too: the logger holds one phase's metrics while the next call runs,
            # so fresh device outputs would alternate between two addresses and XLA would re-record the whole
            # program's CUDA graph before every launch. State and storage are donated and keep their addresses.
            return flat_state, data, to_host_result(metrics, host), to_host_result(actions, host), sde_noise

        def act_ahead(spec: FlatSpec, flat_state: tuple[jax.Array, ...], next_obs: Any, gradient_steps: jax.Array):
            state = unflatten(flat_state, spec)
            actions = act_after_updates(fns, fns.actor_variables(state), state.key, gradient_steps, next_obs)
            return to_host_result(actions, host)

        self.jit_act_ahead = jax.jit(act_ahead, static_argnums=0)
        self.jit_act_sde = jax.jit(act_sde)
        self.jit_train = jax.jit(train, static_argnums=(0, 1, 2), donate_argnums=(3, 4))
        self.static_steps = static_loop_length(model)
        # Drawing the next action ahead of a critic-only phase (see train()): on the CPU, where the host's work
        # between two training calls is a sizeable part of an env step at UTD 1; with gSDE the phase also draws
        # the next rollout's exploration matrices, so it keeps the action drawn at its end.
        self.act_ahead = compute_platform() == "cpu" and not model.use_sde

    # -- acting --------------------------------------------------------------------------------
    def predict_scaled(self, model: OffPolicyAlgorithm, obs: Any, deterministic: bool) -> np.ndarray:
        """Actions in the policy's space for a batch of observations (advances the model's key when sampling)."""
        with guarded_section():  # inside learn(), a Ctrl-C waits for the dispatch to finish
            if deterministic:
                return np.asarray(self.jit_act_deterministic(model._actor_params(), obs))
            if model.use_sde:
                actions, model._sde_noise, key = self.jit_act_sde(
                    model._actor_params(), obs, model.state.key, model._sde_noise, np.bool_(model._sde_resample)
                )
                model._sde_resample = False
                model.state = model.state.replace(key=key)
                return np.asarray(actions)
            actions, key = self.jit_act_stochastic(model._actor_params(), obs, model.state.key)
            model.state = model.state.replace(key=key)
            return np.asarray(actions)

    # -- training ------------------------------------------------------------------------------
    def train(self, model: OffPolicyAlgorithm, gradient_steps: int) -> None:
        """One training phase: the staged transitions and ``gradient_steps`` updates in one compiled call.

        :param model: the model.
        :param gradient_steps: the number of updates.
        """
        learning_rate = current_learning_rate(model)
        model.logger.record("train/learning_rate", learning_rate)
        # From taking the staged rows to holding the new state and storage (both donated to the call), a Ctrl-C
        # waits: an interrupt in between would lose the rows or leave the model with deleted buffers.
        with critical_section():
            buffer = model.replay_buffer
            # Drawn before the staged rows are taken, so that a draw's error (HER: no finished episode yet) loses none.
            drawn = buffer.draw_batches(gradient_steps, model.batch_size)  # None: sampled inside the call
            chunk, count, chunk_pos = buffer.take_chunk()
            next_obs, _ = batch_observation(model._last_obs, model.observation_space)
            counters = [count, chunk_pos, buffer.pos, buffer.full, gradient_steps]
            reset = False
            if getattr(model, "param_resets", None):  # the reset flag travels as a sixth counter (see train_phase_packed)
                reset = reset_due(model.param_resets, model.reset_idx, model.num_timesteps)
                counters.append(int(reset))
            counters = np.array(counters, np.int32)
            stats = norm_stats_from_env(model._vec_normalize_env)
            host_inputs, layout = pack((chunk, counters, np.float32(learning_rate), stats, next_obs, drawn))
            static_steps = gradient_steps if gradient_steps == self.static_steps else None
            # Policy steps are those whose 1-based update index is a multiple of policy_delay (known on the host:
            # no device sync); a phase without one logs no policy-step metric, as SB3's delayed algorithms.
            metric_spec = model._fns.metrics
            delay = metric_spec.policy_delay
            policy_steps = policy_steps_in(model._n_updates, gradient_steps, delay)
            flat_state, spec = model._state.flat()
            ahead = None
            if self.act_ahead and not _actor_changes(model, gradient_steps, delay) and not reset:
                # The actor leaves this phase as it enters it: draw the next action from it now, so the next env step
                # need not wait for the updates and the host's work overlaps them (see act_after_updates).
                ahead = self.jit_act_ahead(spec, flat_state, next_obs, np.int32(gradient_steps))
            flat_state, buffer.data, metrics, actions, sde_noise = self.jit_train(
                layout, static_steps, spec, flat_state, buffer.data, host_inputs, model._sde_noise
            )
            model._state.set_flat(flat_state, spec)
            if reset:
                model.reset_idx += 1
            if model.use_sde:
                model._sde_noise, model._sde_resample, model._sde_noise_fresh = sde_noise, False, True
            actions = actions if ahead is None else ahead
            start_host_copy(actions)  # the next env step reads it: start its copy as soon as it is computed
            # Valid only while the envs still show this observation (checked by identity in _sample_action).
            model._prefetched_action = (model._last_obs, actions)
            model._n_updates += gradient_steps
        model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
        record_train_metrics(model.logger, metric_spec, metrics, policy_steps > 0)
        self.nonfinite.push(model, metrics[NONFINITE], metrics, model._n_updates)

    def learn(self, model: OffPolicyAlgorithm, call: LearnCall) -> OffPolicyAlgorithm:
        """SB3's off-policy loop: collect a rollout of ``train_freq``, then train (arguments as ``model.learn``)."""
        total_timesteps, callback, _ = begin_learn(model, call)
        callback.on_training_start(locals(), globals())
        while model.num_timesteps < total_timesteps:
            rollout = model.collect_rollouts(
                model.env,
                train_freq=model.train_freq,
                action_noise=model.action_noise,
                callback=callback,
                learning_starts=model.learning_starts,
                replay_buffer=model.replay_buffer,
                log_interval=call.log_interval,
            )
            if not rollout.continue_training:
                break
            if model.num_timesteps > 0 and model.num_timesteps > model.learning_starts:
                gradient_steps = model.gradient_steps if model.gradient_steps >= 0 else rollout.episode_timesteps
                if gradient_steps > 0:
                    model.train(batch_size=model.batch_size, gradient_steps=gradient_steps)
        self.nonfinite.poll(model, block=True)
        callback.on_training_end()
        return model


def _actor_changes(model: OffPolicyAlgorithm, gradient_steps: int, delay: int) -> bool:
    """Whether the next ``gradient_steps`` updates include a policy step (the only steps that change the actor),
    counted on the state's own update counter (read once after the state is replaced, then kept on the host)."""
    if model._state_updates is None:
        model._state_updates = int(model.state.n_updates)
    done, model._state_updates = model._state_updates, model._state_updates + gradient_steps
    return policy_steps_in(done, gradient_steps, delay) > 0


def static_loop_length(model: OffPolicyAlgorithm) -> int | None:
    """The number of gradient steps to compile as a constant, or None: every phase then runs a loop whose
    trip count is an input (one compile for any count).

    On a GPU, without XLA's loop command buffers (JAX's default flags), a loop with a traced trip count runs
    from the host: before each iteration the device evaluates the condition and the host waits for it. A
    constant trip count needs no such round trip (and a trip count of 1 is no loop at all). The constant is the
    count a phase normally has; other counts (the last phase of ``learn()``, episodic training, manual
    ``train()`` calls) take the traced loop, so at most two programs are compiled. On the CPU the whole program,
    loop condition included, runs on the host with no such wait, so the traced loop alone is kept (one compile).
    """
    if compute_platform() == "cpu":
        return None
    if model.gradient_steps > 0:
        return int(model.gradient_steps)
    if model.train_freq.unit == TrainFrequencyUnit.STEP:
        return int(model.train_freq.frequency) * int(model.n_envs)
    return None
