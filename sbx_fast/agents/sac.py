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

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from sbx_fast.agents.off_policy import OffPolicyAlgorithm
from sbx_fast.agents.state import Trainable, apply_gradients, create_trainable, soft_update
from sbx_fast.common.buffers import ReplayBuffer, Transitions
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.noise import ActionNoise
from sbx_fast.common.preprocessing import action_dim, preprocess_obs
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.nets import gsde
from sbx_fast.nets.distributions import squashed_gaussian_sample
from sbx_fast.nets.gsde import GSDEConfig
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import (
    OffPolicyNetSpec,
    SquashedGaussianActor,
    gsde_log_std,
    make_optimizer,
    parse_off_policy_kwargs,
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


@dataclass(frozen=True)
class SACConfig:
    """Static hyperparameters closed over by the compiled functions.

    :param tau: soft update coefficient.
    :param target_update_interval: update the target every this many gradient steps (of a training phase).
    :param target_entropy: target entropy of the temperature loss.
    :param learn_ent_coef: whether alpha is learned ("auto") or fixed.
    :param policy_delay: update the actor and alpha every this many critic updates.
    """

    tau: float
    target_update_interval: int
    target_entropy: float
    learn_ent_coef: bool
    policy_delay: int = 1


@dataclass(frozen=True)
class SACFunctions:
    """SAC's init / act / update, built from networks, optimizers and a config (all static).

    With ``sde`` (gSDE, :mod:`sbx_fast.nets.gsde`), the actor returns (mean, log_std, latent_sde) and actions are
    tanh(mean + latent_sde @ theta_eps): in training one matrix theta_eps is drawn per gradient step from the
    step's key, shared by the batch and by the next actions of the TD target (SB3 calls ``reset_noise()`` once per
    gradient step), and differentiable in log_std; when acting, the driver passes the matrices it holds.
    """

    observation_space: gym.Space
    normalize_images: bool
    actor: SquashedGaussianActor
    critic: QEnsemble
    actor_tx: optax.GradientTransformation
    critic_tx: optax.GradientTransformation
    ent_tx: optax.GradientTransformation
    config: SACConfig
    init_log_ent_coef: float
    sde: GSDEConfig | None = None

    def features(self, obs: Any) -> jax.Array:
        return preprocess_obs(obs, self.observation_space, self.normalize_images)

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> SACState:
        """Fresh parameters and optimizer states.

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the networks.
        :param n_actions: action dimension.
        :return: the state.
        """
        key, actor_key, critic_key = jax.random.split(key, 3)
        features = self.features(sample_obs)
        actor_params = self.actor.init(actor_key, features)
        critic_params = self.critic.init(critic_key, features, jnp.zeros((features.shape[0], n_actions)))
        log_ent_coef = jnp.asarray(self.init_log_ent_coef, jnp.float32)
        return SACState(
            actor=create_trainable(actor_params, self.actor_tx),
            critic=create_trainable(critic_params, self.critic_tx),
            critic_target=jax.tree_util.tree_map(jnp.copy, critic_params),  # own buffers: the state is donated
            log_ent_coef=create_trainable(log_ent_coef, self.ent_tx),
            key=key,
            n_updates=jnp.zeros((), jnp.int32),
        )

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
        :param learning_rate: learning rate of all three optimizers (traced).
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
        critic = apply_gradients(state.critic, critic_grad, self.critic_tx, learning_rate)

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
        metrics = {
            "actor_loss": actor_loss,
            "critic_loss": critic_loss,
            "ent_coef": ent_coef,
            "ent_coef_loss": ent_loss,
            "policy_update": is_policy_step.astype(jnp.float32),
        }
        return new_state, metrics


# ---------------------------------------------------------------------------------------------
# The SB3-shaped shell
# ---------------------------------------------------------------------------------------------


def parse_ent_coef(ent_coef: str | float) -> tuple[bool, float]:
    """SB3's ``ent_coef``: "auto", "auto_<init>" or a fixed positive number.

    :param ent_coef: the user's value.
    :return: (learn it, initial value).
    """
    if isinstance(ent_coef, str):
        if not ent_coef.startswith("auto"):
            raise SbxFastInputError(f"ent_coef must be 'auto', 'auto_<init value>' or a float, got {ent_coef!r}")
        init = 1.0
        if "_" in ent_coef:
            try:
                init = float(ent_coef.split("_", 1)[1])
            except ValueError as e:
                raise SbxFastInputError(
                    f"Cannot read the initial value in ent_coef={ent_coef!r} (expected e.g. 'auto_0.1')"
                ) from e
        if not init > 0:
            raise SbxFastInputError(f"The initial value of ent_coef must be > 0, got {init}")
        return True, init
    value = float(ent_coef)
    if not value > 0 or not np.isfinite(value):
        raise SbxFastInputError(f"ent_coef must be > 0, got {ent_coef!r}")
    return False, value


def sde_config(spec: OffPolicyNetSpec) -> GSDEConfig | None:
    """gSDE's options for the SAC family (None without ``use_sde``): squashed, and ``learn_features=True`` as SB3's
    SAC actor sets it (the features the noise is linear in are trained through the noise and sigma_hat).

    :param spec: the parsed policy_kwargs.
    :return: the config.
    """
    if not spec.use_sde:
        return None
    return GSDEConfig(full_std=spec.full_std, use_expln=spec.use_expln, learn_features=True, squash_output=True)


class SAC(OffPolicyAlgorithm):
    """Soft Actor-Critic (SAC): off-policy maximum-entropy actor-critic.

    Paper: https://arxiv.org/abs/1801.01290 and https://arxiv.org/abs/1812.05905.
    Same constructor, defaults and behaviour as ``stable_baselines3.SAC``; the update is a
    compiled JAX function and all gradient steps of a training phase run in one call.

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations) or
        "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's).
    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: soft update coefficient of the target networks ("Polyak update", between 0 and 1).
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or a tuple
        ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: action noise (in the policy's [-1, 1] space) for exploration; usually None for SAC.
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer); chosen
        from the observation space and ``n_steps`` if None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer (needs
        ``replay_buffer_kwargs=dict(handle_timeout_termination=False)``).
    :param n_steps: length of the n-step return (1: standard one-step targets).
    :param ent_coef: entropy coefficient alpha: "auto" (learned, initial value 1), "auto_0.1" (learned,
        initial value 0.1) or a fixed float.
    :param target_update_interval: update the target networks every this many gradient steps.
    :param target_entropy: target entropy when learning alpha; "auto" means -prod(action_space.shape).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates
        (not in SB3's SAC; SBX's, default 1: every step).
    :param use_sde: generalized State-Dependent Exploration (gSDE, https://arxiv.org/abs/2005.05719) instead of
        unstructured Gaussian noise: the noise is linear in the actor's last hidden layer, through an exploration
        matrix held between resamples (smooth actions); in training, one matrix per gradient step.
    :param sde_sample_freq: resample the gSDE exploration matrix every n steps; -1: only at the start of each rollout
        (every ``train_freq``; never because an episode ended).
    :param use_sde_at_warmup: use gSDE instead of uniform random actions during warm-up (``learning_starts``).
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options: net_arch (list, or dict(pi=..., qf=...)), activation_fn,
        n_critics, optimizer_class, optimizer_kwargs, normalize_images, dtype ("bfloat16" for bf16 matmuls);
        for gSDE: log_std_init (-3), full_std (True), use_expln (False), clip_mean (2.0: the mean is clipped to
        [-2, 2] before tanh, as SB3's hard tanh).
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.agents.device`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    policy_aliases: ClassVar[dict[str, str]] = {"MlpPolicy": "MlpPolicy", "MultiInputPolicy": "MultiInputPolicy"}
    algo_name: ClassVar[str] = "SAC"
    state: SACState
    _metric_keys: ClassVar[dict[str, str]] = {
        "actor_loss": "train/actor_loss",
        "critic_loss": "train/critic_loss",
        "ent_coef": "train/ent_coef",
        "ent_coef_loss": "train/ent_coef_loss",
    }

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        policy_delay: int = 1,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        n_envs: int | None = None,
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            n_envs=n_envs,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
        )
        self.ent_coef = ent_coef
        self.target_entropy = target_entropy
        self.target_update_interval = target_update_interval
        self.policy_delay = policy_delay
        if not isinstance(target_update_interval, (int, np.integer)) or target_update_interval < 1:
            raise SbxFastInputError(f"target_update_interval must be an int >= 1, got {target_update_interval!r}")
        if not isinstance(policy_delay, (int, np.integer)) or isinstance(policy_delay, bool) or policy_delay < 1:
            raise SbxFastInputError(f"policy_delay must be an int >= 1, got {policy_delay!r}")
        parse_ent_coef(ent_coef)
        if _init_setup_model:
            self._setup_model()

    # -- hooks of OffPolicyAlgorithm --------------------------------------------------------------
    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_off_policy_kwargs(self.policy_kwargs, use_sde=self.use_sde)

    def _resolved_target_entropy(self) -> float:
        if self.target_entropy == "auto":
            return -float(np.prod(self.action_space.shape).astype(np.float32))
        try:
            return float(self.target_entropy)
        except (TypeError, ValueError) as e:
            raise SbxFastInputError(f"target_entropy must be 'auto' or a float, got {self.target_entropy!r}") from e

    def _function_kwargs(self, spec: OffPolicyNetSpec) -> dict[str, Any]:
        """The fields of :class:`SACFunctions` (the subclasses replace the critic and add their own)."""
        learn_ent, init_ent = parse_ent_coef(self.ent_coef)
        lr0 = self.lr_schedule(1.0)
        n_actions = action_dim(self.action_space)
        return dict(
            observation_space=self.observation_space,
            normalize_images=spec.normalize_images,
            actor=SquashedGaussianActor(spec.pi_arch, n_actions, spec.activation_fn, spec.dtype, **spec.actor_sde_kwargs()),
            critic=QEnsemble(spec.qf_arch, spec.n_critics, spec.activation_fn, dtype=spec.dtype),
            actor_tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, lr0),
            critic_tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, lr0),
            ent_tx=make_optimizer(optax.adam, {}, lr0),
            config=SACConfig(
                tau=float(self.tau),
                target_update_interval=int(self.target_update_interval),
                target_entropy=self._resolved_target_entropy(),
                learn_ent_coef=learn_ent,
                policy_delay=int(getattr(self, "policy_delay", 1)),  # models saved before policy_delay existed
            ),
            init_log_ent_coef=float(np.log(init_ent)),
            sde=sde_config(spec),
        )

    def _build_functions(self, spec: OffPolicyNetSpec) -> SACFunctions:
        return SACFunctions(**self._function_kwargs(spec))

    def _actor_params(self) -> Any:
        return self._fns.actor_variables(self.state)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params()

    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 4,
        tb_log_name: str = "SAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SAC:
        """Train the model (see :meth:`OffPolicyAlgorithm.learn`).

        :param total_timesteps: number of env steps to train for.
        :param callback: a callback, a list of callbacks, or a function(locals, globals) -> bool.
        :param log_interval: dump the logs every this many episodes.
        :param tb_log_name: name of the tensorboard run.
        :param reset_num_timesteps: restart the timestep count (False continues it).
        :param progress_bar: show a progress bar (tqdm and rich).
        :return: the trained model.
        """
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
