"""A2C's math as pure functions (the ``A2C`` shell in :mod:`sbx_fast.agents.a2c` documents the API).

A2C is the simplest member of the PPO family: the same actor-critic network, collection, time-out bootstrap
and GAE (all inherited from :class:`~sbx_fast.agents.ppo.core.PPOFunctions`), and an update that is ONE
gradient step on the whole rollout: no minibatches, no epochs, no ratio clipping, as SB3's ``A2C.train``:

    loss = policy_loss + ent_coef * entropy_loss + vf_coef * value_loss,
    policy_loss = -mean(A * log pi(a|s)),  value_loss = mean((R - V(s))^2),  entropy_loss = -mean(H[pi(.|s)]),

then the gradient clipped to global norm ``max_grad_norm`` and one step of the optimizer (by default RMSprop as
PyTorch computes it: :func:`torch_rmsprop_kwargs`). Only what differs from PPO is written here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from sbx_fast.agents.ppo.core import PPOBatch, PPOFunctions, PPOState
from sbx_fast.agents.ppo.losses import masked_mean, normalize_advantages, value_loss_fn
from sbx_fast.agents.state import Trainable
from sbx_fast.drivers.contract import MetricSpec
from sbx_fast.nets.policies import set_learning_rate

__all__ = [
    "A2CBatch",
    "A2CConfig",
    "A2CFunctions",
    "A2CHyperparams",
    "A2CState",
    "a2c_losses",
    "torch_rmsprop_kwargs",
]

A2CState = PPOState  # the actor-critic's parameters with the optimizer state (clip, then RMSprop or Adam), and a key
A2CBatch = PPOBatch  # the flat rollout; A2C does not read ``old_log_prob`` (no ratio)


def torch_rmsprop_kwargs(alpha: float = 0.99, eps: float = 1e-5) -> dict[str, Any]:
    """``optax.rmsprop``'s arguments that give PyTorch's ``RMSprop(alpha=alpha, eps=eps, weight_decay=0)`` (no
    momentum, not centered), the optimizer SB3's A2C builds with ``use_rms_prop=True``.

    PyTorch: v = alpha * v + (1 - alpha) * g^2 from v = 0, then p -= lr * g / (sqrt(v) + eps).
    optax's defaults differ in where eps goes (``eps_in_sqrt=True``: g / sqrt(v + eps)); ``initial_scale=0`` is
    already PyTorch's zero start (TensorFlow's RMSprop starts at 1). Proven against PyTorch update by update in
    ``tests/test_a2c.py`` (one SB3 A2C update, parameters to ~1e-6).

    :param alpha: the decay of the squared-gradient average (PyTorch's name; optax's ``decay``).
    :param eps: added to the root of the average.
    :return: keyword arguments for ``optax.rmsprop`` (without the learning rate).
    """
    return dict(decay=alpha, eps=eps, initial_scale=0.0, eps_in_sqrt=False)


class A2CHyperparams(NamedTuple):
    """Hyperparameters that may change between updates (traced: a schedule never recompiles).

    :param learning_rate: the optimizer's learning rate.
    :param ent_coef: entropy coefficient.
    :param vf_coef: value loss coefficient.
    """

    learning_rate: jax.Array
    ent_coef: jax.Array
    vf_coef: jax.Array


@dataclass(frozen=True)
class A2CConfig:
    """Static hyperparameters (changing one builds new compiled functions).

    :param gamma: discount.
    :param gae_lambda: GAE lambda (1: the n-step returns of classic A2C).
    :param normalize_advantage: normalize the advantages over the whole rollout (not in the original A2C).
    """

    gamma: float = 0.99
    gae_lambda: float = 1.0
    normalize_advantage: bool = False


# ---------------------------------------------------------------------------------------------
# The math (unit-tested against NumPy)
# ---------------------------------------------------------------------------------------------


def a2c_losses(
    advantages: jax.Array,
    log_prob: jax.Array,
    entropy: jax.Array,
    values: jax.Array,
    returns: jax.Array,
    mask: jax.Array,
    normalize_advantage: bool,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """A2C's three loss terms, as SB3's ``A2C.train`` computes them.

    :param advantages: GAE advantages, shape (batch,).
    :param log_prob: log pi(a|s) of the taken actions under the current parameters.
    :param entropy: entropy of pi(.|s).
    :param values: V(s) under the current parameters.
    :param returns: TD(lambda) returns (the value targets).
    :param mask: 0/1 weights of the rows (all ones for a rollout).
    :param normalize_advantage: (A - mean) / (std + 1e-8) first (torch's unbiased std; a single row is left as is).
    :return: (policy_loss = -mean(A log_prob), value_loss = mean((R - V)^2), entropy_loss = -mean(entropy)).
    """
    if normalize_advantage:
        advantages = normalize_advantages(advantages, mask)
    policy_loss = -masked_mean(advantages * log_prob, mask)
    value_loss = value_loss_fn(values, values, returns, None, mask)
    entropy_loss = -masked_mean(entropy, mask)
    return policy_loss, value_loss, entropy_loss


# ---------------------------------------------------------------------------------------------
# The update (everything else is PPOFunctions')
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class A2CFunctions(PPOFunctions):
    """A2C's pure functions: :class:`~sbx_fast.agents.ppo.core.PPOFunctions` (network, acting, collection values,
    ``make_batch``'s GAE, ``train_on_rollout``'s time-out bootstrap and explained variance) with A2C's update.

    :param observation_space: the observation space (for preprocessing).
    :param normalize_images: divide image observations by 255.
    :param network: the actor-critic module.
    :param dist: the action distribution.
    :param tx: the optimizer (from :func:`~sbx_fast.agents.ppo.losses.make_ppo_optimizer`: global-norm clipping, then
        RMSprop or Adam).
    :param config: static hyperparameters (:class:`A2CConfig`).
    :param gsde: gSDE's options for Box actions (None: the state-independent Gaussian), as in PPO.
    """

    config: A2CConfig  # type: ignore[assignment]  # A2C's, not PPO's

    @property
    def metrics(self) -> MetricSpec:
        """SB3's A2C metrics (``std`` for Gaussian policies); ``loss`` is computed, not logged (SB3 logs none)."""
        names = ("entropy_loss", "policy_loss", "value_loss", "explained_variance", "std")
        return MetricSpec({name: f"train/{name}" for name in names}, policy_flag=None)

    def loss(
        self, params: Any, batch: A2CBatch, mask: jax.Array, hp: A2CHyperparams
    ) -> tuple[jax.Array, dict[str, jax.Array]]:
        """policy_loss + ent_coef * entropy_loss + vf_coef * value_loss on the rollout (see :func:`a2c_losses`).

        :param params: network parameters (differentiated).
        :param batch: the flat rollout.
        :param mask: 0/1 weights of its rows.
        :param hp: hyperparameters.
        :return: (loss, metrics: policy_loss, value_loss, entropy_loss, loss).
        """
        values, log_prob, entropy = self.evaluate_actions(params, batch.observations, batch.actions)
        policy_loss, value_loss, entropy_loss = a2c_losses(
            batch.advantages, log_prob, entropy, values, batch.returns, mask, self.config.normalize_advantage
        )
        loss = policy_loss + hp.ent_coef * entropy_loss + hp.vf_coef * value_loss
        return loss, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy_loss": entropy_loss, "loss": loss}

    def update(
        self, policy: Trainable, batch: A2CBatch, mask: jax.Array, hp: A2CHyperparams
    ) -> tuple[Trainable, dict[str, jax.Array], jax.Array]:
        """One gradient step: the loss's gradient, clipped to the global norm ``max_grad_norm``, then the optimizer.

        :param policy: parameters and optimizer state.
        :param batch: the flat rollout.
        :param mask: 0/1 weights of its rows.
        :param hp: hyperparameters.
        :return: (policy, metrics, False: A2C never stops early; PPO's signature).
        """
        (_, metrics), grads = jax.value_and_grad(self.loss, has_aux=True)(policy.params, batch, mask, hp)
        clip_state, opt_state = policy.opt_state
        opt_state = set_learning_rate(opt_state, hp.learning_rate)
        updates, opt_state = self.tx.update(grads, (clip_state, opt_state), policy.params)
        return Trainable(params=optax.apply_updates(policy.params, updates), opt_state=opt_state), metrics, jnp.array(False)

    def train_epochs(self, state: A2CState, batch: A2CBatch, hp: A2CHyperparams) -> tuple[A2CState, dict[str, jax.Array]]:
        """A2C's whole update on one rollout: a single gradient step on all its samples (what
        :meth:`~sbx_fast.agents.ppo.core.PPOFunctions.train_on_rollout` calls after GAE; the key is not used).

        :param state: the state.
        :param batch: the flat rollout.
        :param hp: hyperparameters.
        :return: (state, metrics: the losses, and ``std`` = mean(exp(log_std)) after the step for Gaussian policies).
        """
        policy, metrics, _ = self.update(state.policy, batch, jnp.ones_like(batch.advantages), hp)
        log_std = self.log_std(policy.params)
        if log_std is not None:
            metrics["std"] = jnp.mean(jnp.exp(log_std))
        return state.replace(policy=policy), metrics
