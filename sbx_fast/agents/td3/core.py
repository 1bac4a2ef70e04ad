"""Twin Delayed DDPG (Fujimoto et al. 2018, "Addressing Function Approximation Error in Actor-Critic Methods",
https://arxiv.org/abs/1802.09477).

A deterministic tanh actor pi and an ensemble of critics (two by default), each with a target copy. One update,
as Stable-Baselines3's ``TD3.train`` does it:

1. target policy smoothing: a' = clip(pi_target(s') + clip(eps, -c, c), -1, 1), eps ~ N(0, sigma^2);
2. clipped double-Q target: y = r + (1 - done) * discount * min_i Q_target_i(s', a');
3. critics: one optimizer step on sum_i mean((Q_i(s, a) - y)^2);
4. every ``policy_delay``-th update (the 1-based update index a multiple of it, as SB3 counts ``_n_updates``):
   one actor step on -mean(Q_1(s, pi(s))) through the FIRST critic, already updated, then the Polyak update of
   both target networks (critic targets and actor target; only on those steps).

DDPG is the special case ``policy_delay=1``, no smoothing noise and one critic (:mod:`sbx_fast.agents.ddpg`).
Exploration is not the algorithm's: ``act`` is the deterministic action with or without ``deterministic``, and
the shell adds ``action_noise`` to it, as SB3 does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sbx_fast.agents.state import ObservationFeatures, Trainable, apply_gradients, create_trainable, soft_update
from sbx_fast.common.buffers import Transitions
from sbx_fast.drivers.contract import MetricSpec
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import DeterministicActor

__all__ = [
    "TD3Config",
    "TD3Functions",
    "TD3State",
    "clipped_double_q_target",
    "deterministic_actor_loss_fn",
    "first_critic",
    "smoothed_target_actions",
    "td3_critic_loss_fn",
]


class TD3State(struct.PyTreeNode):
    """Everything TD3 learns, as one pytree (saving it is serializing it; vmapping it is vmapping seeds)."""

    actor: Trainable
    actor_target: Any
    critic: Trainable
    critic_target: Any
    key: jax.Array
    n_updates: jax.Array


# ---------------------------------------------------------------------------------------------
# The math (pure functions, unit-tested against NumPy)
# ---------------------------------------------------------------------------------------------


def smoothed_target_actions(target_actions: jax.Array, noise: jax.Array, noise_clip: float) -> jax.Array:
    """Target policy smoothing: clip(pi_target(s') + clip(noise, -noise_clip, noise_clip), -1, 1).

    :param target_actions: the target actor's actions at the next observations, in [-1, 1], shape (batch, action_dim).
    :param noise: Gaussian noise of standard deviation ``target_policy_noise``, same shape.
    :param noise_clip: bound of the noise's absolute value (``target_noise_clip``).
    :return: the smoothed next actions, in [-1, 1].
    """
    return jnp.clip(target_actions + jnp.clip(noise, -noise_clip, noise_clip), -1.0, 1.0)


def clipped_double_q_target(rewards: jax.Array, dones: jax.Array, discounts: jax.Array, next_q: jax.Array) -> jax.Array:
    """r + (1 - done) * discount * min_i Q_target_i(s', a').

    ``dones`` is 1 only for terminations: a time-out keeps its bootstrap.

    :param rewards: shape (batch,).
    :param dones: shape (batch,).
    :param discounts: gamma (or gamma^n for n-step returns), shape (batch,).
    :param next_q: the target critics at (s', a'), shape (n_critics, batch).
    :return: the target, shape (batch,).
    """
    return rewards + (1.0 - dones) * discounts * jnp.min(next_q, axis=0)


def td3_critic_loss_fn(q_values: jax.Array, target: jax.Array) -> jax.Array:
    """SB3's TD3 critic loss: the sum over critics of the mean squared TD error (no factor 0.5, unlike SAC's).

    :param q_values: the critics at (s, a), shape (n_critics, batch).
    :param target: shape (batch,).
    :return: the scalar loss.
    """
    return jnp.sum(jnp.mean((q_values - target[None, :]) ** 2, axis=1))


def deterministic_actor_loss_fn(q1_values: jax.Array) -> jax.Array:
    """The deterministic policy gradient's loss: -mean(Q_1(s, pi(s))).

    :param q1_values: the first critic at the actor's own actions, shape (batch,).
    :return: the scalar loss.
    """
    return -jnp.mean(q1_values)


def first_critic(critic_params: Any) -> Any:
    """The first member of a :class:`~sbx_fast.nets.mlp.QEnsemble`'s parameters (leading axis kept, of size 1).

    :param critic_params: the ensemble's variables, every leaf with a leading axis of n_critics.
    :return: the same tree, every leaf sliced to ``[:1]``.
    """
    return jax.tree_util.tree_map(lambda x: x[:1], critic_params)


# ---------------------------------------------------------------------------------------------
# The algorithm as init / act / update
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TD3Config:
    """Static hyperparameters closed over by the compiled functions.

    :param tau: soft update coefficient of both target networks.
    :param policy_delay: update the actor and the targets every this many critic updates.
    :param target_policy_noise: standard deviation of the target policy smoothing noise.
    :param target_noise_clip: bound of that noise's absolute value.
    """

    tau: float
    policy_delay: int = 2
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5

    @property
    def smoothing(self) -> bool:
        """Whether the target actions get noise at all (DDPG: a clip of 0 leaves none, so none is drawn)."""
        return self.target_policy_noise > 0.0 and self.target_noise_clip > 0.0


@dataclass(frozen=True)
class TD3Functions(ObservationFeatures):
    """TD3's init / act / update (an :class:`~sbx_fast.drivers.contract.OffPolicyCore`), built from networks,
    optimizers and a config (all static).

    :param observation_space: the observation space (how observations are preprocessed).
    :param normalize_images: divide image observations by 255.
    :param actor: the deterministic actor.
    :param critic: the critic ensemble (``n_critics`` members).
    :param actor_tx: the actor's optimizer.
    :param critic_tx: the critics' optimizer.
    :param config: the static hyperparameters.
    """

    actor: DeterministicActor
    critic: QEnsemble
    actor_tx: optax.GradientTransformation
    critic_tx: optax.GradientTransformation
    config: TD3Config

    @property
    def metrics(self) -> MetricSpec:
        """The losses, as SB3's TD3 logs them; the actor's only over phases with a policy step."""
        keys = {"actor_loss": "train/actor_loss", "critic_loss": "train/critic_loss"}
        return MetricSpec(keys, frozenset({"actor_loss"}), self.config.policy_delay, "policy_update")

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> TD3State:
        """Fresh parameters, optimizer states, and targets equal to the online networks (as SB3 copies them).

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the networks.
        :param n_actions: action dimension.
        :return: the state.
        """
        key, actor_params, critic_params = self.init_actor_critic(key, sample_obs, n_actions)
        return TD3State(
            actor=create_trainable(actor_params, self.actor_tx),
            actor_target=jax.tree_util.tree_map(jnp.copy, actor_params),  # own buffers: the state is donated
            critic=create_trainable(critic_params, self.critic_tx),
            critic_target=jax.tree_util.tree_map(jnp.copy, critic_params),
            key=key,
            n_updates=jnp.zeros((), jnp.int32),
        )

    def actor_variables(self, state: TD3State) -> Any:
        """What :meth:`act` needs from the state: the actor's flax variables."""
        return state.actor.params

    def act(
        self, actor_params: Any, obs: Any, key: jax.Array, deterministic: bool, exploration_mat: jax.Array | None = None
    ) -> jax.Array:
        """The actor's actions in [-1, 1], deterministic either way (SB3's TD3 ignores ``deterministic``; its
        exploration is ``action_noise``, added by the shell).

        :param actor_params: actor variables (as :meth:`actor_variables` returns them).
        :param obs: a batch of observations.
        :param key: unused.
        :param deterministic: unused.
        :param exploration_mat: unused (no gSDE).
        :return: actions, shape (batch, action_dim).
        """
        return self.actor.apply(actor_params, self.features(obs))

    def sample_exploration_noise(self, actor_variables: Any, key: jax.Array, n_envs: int) -> jax.Array:
        """gSDE only, which TD3 does not have."""
        raise ValueError("TD3 and DDPG have no gSDE: they explore with action_noise")

    def q1(self, critic_params: Any, obs: jax.Array, actions: jax.Array) -> jax.Array:
        """The first critic alone (SB3's ``q1_forward``), shape (batch,): half the work of the whole ensemble.

        :param critic_params: the ensemble's variables.
        :param obs: features.
        :param actions: actions in [-1, 1].
        """
        return self.critic.clone(n_critics=1).apply(first_critic(critic_params), obs, actions)[0]

    def target_actions(self, actor_target: Any, next_obs: jax.Array, key: jax.Array) -> jax.Array:
        """The smoothed actions of the target actor at the next observations (no noise drawn without smoothing).

        :param actor_target: the target actor's variables.
        :param next_obs: features of the next observations.
        :param key: PRNG key of the smoothing noise.
        :return: actions in [-1, 1].
        """
        cfg = self.config
        actions = self.actor.apply(actor_target, next_obs)
        if not cfg.smoothing:
            return actions
        noise = cfg.target_policy_noise * jax.random.normal(key, actions.shape, actions.dtype)
        return smoothed_target_actions(actions, noise, cfg.target_noise_clip)

    # -- one gradient step ------------------------------------------------------------------------
    def update(
        self, state: TD3State, batch: Transitions, key: jax.Array, learning_rate: jax.Array, step: jax.Array
    ) -> tuple[TD3State, dict[str, jax.Array]]:
        """One gradient step in SB3's order: critics; then, on policy steps, the actor and both targets.

        A policy step is one whose 1-based update index (``state.n_updates + 1``) is a multiple of ``policy_delay``:
        SB3's ``self._n_updates += 1`` before ``if self._n_updates % self.policy_delay == 0``. Critic-only and policy
        steps are one compiled program (``lax.cond``; no branch at all when ``policy_delay`` is 1).

        :param state: the current state.
        :param batch: a minibatch.
        :param key: PRNG key of the target smoothing noise.
        :param learning_rate: learning rate of both optimizers (traced).
        :param step: index of this step within its training phase (unused: TD3's delay counts all updates).
        :return: (new state, metrics: ``critic_loss``, ``actor_loss`` (0 on critic-only steps) and ``policy_update``,
            1 where the actor was updated).
        """
        cfg = self.config
        obs = self.features(batch.observations)
        next_obs = self.features(batch.next_observations)
        is_policy_step = (state.n_updates + 1) % cfg.policy_delay == 0

        # 1. Critics, towards the clipped double-Q target of the smoothed target actions.
        next_actions = self.target_actions(state.actor_target, next_obs, key)
        next_q = self.critic.apply(state.critic_target, next_obs, next_actions)
        target = jax.lax.stop_gradient(clipped_double_q_target(batch.rewards, batch.dones, batch.discounts, next_q))

        def critic_objective(critic_params: Any) -> jax.Array:
            return td3_critic_loss_fn(self.critic.apply(critic_params, obs, batch.actions), target)

        critic_loss, critic_grad = jax.value_and_grad(critic_objective)(state.critic.params)
        critic = apply_gradients(state.critic, critic_grad, self.critic_tx, learning_rate)

        # 2. Actor through the updated first critic, then both targets, on policy steps only.
        def policy_step(operand: tuple[Trainable, Any, Any]) -> tuple[tuple[Trainable, Any, Any], jax.Array]:
            actor, actor_target, critic_target = operand

            def actor_objective(actor_params: Any) -> jax.Array:
                return deterministic_actor_loss_fn(self.q1(critic.params, obs, self.actor.apply(actor_params, obs)))

            actor_loss, actor_grad = jax.value_and_grad(actor_objective)(actor.params)
            actor = apply_gradients(actor, actor_grad, self.actor_tx, learning_rate)
            critic_target = soft_update(critic.params, critic_target, cfg.tau)
            actor_target = soft_update(actor.params, actor_target, cfg.tau)
            return (actor, actor_target, critic_target), actor_loss

        operand = (state.actor, state.actor_target, state.critic_target)
        if cfg.policy_delay == 1:  # every update is a policy step: no branch
            (actor, actor_target, critic_target), actor_loss = policy_step(operand)
        else:
            (actor, actor_target, critic_target), actor_loss = jax.lax.cond(
                is_policy_step, policy_step, lambda o: (o, jnp.zeros(())), operand
            )

        new_state = state.replace(
            actor=actor,
            actor_target=actor_target,
            critic=critic,
            critic_target=critic_target,
            n_updates=state.n_updates + 1,
        )
        metrics = {
            "actor_loss": actor_loss,
            "critic_loss": critic_loss,
            "policy_update": is_policy_step.astype(jnp.float32),
        }
        return new_state, metrics
