"""PPO's math as pure functions (the ``PPO`` shell in :mod:`sbx_fast.agents.ppo` documents the API).

Everything here is a function of arrays and a static :class:`PPOFunctions` (networks, distribution,
optimizer, static config); nothing depends on the host driver, so a device driver runs the same code
inside its own ``lax.scan``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sbx_fast.agents.ppo.losses import (
    approx_kl,
    bootstrap_timeouts,
    clipped_surrogate_loss,
    compute_gae,
    explained_variance,
    masked_mean,
    normalize_advantages,
    swap_and_flatten,
    value_loss_fn,
)
from sbx_fast.agents.state import ObservationFeatures, Trainable, create_trainable
from sbx_fast.common.rollout_buffer import RolloutData
from sbx_fast.drivers.contract import MetricSpec
from sbx_fast.nets import gsde
from sbx_fast.nets.actor_critic import ActionDistribution, ActorCritic
from sbx_fast.nets.policies import set_learning_rate


class PPOState(struct.PyTreeNode):
    """Everything PPO learns, as one pytree.

    :param policy: actor-critic parameters (``{"params": ...}``) with the optimizer state (clip, then Adam).
    :param key: PRNG key of the minibatch permutations and of ``predict``'s samples.
    """

    policy: Trainable
    key: jax.Array  # uint32[2]


class PPOHyperparams(NamedTuple):
    """Hyperparameters that may change between updates (traced: a schedule never recompiles).

    :param learning_rate: the optimizer's learning rate.
    :param clip_range: policy ratio clipping epsilon.
    :param clip_range_vf: value clipping range (ignored unless ``PPOConfig.clip_vf``).
    :param ent_coef: entropy coefficient.
    :param vf_coef: value loss coefficient.
    :param target_kl: early-stop threshold (``inf`` for none).
    """

    learning_rate: jax.Array
    clip_range: jax.Array
    clip_range_vf: jax.Array
    ent_coef: jax.Array
    vf_coef: jax.Array
    target_kl: jax.Array


class PPOBatch(NamedTuple):
    """Flat samples of one rollout (leading axis n_steps * n_envs, env-major as SB3's ``swap_and_flatten``).

    :param observations: observations (a dict for Dict spaces).
    :param actions: actions taken.
    :param old_values: values at collection time.
    :param old_log_prob: log-probabilities at collection time.
    :param advantages: GAE advantages.
    :param returns: TD(lambda) returns (advantages + values).
    """

    observations: Any
    actions: jax.Array
    old_values: jax.Array
    old_log_prob: jax.Array
    advantages: jax.Array
    returns: jax.Array


@dataclass(frozen=True)
class PPOConfig:
    """Static hyperparameters (changing one builds new compiled functions).

    :param n_epochs: passes over the rollout per update.
    :param batch_size: minibatch size.
    :param gamma: discount.
    :param gae_lambda: GAE lambda.
    :param normalize_advantage: normalize advantages per minibatch.
    :param clip_vf: clip the value function (``clip_range_vf`` is not None).
    :param early_stop: whether the program has SB3's target_kl early stop at all (a target_kl is set). False
        (target_kl None) compiles every minibatch as a plain update: no per-minibatch test, branch or select.
    :param branch_early_stop: how the minibatches after a target_kl early stop are skipped. True: a ``lax.cond``
        per minibatch runs nothing after the stop (the CPU's choice: a branch is free there). False: every
        minibatch is computed and its result kept only while training is active (a select), for accelerators,
        where XLA's GPU conditional makes the host wait for the device at every minibatch (it copies the
        predicate to the host); the results are the same.
    """

    n_epochs: int = 10
    batch_size: int = 64
    gamma: float = 0.99
    gae_lambda: float = 0.95
    normalize_advantage: bool = True
    clip_vf: bool = False
    early_stop: bool = True
    branch_early_stop: bool = True


# ---------------------------------------------------------------------------------------------
# init / act / evaluate / update
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PPOFunctions(ObservationFeatures):
    """PPO's pure functions, built from the network, the action distribution, the optimizer and a config.

    :param observation_space: the observation space (for preprocessing).
    :param normalize_images: divide image observations by 255.
    :param network: the actor-critic module.
    :param dist: the action distribution.
    :param tx: the optimizer (from :func:`make_ppo_optimizer`).
    :param config: static hyperparameters.
    :param gsde: gSDE's options for Box actions (None: the state-independent Gaussian). With gSDE the network's
        ``log_std`` is the (latent_dim, action_dim) (or (latent_dim, 1)) parameter of the exploration matrix, the
        action is mean + latent_pi @ theta_eps (not squashed), and log-probability and entropy use sigma_hat.
    """

    network: ActorCritic
    dist: ActionDistribution
    tx: optax.GradientTransformation
    config: PPOConfig
    gsde: gsde.GSDEConfig | None = None

    @property
    def metrics(self) -> MetricSpec:
        """SB3's PPO metrics (``std`` for Gaussian policies); ``n_epochs_run`` is counted, not logged."""
        names = ("entropy_loss", "policy_gradient_loss", "value_loss", "approx_kl", "clip_fraction", "loss")
        return MetricSpec({name: f"train/{name}" for name in (*names, "explained_variance", "std")}, policy_flag=None)

    def init(self, key: jax.Array, sample_obs: Any) -> PPOState:
        """Fresh parameters and optimizer state.

        :param key: PRNG key.
        :param sample_obs: a batch of one observation, to shape the network.
        :return: the state.
        """
        key, init_key = jax.random.split(key)
        params = self.network.init(init_key, self.features(sample_obs))
        return PPOState(policy=create_trainable(params, self.tx), key=key)

    def log_std(self, params: Any) -> jax.Array | None:
        """The Gaussian's log std parameter (None for discrete actions)."""
        return params["params"].get("log_std") if self.network.log_std_shape else None

    def exploration_matrices(self, params: Any, key: jax.Array, n_envs: int) -> jax.Array:
        """gSDE: one exploration matrix per env (SB3's ``reset_noise(n_envs)``), shape (n_envs, latent_dim, action_dim).

        :param params: ``state.policy.params``.
        :param key: PRNG key (the same key gives the same matrices: resample by changing it).
        :param n_envs: number of envs.
        """
        cfg = self.gsde
        return gsde.sample_exploration_matrices(
            key, self.log_std(params), self.dist.n_outputs, n_envs, cfg.full_std, cfg.use_expln, cfg.epsilon
        )

    def _sample(
        self, params: Any, out: jax.Array, latent: jax.Array, key: jax.Array, exploration_mat: jax.Array | None
    ) -> jax.Array:
        if self.gsde is None:
            return self.dist.sample(key, out, self.log_std(params))
        if exploration_mat is None:
            cfg = self.gsde
            log_std = self.log_std(params)
            exploration_mat = gsde.sample_exploration_matrix(
                key, log_std, self.dist.n_outputs, (), cfg.full_std, cfg.use_expln, cfg.epsilon
            )
        actions = out + gsde.get_noise(latent, exploration_mat, self.gsde.learn_features)
        return actions.reshape((out.shape[0], *self.dist.action_shape))

    def _log_prob_entropy(
        self, params: Any, out: jax.Array, latent: jax.Array, actions: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        log_std = self.log_std(params)
        if self.gsde is None:
            return self.dist.log_prob(out, log_std, actions), self.dist.entropy(out, log_std)
        cfg = self.gsde
        sigma_hat = gsde.action_std(
            latent, log_std, self.dist.n_outputs, cfg.full_std, cfg.use_expln, cfg.learn_features, cfg.epsilon
        )
        flat = actions.reshape((out.shape[0], -1))
        return gsde.log_prob(flat, out, sigma_hat, False, cfg.epsilon), gsde.entropy(sigma_hat)

    def act(
        self,
        params: Any,
        obs: Any,
        key: jax.Array | None,
        deterministic: bool,
        exploration_mat: jax.Array | None = None,
    ) -> jax.Array:
        """Actions for a batch of observations (Box: unclipped Gaussian samples, or the mean).

        :param params: ``state.policy.params``.
        :param obs: observations (storage dtype).
        :param key: PRNG key (unused if deterministic, or with gSDE and ``exploration_mat``).
        :param deterministic: return the mode.
        :param exploration_mat: gSDE only: the matrices to use (one per row, from :meth:`exploration_matrices`);
            None draws one matrix from ``key`` for the whole batch.
        :return: actions, shape (batch, *action_shape).
        """
        out, latent = self.network.apply(params, self.features(obs), method=ActorCritic.policy)
        if deterministic:
            return self.dist.mode(out)
        return self._sample(params, out, latent, key, exploration_mat)

    def act_value_log_prob(
        self, params: Any, obs: Any, key: jax.Array, exploration_mat: jax.Array | None = None
    ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """What SB3's ``policy.forward`` returns for collection: (actions, values, log-probabilities).

        :param params: ``state.policy.params``.
        :param obs: observations.
        :param key: PRNG key.
        :param exploration_mat: gSDE only: per-row matrices (see :meth:`act`).
        :return: (actions, values (batch,), log_prob (batch,)).
        """
        out, values, latent = self.network.apply(params, self.features(obs))
        actions = self._sample(params, out, latent, key, exploration_mat)
        return actions, values, self._log_prob_entropy(params, out, latent, actions)[0]

    def value(self, params: Any, obs: Any) -> jax.Array:
        """V(s), shape (batch,)."""
        return self.network.apply(params, self.features(obs), method=ActorCritic.value)

    def evaluate_actions(self, params: Any, obs: Any, actions: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """SB3's ``evaluate_actions``: (values, log_prob, entropy), each shape (batch,).

        :param params: network parameters.
        :param obs: observations.
        :param actions: actions taken.
        """
        out, values, latent = self.network.apply(params, self.features(obs))
        log_prob, entropy = self._log_prob_entropy(params, out, latent, actions)
        return values, log_prob, entropy

    def loss(
        self, params: Any, batch: PPOBatch, mask: jax.Array, hp: PPOHyperparams
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        """PPO's loss on one minibatch: clipped surrogate + ent_coef * (-entropy) + vf_coef * value loss.

        :param params: network parameters (differentiated).
        :param batch: the minibatch.
        :param mask: 0/1 weights (0 on the padding of a truncated minibatch).
        :param hp: hyperparameters.
        :return: (loss, metrics: policy_gradient_loss, value_loss, entropy_loss, clip_fraction, approx_kl, loss).
        """
        values, log_prob, entropy = self.evaluate_actions(params, batch.observations, batch.actions)
        advantages = batch.advantages
        if self.config.normalize_advantage:
            advantages = normalize_advantages(advantages, mask)
        ratio = jnp.exp(log_prob - batch.old_log_prob)
        pg_loss, clip_fraction = clipped_surrogate_loss(ratio, advantages, hp.clip_range, mask)
        clip_vf = hp.clip_range_vf if self.config.clip_vf else None
        v_loss = value_loss_fn(values, batch.old_values, batch.returns, clip_vf, mask)
        entropy_loss = -masked_mean(entropy, mask)
        loss = pg_loss + hp.ent_coef * entropy_loss + hp.vf_coef * v_loss
        metrics = {
            "policy_gradient_loss": pg_loss,
            "value_loss": v_loss,
            "entropy_loss": entropy_loss,
            "clip_fraction": clip_fraction,
            "approx_kl": jax.lax.stop_gradient(approx_kl(log_prob, batch.old_log_prob, mask)),
            "loss": loss,
        }
        return loss, metrics

    def update(
        self, policy: Trainable, batch: PPOBatch, mask: jax.Array, hp: PPOHyperparams
    ) -> tuple[Trainable, dict[str, jax.Array], jax.Array]:
        """One minibatch step, skipped (SB3's early stop) when approx_kl > 1.5 * target_kl before it.

        :param policy: parameters and optimizer state.
        :param batch: the minibatch.
        :param mask: 0/1 weights of its valid rows.
        :param hp: hyperparameters.
        :return: (policy, metrics of this minibatch, whether the early stop triggered).
        """
        (_, metrics), grads = jax.value_and_grad(self.loss, has_aux=True)(policy.params, batch, mask, hp)
        clip_state, opt_state = policy.opt_state
        opt_state = set_learning_rate(opt_state, hp.learning_rate)
        updates, new_opt_state = self.tx.update(grads, (clip_state, opt_state), policy.params)
        stepped = Trainable(params=optax.apply_updates(policy.params, updates), opt_state=new_opt_state)
        if not self.config.early_stop:
            return stepped, metrics, jnp.array(False)
        stop = metrics["approx_kl"] > 1.5 * hp.target_kl
        policy = jax.tree_util.tree_map(lambda old, new: jnp.where(stop, old, new), policy, stepped)
        return policy, metrics, stop

    def train_epochs(self, state: PPOState, batch: PPOBatch, hp: PPOHyperparams) -> tuple[PPOState, dict[str, jax.Array]]:
        """All ``n_epochs`` passes of shuffled minibatches over one rollout, as one ``lax.scan`` of scans.

        Each epoch draws a permutation from ``state.key``; a rollout whose size is not a multiple of
        ``batch_size`` ends each epoch with SB3's truncated minibatch (padded, with a mask). After SB3's
        target_kl early stop every remaining minibatch is a no-op (``lax.cond``, or a select with
        ``config.branch_early_stop`` False: see :class:`PPOConfig`; none of it without ``config.early_stop``), so
        the result equals SB3's ``break``.
        Metrics follow SB3's logging: losses and clip fraction averaged over the minibatches whose loss was
        computed (the stopping one included), approx_kl over those of the last epoch that ran, loss of the last
        computed minibatch, and ``n_epochs_run`` (what SB3 adds to n_updates).

        :param state: the state.
        :param batch: the flat rollout.
        :param hp: hyperparameters.
        :return: (state, metrics).
        """
        cfg = self.config
        n = batch.advantages.shape[0]
        n_minibatches = math.ceil(n / cfg.batch_size)
        padded = n_minibatches * cfg.batch_size
        masks = (jnp.arange(padded) < n).astype(jnp.float32).reshape(n_minibatches, cfg.batch_size)
        key, *epoch_keys = jax.random.split(state.key, cfg.n_epochs + 1)
        names = ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction")
        zero = jnp.zeros((), jnp.float32)
        carry = {
            "policy": state.policy,
            "active": jnp.array(True),
            "sums": {name: zero for name in names},
            "count": zero,
            "kl_sum": zero,
            "kl_count": zero,
            "loss": zero,
            "epochs": jnp.zeros((), jnp.int32),
        }

        def minibatch(carry: dict, xs: tuple[jax.Array, jax.Array]) -> tuple[dict, None]:
            indices, mask = xs

            def step(carry: dict) -> dict:
                mb = jax.tree_util.tree_map(lambda x: x[indices], batch)
                policy, metrics, stop = self.update(carry["policy"], mb, mask, hp)
                return {
                    "policy": policy,
                    "active": ~stop,
                    "sums": {name: carry["sums"][name] + metrics[name] for name in names},
                    "count": carry["count"] + 1.0,
                    "kl_sum": carry["kl_sum"] + metrics["approx_kl"],
                    "kl_count": carry["kl_count"] + 1.0,
                    "loss": metrics["loss"],
                    "epochs": carry["epochs"],
                }

            if not cfg.early_stop:
                return step(carry), None
            if cfg.branch_early_stop:
                return jax.lax.cond(carry["active"], step, lambda c: c, carry), None
            stepped = step(carry)
            return jax.tree_util.tree_map(lambda new, old: jnp.where(carry["active"], new, old), stepped, carry), None

        def epoch(carry: dict, epoch_key: jax.Array) -> tuple[dict, None]:
            permutation = jax.random.permutation(epoch_key, n)
            indices = jnp.concatenate([permutation, jnp.zeros((padded - n,), permutation.dtype)])
            started = carry["active"]
            # approx_kl is logged for the last epoch that ran: restart its sums only when this one runs.
            carry = dict(
                carry,
                kl_sum=jnp.where(started, 0.0, carry["kl_sum"]),
                kl_count=jnp.where(started, 0.0, carry["kl_count"]),
                epochs=carry["epochs"] + started.astype(jnp.int32),
            )
            carry, _ = jax.lax.scan(minibatch, carry, (indices.reshape(n_minibatches, cfg.batch_size), masks))
            return carry, None

        carry, _ = jax.lax.scan(epoch, carry, jnp.stack(epoch_keys))
        count = jnp.maximum(carry["count"], 1.0)
        metrics = {name: value / count for name, value in carry["sums"].items()}
        metrics["approx_kl"] = carry["kl_sum"] / jnp.maximum(carry["kl_count"], 1.0)
        metrics["loss"] = carry["loss"]
        metrics["n_epochs_run"] = carry["epochs"]
        log_std = self.log_std(carry["policy"].params)
        if log_std is not None:
            metrics["std"] = jnp.mean(jnp.exp(log_std))
        return state.replace(policy=carry["policy"], key=key), metrics

    def make_batch(
        self,
        observations: Any,
        actions: jax.Array,
        rewards: jax.Array,
        episode_starts: jax.Array,
        values: jax.Array,
        log_probs: jax.Array,
        last_values: jax.Array,
        last_dones: jax.Array,
    ) -> PPOBatch:
        """GAE over a time-major rollout, flattened into a :class:`PPOBatch` (what a device driver calls).

        :param observations: (T, n_envs, ...) observations.
        :param actions: (T, n_envs, ...) actions.
        :param rewards: (T, n_envs) rewards, time-outs already bootstrapped.
        :param episode_starts: (T, n_envs).
        :param values: (T, n_envs) values at collection.
        :param log_probs: (T, n_envs) log-probabilities at collection.
        :param last_values: (n_envs,) values after the last step.
        :param last_dones: (n_envs,) episode ends of the last step.
        :return: the batch.
        """
        cfg = self.config
        advantages, returns = compute_gae(rewards, values, episode_starts, last_values, last_dones, cfg.gamma, cfg.gae_lambda)
        flat = swap_and_flatten
        return PPOBatch(
            observations=jax.tree_util.tree_map(flat, observations),
            actions=flat(actions),
            old_values=flat(values),
            old_log_prob=flat(log_probs),
            advantages=flat(advantages),
            returns=flat(returns),
        )

    def train_on_rollout(
        self, state: PPOState, rollout: RolloutData, last_obs: Any, last_dones: jax.Array, hp: PPOHyperparams
    ) -> tuple[PPOState, dict[str, jax.Array]]:
        """The host driver's whole update, one compiled call: values and log-probabilities of the rollout (with
        the parameters that collected it), time-out bootstrapping, GAE, then :meth:`train_epochs`.

        :param state: the state (its parameters collected the rollout).
        :param rollout: the rollout as stored on the host.
        :param last_obs: observations after the last step, (n_envs, ...).
        :param last_dones: episode ends of the last step, (n_envs,).
        :param hp: hyperparameters.
        :return: (state, metrics, with explained_variance).
        """
        n_steps, n_envs = rollout.rewards.shape
        params = state.policy.params

        def time_major(fn: Any, *trees: Any) -> jax.Array:
            flat = [jax.tree_util.tree_map(lambda x: x.reshape((n_steps * n_envs, *x.shape[2:])), t) for t in trees]
            return jax.tree_util.tree_map(lambda y: y.reshape((n_steps, n_envs, *y.shape[1:])), fn(*flat))

        values, log_probs, _ = time_major(
            lambda o, a: self.evaluate_actions(params, o, a), rollout.observations, rollout.actions
        )
        timeout_values = time_major(lambda o: self.value(params, o), rollout.timeout_observations)
        rewards = bootstrap_timeouts(rollout.rewards, rollout.timeouts, timeout_values, self.config.gamma)
        last_values = self.value(params, last_obs)
        batch = self.make_batch(
            rollout.observations, rollout.actions, rewards, rollout.episode_starts, values, log_probs, last_values, last_dones
        )
        state, metrics = self.train_epochs(state, batch, hp)
        metrics["explained_variance"] = explained_variance(batch.old_values, batch.returns)
        return state, metrics
