"""Soft Actor-Critic (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications").

The math is a handful of pure functions of (params, batch, key), compiled by the drivers;
``SACFunctions.update`` reads top to bottom as the algorithm. It computes what Stable-Baselines3's
``SAC.train`` computes (actions at the current states, entropy coefficient, critic, actor, target
networks), so that one update here equals one update there for the same weights and batch; the entropy
coefficient's step runs after the critic's, which reads the old coefficient anyway.

The pieces between the losses and the update (``sample_actions``, ``temperature_update``,
``policy_gradient_step``, ``maybe_apply``) are shared by the family: TQC and DroQ subclass ``SACFunctions``
and replace its critic hooks; CrossQ, whose order differs, calls them from its own update.
The ``SAC`` class at the bottom is the SB3-shaped shell.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sbx_fast.agents.state import ObservationFeatures, Trainable, apply_gradients, create_trainable, soft_update
from sbx_fast.common.buffers import Transitions
from sbx_fast.drivers.contract import MetricSpec
from sbx_fast.nets import gsde
from sbx_fast.nets.distributions import squashed_gaussian_sample
from sbx_fast.nets.gsde import GSDEConfig
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import (
    SquashedGaussianActor,
    gsde_log_std,
)


class SACState(struct.PyTreeNode):
    """Everything SAC learns, as one pytree: saving it is serializing it; vmapping it is vmapping seeds."""

    actor: Trainable
    critic: Trainable
    critic_target: Any
    log_ent_coef: Trainable
    key: jax.Array
    n_updates: jax.Array


# ---------------------------------------------------------------------------------------------
# The math (pure functions, unit-tested against NumPy)
# ---------------------------------------------------------------------------------------------


def ent_coef_loss_fn(log_ent_coef: jax.Array, log_prob: jax.Array, target_entropy: float) -> jax.Array:
    """Loss of the entropy temperature: -mean(log_alpha * (log_pi + target_entropy)), no gradient into log_pi.

    :param log_ent_coef: log of the entropy coefficient alpha.
    :param log_prob: log-probabilities of fresh actions, shape (batch,).
    :param target_entropy: the entropy to aim for (default -action_dim).
    :return: the scalar loss.
    """
    return -jnp.mean(log_ent_coef * jax.lax.stop_gradient(log_prob + target_entropy))


def soft_td_target(
    rewards: jax.Array,
    dones: jax.Array,
    discounts: jax.Array,
    next_q: jax.Array,
    next_log_prob: jax.Array,
    ent_coef: jax.Array,
) -> jax.Array:
    """r + (1 - done) * discount * (min_i Q_target_i(s', a') - alpha * log pi(a'|s')).

    ``dones`` is 1 only for terminations: a time-out keeps its bootstrap.

    :param rewards: shape (batch,).
    :param dones: shape (batch,).
    :param discounts: gamma (or gamma^n for n-step returns), shape (batch,).
    :param next_q: target critics at the next state, shape (n_critics, batch).
    :param next_log_prob: log pi of the next actions, shape (batch,).
    :param ent_coef: alpha.
    :return: the target, shape (batch,).
    """
    soft_value = jnp.min(next_q, axis=0) - ent_coef * next_log_prob
    return rewards + (1.0 - dones) * discounts * soft_value


def critic_loss_fn(q_values: jax.Array, target: jax.Array) -> jax.Array:
    """SB3's critic loss: 0.5 * sum over critics of the mean squared TD error.

    :param q_values: shape (n_critics, batch).
    :param target: shape (batch,).
    :return: the scalar loss.
    """
    return 0.5 * jnp.sum(jnp.mean((q_values - target[None, :]) ** 2, axis=1))


def actor_loss_fn(log_prob: jax.Array, q_values: jax.Array, ent_coef: jax.Array, q_reduction: str = "min") -> jax.Array:
    """mean(alpha * log pi(a|s) - min_i Q_i(s, a)) (``q_reduction="mean"``: the ensemble mean instead of the min).

    :param log_prob: shape (batch,).
    :param q_values: critics at (s, a ~ pi), shape (n_critics, batch).
    :param ent_coef: alpha.
    :param q_reduction: "min" (SAC, clipped double Q) or "mean" over the critics (DroQ's paper, REDQ).
    :return: the scalar loss.
    """
    q = jnp.mean(q_values, axis=0) if q_reduction == "mean" else jnp.min(q_values, axis=0)
    return jnp.mean(ent_coef * log_prob - q)


# ---------------------------------------------------------------------------------------------
# Steps shared by the SAC family (SAC, TQC, DroQ use them through SACFunctions.update; CrossQ
# calls them from its own update, whose order differs)
# ---------------------------------------------------------------------------------------------


def _squashed_gaussian(actor_out: tuple[jax.Array, jax.Array], key: jax.Array) -> tuple[jax.Array, jax.Array]:
    mean, log_std = actor_out
    return squashed_gaussian_sample(key, mean, log_std)


def sample_actions(
    apply_actor: Callable[[Any], Any],
    actor_params: Any,
    key: jax.Array,
    has_aux: bool = False,
    sample_fn: Callable[[Any, jax.Array], tuple[jax.Array, jax.Array]] = _squashed_gaussian,
) -> tuple:
    """Reparameterised actions and log-probabilities, with the VJP back to the actor parameters kept for
    a later policy-gradient step (the critics in between never need the actor's graph).

    :param apply_actor: ``apply_actor(actor_params) -> actor output`` on the batch of observations
        (``-> (output, aux)`` with ``has_aux``: CrossQ's updated normalization statistics).
    :param actor_params: actor parameters.
    :param key: PRNG key of the noise.
    :param has_aux: whether ``apply_actor`` also returns an auxiliary output (passed through, no gradient).
    :param sample_fn: ``sample_fn(actor output, key) -> (actions, log_prob)``; default: the squashed Gaussian of
        an actor returning (mean, log_std) (:meth:`SACFunctions.policy_sample` also handles gSDE).
    :return: (actions, log-probabilities, vjp function of (d actions, d log_prob) -> (d actor_params,)),
        then ``aux`` with ``has_aux``.
    """

    def sample(params: Any) -> Any:
        if has_aux:
            out, aux = apply_actor(params)
            return sample_fn(out, key), aux
        return sample_fn(apply_actor(params), key)

    if has_aux:
        (actions, log_prob), vjp, aux = jax.vjp(sample, actor_params, has_aux=True)
        return actions, log_prob, vjp, aux
    (actions, log_prob), vjp = jax.vjp(sample, actor_params)
    return actions, log_prob, vjp


def temperature_update(
    log_ent_coef: Trainable,
    log_prob: jax.Array,
    target_entropy: float,
    tx: optax.GradientTransformation,
    learning_rate: jax.Array,
) -> tuple[Trainable, jax.Array]:
    """One optimizer step of the entropy temperature log(alpha) on :func:`ent_coef_loss_fn`.

    :param log_ent_coef: log(alpha) and its optimizer state.
    :param log_prob: log-probabilities of fresh actions, shape (batch,).
    :param target_entropy: the entropy to aim for.
    :param tx: the temperature's optimizer.
    :param learning_rate: learning rate of this step.
    :return: (updated temperature, loss).
    """
    loss, grad = jax.value_and_grad(ent_coef_loss_fn)(log_ent_coef.params, log_prob, target_entropy)
    return apply_gradients(log_ent_coef, grad, tx, learning_rate), loss


def policy_gradient_step(
    actor: Trainable,
    actions: jax.Array,
    log_prob: jax.Array,
    actor_vjp: Callable,
    objective: Callable[[jax.Array, jax.Array], jax.Array],
    tx: optax.GradientTransformation,
    learning_rate: jax.Array,
) -> tuple[Trainable, jax.Array]:
    """One actor step: the loss as a function of the sampled actions and log-probabilities, its gradient
    carried back to the actor parameters through the VJP from :func:`sample_actions`.

    :param actor: actor parameters and optimizer state.
    :param actions: actions sampled at the batch's observations.
    :param log_prob: their log-probabilities.
    :param actor_vjp: the VJP of the sampling.
    :param objective: ``objective(actions, log_prob) -> loss`` (critics and alpha closed over).
    :param tx: the actor's optimizer.
    :param learning_rate: learning rate of this step.
    :return: (updated actor, loss).
    """
    loss, (grad_actions, grad_log_prob) = jax.value_and_grad(objective, argnums=(0, 1))(actions, log_prob)
    (grad,) = actor_vjp((grad_actions, grad_log_prob))
    return apply_gradients(actor, grad, tx, learning_rate), loss


def maybe_apply(condition: jax.Array, policy_delay: int, step_fn: Callable, operand: Any, zeros: Any) -> Any:
    """``step_fn(operand)`` where ``condition`` holds, else ``(operand, zeros)``, as one ``lax.cond`` (one compiled
    program for policy and critic-only steps); no branch at all when every step is a policy step.

    :param condition: traced boolean (is this a policy step).
    :param policy_delay: the delay (static); 1 calls ``step_fn`` directly.
    :param step_fn: ``operand -> (new operand, outputs)``.
    :param operand: what the step updates.
    :param zeros: outputs reported on skipped steps (same structure as step_fn's).
    :return: (operand, outputs).
    """
    if policy_delay == 1:
        return step_fn(operand)
    return jax.lax.cond(condition, step_fn, lambda o: (o, zeros), operand)


# ---------------------------------------------------------------------------------------------
# The algorithm as init / act / update
# ---------------------------------------------------------------------------------------------


def update_metrics(
    actor_loss: jax.Array, critic_loss: jax.Array, ent_coef: jax.Array, ent_coef_loss: jax.Array, is_policy_step: jax.Array
) -> dict[str, jax.Array]:
    """One update's metrics, by the names :attr:`SACFunctions.metrics` gives the logger.

    :param actor_loss: the actor's loss (0 on a step without a policy update).
    :param critic_loss: the critics' loss.
    :param ent_coef: the entropy coefficient the step used.
    :param ent_coef_loss: the temperature's loss (0 when it is fixed or on a step without a policy update).
    :param is_policy_step: whether the step updated the actor (bool scalar).
    :return: the metrics.
    """
    return {
        "actor_loss": actor_loss,
        "critic_loss": critic_loss,
        "ent_coef": ent_coef,
        "ent_coef_loss": ent_coef_loss,
        "policy_update": is_policy_step.astype(jnp.float32),
    }


@dataclass(frozen=True)
class SACConfig:
    """Static hyperparameters closed over by the compiled functions.

    :param tau: soft update coefficient.
    :param target_update_interval: update the target every this many gradient steps (of a training phase).
    :param target_entropy: target entropy of the temperature loss.
    :param learn_ent_coef: whether alpha is learned ("auto") or fixed.
    :param policy_delay: update the actor and alpha every this many critic updates.
    :param qf_learning_rate: the critics' own constant learning rate (SBX's ``qf_learning_rate``); None: the
        learning rate passed to :meth:`SACFunctions.update` (the schedule's), as for the actor.
    """

    tau: float
    target_update_interval: int
    target_entropy: float
    learn_ent_coef: bool
    policy_delay: int = 1
    qf_learning_rate: float | None = None

    def critic_learning_rate(self, learning_rate: jax.Array) -> jax.Array:
        """The critics' learning rate of a step: ``qf_learning_rate`` if set, else ``learning_rate``.

        :param learning_rate: the step's learning rate (traced).
        :return: the critics' learning rate.
        """
        return learning_rate if self.qf_learning_rate is None else jnp.float32(self.qf_learning_rate)


@dataclass(frozen=True)
class SACFunctions(ObservationFeatures):
    """SAC's init / act / update, built from networks, optimizers and a config (all static).

    With ``sde`` (gSDE, :mod:`sbx_fast.nets.gsde`), the actor returns (mean, log_std, latent_sde) and actions are
    tanh(mean + latent_sde @ theta_eps): in training one matrix theta_eps is drawn per gradient step from the
    step's key, shared by the batch and by the next actions of the TD target (SB3 calls ``reset_noise()`` once per
    gradient step), and differentiable in log_std; when acting, the driver passes the matrices it holds.
    """

    actor: SquashedGaussianActor
    critic: QEnsemble
    actor_tx: optax.GradientTransformation
    critic_tx: optax.GradientTransformation
    ent_tx: optax.GradientTransformation
    config: SACConfig
    init_log_ent_coef: float
    sde: GSDEConfig | None = None

    #: Constructor arguments whose value enters only the initial state (the coefficient's initial or fixed value;
    #: whether it is learned is in the config): members of one population (:mod:`sbx_fast.drivers.population`) may
    #: each have their own.
    STATE_HYPERPARAMETERS: ClassVar[tuple[str, ...]] = ("ent_coef",)

    @property
    def metrics(self) -> MetricSpec:
        """The losses and the coefficient, as SB3's SAC logs them (the temperature's loss only when it is learned)."""
        keys = {name: f"train/{name}" for name in ("actor_loss", "critic_loss", "ent_coef")}
        if self.config.learn_ent_coef:
            keys["ent_coef_loss"] = "train/ent_coef_loss"
        return MetricSpec(keys, frozenset({"actor_loss", "ent_coef_loss"}), self.config.policy_delay, "policy_update")

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> SACState:
        """Fresh parameters and optimizer states.

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the networks.
        :param n_actions: action dimension.
        :return: the state.
        """
        key, actor_params, critic_params = self.init_actor_critic(key, sample_obs, n_actions)
        log_ent_coef = jnp.asarray(self.init_log_ent_coef, jnp.float32)
        return SACState(
            actor=create_trainable(actor_params, self.actor_tx),
            critic=create_trainable(critic_params, self.critic_tx),
            critic_target=jax.tree_util.tree_map(jnp.copy, critic_params),  # own buffers: the state is donated
            log_ent_coef=create_trainable(log_ent_coef, self.ent_tx),
            key=key,
            n_updates=jnp.zeros((), jnp.int32),
        )

    def reset_networks(self, state: Any) -> Any:
        """SBX's ``param_resets``: the state with fresh networks, drawn from a split of ``state.key`` (pure, traceable:
        the drivers call it inside the compiled training call).

        Everything but the entropy coefficient is re-initialised as :meth:`init` makes it: the actor and the critics
        with their optimizer states, the target critics (copies of the new critics) and, for CrossQ, the running
        statistics. The entropy coefficient and its optimizer state, the update counter and the key stream go on, as
        in SBX (whose ``_maybe_reset_params`` rebuilds the policy, not the entropy coefficient).

        :param state: the state.
        :return: the state after the reset (same structure, shapes and dtypes).
        """
        key, init_key = jax.random.split(state.key)
        fresh = self.init(init_key, self.sample_observation(), self.actor.action_dim)
        return fresh.replace(log_ent_coef=state.log_ent_coef, key=key, n_updates=state.n_updates)

    def act(
        self, actor_params: Any, obs: Any, key: jax.Array, deterministic: bool, exploration_mat: jax.Array | None = None
    ) -> jax.Array:
        """Actions in [-1, 1]: tanh(mean) if deterministic, else a squashed Gaussian (or gSDE) sample.

        :param actor_params: actor variables (as :meth:`actor_variables` returns them).
        :param obs: a batch of observations.
        :param key: PRNG key (unused if deterministic, and by gSDE given ``exploration_mat``).
        :param deterministic: whether to return the mode.
        :param exploration_mat: gSDE only: the exploration matrix to use, one (latent_dim, action_dim) or one per
            observation (batch, latent_dim, action_dim); None draws a fresh one from ``key``.
        :return: actions, shape (batch, action_dim).
        """
        out = self.actor.apply(actor_params, self.features(obs))
        if deterministic:
            return jnp.tanh(out[0])
        return self.policy_sample(out, key, exploration_mat)[0]

    def policy_sample(
        self, actor_out: tuple[jax.Array, ...], key: jax.Array, exploration_mat: jax.Array | None = None
    ) -> tuple[jax.Array, jax.Array]:
        """Squashed actions and their log-probabilities from the actor's output (reparameterised).

        :param actor_out: (mean, log_std), or with gSDE (mean, log_std parameter, latent_sde).
        :param key: PRNG key of the Gaussian noise (gSDE: of the exploration matrix, shared by the batch).
        :param exploration_mat: gSDE only: a matrix drawn before instead of one from ``key``.
        :return: (actions in (-1, 1), log-probabilities of shape (batch,)).
        """
        if self.sde is None:
            return _squashed_gaussian(actor_out, key)
        mean, log_std, latent = actor_out
        cfg = self.sde
        return gsde.sample(
            key, mean, latent, log_std, exploration_mat, cfg.full_std, cfg.use_expln, cfg.learn_features, True, cfg.epsilon
        )

    def sample_exploration_noise(self, actor_params: Any, key: jax.Array, n_envs: int) -> jax.Array:
        """gSDE's exploration matrices, one per env, from the actor's current log_std (SB3's ``reset_noise``).

        :param actor_params: actor variables.
        :param key: PRNG key.
        :param n_envs: number of matrices.
        :return: shape (n_envs, latent_dim, action_dim).
        """
        cfg = self.sde
        if cfg is None:
            raise ValueError("sample_exploration_noise needs gSDE (use_sde=True)")
        log_std = gsde_log_std(actor_params)
        action_dim = self.actor.action_dim
        return gsde.sample_exploration_matrices(key, log_std, action_dim, n_envs, cfg.full_std, cfg.use_expln, cfg.epsilon)

    def actor_variables(self, state: SACState) -> Any:
        """What :meth:`act` needs from the state (CrossQ adds the actor's normalization statistics).

        :param state: the state.
        :return: the actor's flax variables.
        """
        return state.actor.params

    # -- populations: one compiled program, each member its own continuous hyperparameters ----------
    def traceable_hyperparameters(self) -> dict[str, float]:
        """The update's continuous hyperparameters that may be traced values (one per member of a vmapped population)
        instead of constants: tau, target_entropy, and qf_learning_rate when it is set (None: the critics follow the
        learning-rate schedule, another program).

        :return: name (the constructor argument's) -> value here.
        """
        cfg = self.config
        values = {"tau": cfg.tau, "target_entropy": cfg.target_entropy}
        if cfg.qf_learning_rate is not None:
            values["qf_learning_rate"] = cfg.qf_learning_rate
        return values

    def with_hyperparameters(self, values: Mapping[str, Any]) -> SACFunctions:
        """These functions with some of :meth:`traceable_hyperparameters` replaced, e.g. by traced scalars inside a
        population's program (they enter the update only through arithmetic, so a tracer works where a float did).

        :param values: name -> value.
        :return: the functions.
        """
        return dataclasses.replace(self, config=dataclasses.replace(self.config, **values))

    def static_hyperparameters(self) -> Hashable:
        """What members of one population must share: the config without the traceable values (equal ones compile
        the same update once those are traced)."""
        names = tuple(sorted(self.traceable_hyperparameters()))
        return names, dataclasses.replace(self.config, **dict.fromkeys(names))

    # -- what DroQ, TQC, ... replace ----------------------------------------------------------
    def critic_values(self, critic_params: Any, obs: jax.Array, actions: jax.Array, key: jax.Array) -> jax.Array:
        """Q-values of the ensemble, shape (n_critics, batch) (TQC: (n_critics, batch, n_quantiles)).

        :param critic_params: critic (or target) parameters.
        :param obs: features.
        :param actions: actions in [-1, 1].
        :param key: PRNG key (for dropout; unused by SAC).
        """
        return self.critic.apply(critic_params, obs, actions)

    def td_target(self, batch: Transitions, next_q: jax.Array, next_log_prob: jax.Array, ent_coef: jax.Array) -> jax.Array:
        """The critics' regression target (SAC: the soft TD target over the min of the target critics)."""
        return soft_td_target(batch.rewards, batch.dones, batch.discounts, next_q, next_log_prob, ent_coef)

    def critic_loss(self, q_values: jax.Array, target: jax.Array) -> jax.Array:
        """The critics' loss (SAC: 0.5 * sum of the mean squared errors)."""
        return critic_loss_fn(q_values, target)

    def actor_loss(self, log_prob: jax.Array, q_values: jax.Array, ent_coef: jax.Array) -> jax.Array:
        """The actor's loss from the critics' values at its own actions (SAC: min over critics)."""
        return actor_loss_fn(log_prob, q_values, ent_coef)

    # -- one gradient step ------------------------------------------------------------------------
    def update(self, state: SACState, batch: Transitions, key: jax.Array, learning_rate: jax.Array, step: jax.Array):
        """One gradient step, in SB3's order: entropy coefficient, critics, actor, target critics.

        With ``policy_delay`` k > 1 the entropy coefficient and the actor are updated on every k-th
        step only (counted by ``state.n_updates``), through ``lax.cond``: one compiled program for both.
        The temperature step then runs after the critic step: it reads only the actor's (unchanged)
        log-probabilities and the critic reads the old alpha, so the result is the same, and critic-only
        steps skip the actor's forward pass at the current observations.

        :param state: the current state.
        :param batch: a minibatch.
        :param key: PRNG key for the action samples (and dropout masks).
        :param learning_rate: learning rate of the three optimizers (traced; the critics' is ``qf_learning_rate`` if set).
        :param step: index of this step within the training phase (target_update_interval counts it).
        :return: (new state, metrics dict of scalars; ``policy_update`` is 1 where the actor was updated).
        """
        cfg = self.config
        key_pi, key_next, key_target, key_critic, key_actor = jax.random.split(key, 5)
        obs = self.features(batch.observations)
        next_obs = self.features(batch.next_observations)
        is_policy_step = (state.n_updates + 1) % cfg.policy_delay == 0

        if self.sde is not None:
            key_next = key_pi  # gSDE: one exploration matrix per gradient step, for these actions and the next ones

        def sample_pi(actor_params: Any) -> tuple[jax.Array, jax.Array, Callable]:
            return sample_actions(lambda p: self.actor.apply(p, obs), actor_params, key_pi, sample_fn=self.policy_sample)

        # Without a delay, SB3's order: actions for the current states first (their VJP is kept for the actor step).
        pi_sample = sample_pi(state.actor.params) if cfg.policy_delay == 1 else None
        # The entropy coefficient before this step is used throughout it, as in SB3.
        ent_coef = jnp.exp(jax.lax.stop_gradient(state.log_ent_coef.params))

        # 1. Critics: regress onto the target computed with the target networks.
        next_actions, next_log_prob = self.policy_sample(self.actor.apply(state.actor.params, next_obs), key_next)
        next_q = self.critic_values(state.critic_target, next_obs, next_actions, key_target)
        target = jax.lax.stop_gradient(self.td_target(batch, next_q, next_log_prob, ent_coef))

        def critic_objective(critic_params: Any) -> jax.Array:
            return self.critic_loss(self.critic_values(critic_params, obs, batch.actions, key_critic), target)

        critic_loss, critic_grad = jax.value_and_grad(critic_objective)(state.critic.params)
        critic = apply_gradients(state.critic, critic_grad, self.critic_tx, cfg.critic_learning_rate(learning_rate))

        # 2. Entropy coefficient and actor (through the updated critics), on policy steps.
        def policy_step(operand: tuple[Trainable, Trainable]) -> tuple[tuple[Trainable, Trainable], tuple[jax.Array, ...]]:
            actor, log_ent_coef = operand
            actions_pi, log_prob, actor_vjp = pi_sample if pi_sample is not None else sample_pi(actor.params)
            ent_loss = jnp.zeros(())
            if cfg.learn_ent_coef:
                log_ent_coef, ent_loss = temperature_update(
                    log_ent_coef, log_prob, cfg.target_entropy, self.ent_tx, learning_rate
                )

            def objective(actions: jax.Array, log_p: jax.Array) -> jax.Array:
                return self.actor_loss(log_p, self.critic_values(critic.params, obs, actions, key_actor), ent_coef)

            actor, actor_loss = policy_gradient_step(
                actor, actions_pi, log_prob, actor_vjp, objective, self.actor_tx, learning_rate
            )
            return (actor, log_ent_coef), (actor_loss, ent_loss)

        zeros = (jnp.zeros(()), jnp.zeros(()))
        (actor, log_ent_coef), (actor_loss, ent_loss) = maybe_apply(
            is_policy_step, cfg.policy_delay, policy_step, (state.actor, state.log_ent_coef), zeros
        )

        # 3. Target critics, every target_update_interval steps of the phase.
        do_update = (step % cfg.target_update_interval) == 0
        updated_target = soft_update(critic.params, state.critic_target, cfg.tau)
        critic_target = jax.tree_util.tree_map(
            lambda new, old: jnp.where(do_update, new, old), updated_target, state.critic_target
        )

        new_state = state.replace(
            actor=actor, critic=critic, critic_target=critic_target, log_ent_coef=log_ent_coef, n_updates=state.n_updates + 1
        )
        return new_state, update_metrics(actor_loss, critic_loss, ent_coef, ent_loss, is_policy_step)
