"""CrossQ (Bhatt et al., ICLR 2024, "CrossQ: Batch Normalization in Deep Reinforcement Learning for Greater
Sample Efficiency and Simplicity", https://openreview.net/forum?id=PczQtTsTIX).

SAC without target networks: the critics carry Batch Renormalization (:mod:`sbx_fast.nets.batch_renorm`) and
the current and next state-action pairs go through them in ONE forward pass, so that the normalization
statistics are those of the mixture of both distributions; the TD target is read off the next half of that
same pass (without gradient). Adam runs with beta1 = 0.5, the learning rate is 1e-3 and the actor and the
entropy coefficient are updated every third step.

The update follows sb3-contrib's ``CrossQ.train`` line by line, including which network runs in which mode:

1. next actions from the actor in evaluation mode (running statistics, not updated);
2. critics in training mode on [obs, next_obs] x [actions, next_actions]: batch statistics, running
   statistics updated once; loss 0.5 * sum_i mse(Q_i(s, a), r + (1 - d) * gamma * (min_i Q_i(s', a') - alpha log pi'));
   one Adam step;
3. on policy steps (every ``policy_delay``-th update): actions at obs from the actor in training mode (its
   statistics updated), the entropy coefficient's step on their log-probabilities, then the actor's step on
   mean(alpha * log pi - min_i Q_i(s, a_pi)) with the **updated** critics in evaluation mode. alpha is the
   value from the start of the step throughout.

Policy and critic-only steps are one compiled program (``lax.cond`` on the update counter), so a training
phase compiles once whatever its length and phase of the delay. ``predict`` runs the actor in evaluation mode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from sbx_fast.agents.sac.core import (
    SACFunctions,
    actor_loss_fn,
    critic_loss_fn,
    maybe_apply,
    policy_gradient_step,
    sample_actions,
    soft_td_target,
    temperature_update,
    update_metrics,
)
from sbx_fast.agents.state import Trainable, apply_gradients, create_trainable
from sbx_fast.common.buffers import Transitions


class CrossQState(struct.PyTreeNode):
    """Everything CrossQ learns: SAC's state without target critics, plus the BatchRenorm running statistics
    (flax "batch_stats": per layer mean, var and an int32 step counter; {} for a network without BatchRenorm)."""

    actor: Trainable
    actor_batch_stats: Any
    critic: Trainable
    critic_batch_stats: Any
    log_ent_coef: Trainable
    key: jax.Array
    n_updates: jax.Array


def _batch_stats(variables: Any) -> Any:
    return variables.get("batch_stats", {})


@dataclass(frozen=True)
class CrossQFunctions(SACFunctions):
    """CrossQ's init / act / update. ``actor`` and ``critic`` are BatchRenorm networks; ``config.tau`` and
    ``config.target_update_interval`` are unused (no target networks)."""

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> CrossQState:
        """Fresh parameters, running statistics and optimizer states (arguments as :meth:`SACFunctions.init`)."""
        key, actor_vars, critic_vars = self.init_actor_critic(key, sample_obs, n_actions)
        log_ent_coef = jnp.asarray(self.init_log_ent_coef, jnp.float32)
        return CrossQState(
            actor=create_trainable({"params": actor_vars["params"]}, self.actor_tx),
            actor_batch_stats=_batch_stats(actor_vars),
            critic=create_trainable({"params": critic_vars["params"]}, self.critic_tx),
            critic_batch_stats=_batch_stats(critic_vars),
            log_ent_coef=create_trainable(log_ent_coef, self.ent_tx),
            key=key,
            n_updates=jnp.zeros((), jnp.int32),
        )

    def actor_variables(self, state: CrossQState) -> Any:
        """The actor's parameters and running statistics (what :meth:`act` needs).

        :param state: the state.
        :return: flax variables.
        """
        return {**state.actor.params, "batch_stats": state.actor_batch_stats}

    def critic_variables(self, state: CrossQState) -> Any:
        """The critics' parameters and running statistics.

        :param state: the state.
        :return: flax variables.
        """
        return {**state.critic.params, "batch_stats": state.critic_batch_stats}

    def update(self, state: CrossQState, batch: Transitions, key: jax.Array, learning_rate: jax.Array, step: jax.Array):
        """One gradient step in sb3-contrib's order: critics every step, then actor and alpha on policy steps.

        :param state: the current state.
        :param batch: a minibatch.
        :param key: PRNG key of the action samples.
        :param learning_rate: learning rate of the three optimizers (traced; the critics' is ``qf_learning_rate`` if set).
        :param step: index of this step within the training phase (unused: no target networks).
        :return: (new state, metrics dict of scalars; ``policy_update`` is 1 where the actor was updated).
        """
        del step
        cfg = self.config
        key_next, key_pi = jax.random.split(key)
        if self.sde is not None:
            key_next = key_pi  # gSDE: one exploration matrix per gradient step (sb3-contrib's reset_noise())
        obs = self.features(batch.observations)
        next_obs = self.features(batch.next_observations)
        batch_size = obs.shape[0]
        is_policy_step = (state.n_updates + 1) % cfg.policy_delay == 0
        ent_coef = jnp.exp(jax.lax.stop_gradient(state.log_ent_coef.params))

        # 1. Next actions from the actor in evaluation mode.
        next_actions, next_log_prob = self.policy_sample(self.actor.apply(self.actor_variables(state), next_obs), key_next)

        # 2. Critics, training mode, one joint pass over current and next pairs; the target is its second half.
        all_obs = jnp.concatenate([obs, next_obs], axis=0)
        all_actions = jnp.concatenate([batch.actions, next_actions], axis=0)

        def critic_objective(critic_params: Any) -> tuple[jax.Array, Any]:
            variables = {**critic_params, "batch_stats": state.critic_batch_stats}
            all_q, updates = self.critic.apply(variables, all_obs, all_actions, train=True, mutable=["batch_stats"])
            q_values, next_q = all_q[:, :batch_size], all_q[:, batch_size:]
            target = jax.lax.stop_gradient(
                soft_td_target(batch.rewards, batch.dones, batch.discounts, next_q, next_log_prob, ent_coef)
            )
            return critic_loss_fn(q_values, target), _batch_stats(updates)

        (critic_loss, critic_batch_stats), critic_grad = jax.value_and_grad(critic_objective, has_aux=True)(
            state.critic.params
        )
        critic = apply_gradients(state.critic, critic_grad, self.critic_tx, cfg.critic_learning_rate(learning_rate))
        updated_critic = {**critic.params, "batch_stats": critic_batch_stats}

        # 3. Policy steps: actor in training mode, alpha's step, then the actor's through the critics in eval mode.
        def policy_step(operand: tuple[Trainable, Any, Trainable]) -> tuple[tuple[Trainable, Any, Trainable], tuple]:
            actor, actor_batch_stats, log_ent_coef = operand

            def apply_actor(actor_params: Any) -> tuple[tuple[jax.Array, ...], Any]:
                variables = {**actor_params, "batch_stats": actor_batch_stats}
                out, updates = self.actor.apply(variables, obs, train=True, mutable=["batch_stats"])
                return out, _batch_stats(updates)

            actions_pi, log_prob, actor_vjp, actor_batch_stats = sample_actions(
                apply_actor, actor.params, key_pi, has_aux=True, sample_fn=self.policy_sample
            )
            ent_loss = jnp.zeros(())
            if cfg.learn_ent_coef:
                log_ent_coef, ent_loss = temperature_update(
                    log_ent_coef, log_prob, cfg.target_entropy, self.ent_tx, learning_rate
                )

            def objective(actions: jax.Array, log_p: jax.Array) -> jax.Array:
                return actor_loss_fn(log_p, self.critic.apply(updated_critic, obs, actions), ent_coef)

            actor, actor_loss = policy_gradient_step(
                actor, actions_pi, log_prob, actor_vjp, objective, self.actor_tx, learning_rate
            )
            return (actor, actor_batch_stats, log_ent_coef), (actor_loss, ent_loss)

        operand = (state.actor, state.actor_batch_stats, state.log_ent_coef)
        (actor, actor_batch_stats, log_ent_coef), (actor_loss, ent_loss) = maybe_apply(
            is_policy_step, cfg.policy_delay, policy_step, operand, (jnp.zeros(()), jnp.zeros(()))
        )

        new_state = state.replace(
            actor=actor,
            actor_batch_stats=actor_batch_stats,
            critic=critic,
            critic_batch_stats=critic_batch_stats,
            log_ent_coef=log_ent_coef,
            n_updates=state.n_updates + 1,
        )
        return new_state, update_metrics(actor_loss, critic_loss, ent_coef, ent_loss, is_policy_step)
