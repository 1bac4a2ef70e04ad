"""Host driver of the rollout algorithms (PPO, A2C): envs step on the host, each update is one compiled call.

``learn()`` alternates the model's ``collect_rollouts`` (SB3's loop) and ``train()``; the actions of a rollout
come from one compiled collection step, the update (advantages, then every epoch and minibatch) from one
compiled call of the algorithm's ``train_on_rollout``.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from sbx_fast.common.finite import nonfinite_code
from sbx_fast.common.host_transfer import to_host_result
from sbx_fast.common.interrupts import critical_section, guarded_section
from sbx_fast.common.preprocessing import batch_observation
from sbx_fast.drivers.base import BaseDriver, begin_learn
from sbx_fast.drivers.contract import LearnCall

# The model: a sbx_fast.common.on_policy_algorithm.OnPolicyAlgorithm (drivers sit below the SB3 classes: never imported).
OnPolicyAlgorithm = Any

__all__ = ["HostOnPolicyDriver"]


class HostOnPolicyDriver(BaseDriver):
    """The host driver of a rollout model (see :class:`~sbx_fast.drivers.base.BaseDriver`)."""

    def __init__(self, model: OnPolicyAlgorithm) -> None:
        super().__init__(model)
        fns, host = model._fns, self.host

        def collect(params: Any, obs: Any, rollout_key: jax.Array, step: jax.Array, noise_index: jax.Array) -> jax.Array:
            step_key, sde_key = jax.random.split(rollout_key)
            mats = None
            if fns.gsde is not None:
                # The same matrices until noise_index changes: SB3's reset_noise at rollout start / every sde_sample_freq.
                n_envs = jax.tree_util.tree_leaves(obs)[0].shape[0]
                mats = fns.exploration_matrices(params, jax.random.fold_in(sde_key, noise_index), n_envs)
            return to_host_result(fns.act(params, obs, jax.random.fold_in(step_key, step), False, mats), host)

        self.jit_collect = jax.jit(collect)

        def train(state: Any, rollout: Any, last_obs: Any, last_dones: jax.Array, hp: Any) -> tuple[Any, dict]:
            state, metrics = fns.train_on_rollout(state, rollout, last_obs, last_dones, hp)
            # One more scalar in the same call: NaN/inf in a loss or a parameter (sbx_fast.common.finite).
            return state, {**metrics, "nonfinite": nonfinite_code(metrics, state)}

        self.jit_train = jax.jit(train, donate_argnums=(0,))
        model._rollout_key = None

    # -- acting ----------------------------------------------------------------------------------
    def predict_scaled(self, model: OnPolicyAlgorithm, obs: Any, deterministic: bool) -> np.ndarray:
        """Actions for a batch of observations (advances the model's key when sampling)."""
        with guarded_section():  # inside learn(), a Ctrl-C waits for the dispatch to finish
            params = model.state.policy.params
            if deterministic:
                return np.asarray(self.jit_act_deterministic(params, obs))
            actions, key = self.jit_act_stochastic(params, obs, model.state.key)
            model.state = model.state.replace(key=key)
            return np.asarray(actions)

    def on_rollout_start(self, model: OnPolicyAlgorithm) -> None:
        """Draw the rollout's key (its steps' keys and gSDE's matrices fold into it)."""
        with guarded_section():
            key, model._rollout_key = jax.random.split(model.state.key)
            model.state = model.state.replace(key=key)

    def collect_actions(self, model: OnPolicyAlgorithm, obs: Any, step: int) -> np.ndarray:
        """The sampled actions of rollout step ``step``."""
        noise_index = step // model.sde_sample_freq if model.use_sde and model.sde_sample_freq > 0 else 0
        with guarded_section():
            return np.asarray(
                self.jit_collect(model.state.policy.params, obs, model._rollout_key, np.int32(step), np.int32(noise_index))
            )

    # -- training and the loop -------------------------------------------------------------------
    def train(self, model: OnPolicyAlgorithm) -> None:
        """One update on the collected rollout."""
        hp = model._hyperparams()
        last_obs, _ = batch_observation(model._last_obs, model.observation_space)
        last_dones = np.asarray(model._last_episode_starts, np.float32)
        jit_train = model._driver.jit_train  # _hyperparams may have rebuilt the driver (target_kl changed)
        with critical_section():  # the state is donated: a Ctrl-C waits until the new one is held and counted
            model.state, metrics = jit_train(model.state, model.rollout_buffer.data(), last_obs, last_dones, hp)
            model._record_update(hp, metrics)
        model._driver.nonfinite.push(model, metrics["nonfinite"], metrics, model._n_updates)

    def learn(self, model: OnPolicyAlgorithm, call: LearnCall) -> OnPolicyAlgorithm:
        """SB3's on-policy loop: a rollout of ``n_steps``, then an update (arguments as ``model.learn``)."""
        total_timesteps, callback, _ = begin_learn(model, call)
        log_interval, iteration = call.log_interval, 0
        callback.on_training_start(locals(), globals())
        while model.num_timesteps < total_timesteps:
            if not model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps):
                break
            iteration += 1
            model._update_current_progress_remaining(model.num_timesteps, total_timesteps)
            if log_interval is not None and iteration % log_interval == 0:
                model.dump_logs(iteration)
            model.train()
        model._driver.nonfinite.poll(model, block=True)
        callback.on_training_end()
        return model
