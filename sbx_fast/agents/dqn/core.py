"""Deep Q-Network (Mnih et al. 2015, "Human-level control through deep reinforcement learning",
https://www.nature.com/articles/nature14236; https://arxiv.org/abs/1312.5602).

A Q-network Q(s, .) with one output per action and a target copy of it. One update, as Stable-Baselines3's
``DQN.train`` does it:

1. TD target: y = r + (1 - done) * discount * max_a Q_target(s', a) (discount: gamma, or gamma^k for a k-step return);
2. loss: the Huber loss (smooth L1, delta 1) between Q(s, a) at the stored actions and y, averaged over the batch;
3. gradient clipped to the global norm ``max_grad_norm`` (``torch.nn.utils.clip_grad_norm_``), one optimizer step.

The target network is not updated here: SB3 copies it every ``target_update_interval`` env steps, a clock the
update never sees, so the shell does it (:meth:`DQNFunctions.target_update`, see ``model.py``). Exploration is
not the algorithm's either: ``act`` is the greedy action with or without ``deterministic``, and the shell's
``predict`` is epsilon-greedy, as SB3's ``DQN.predict``.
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
from sbx_fast.nets.mlp import DiscreteQNetwork

__all__ = [
    "DQNConfig",
    "DQNFunctions",
    "DQNState",
    "clip_grad_norm",
    "greedy_actions",
    "huber_loss",
    "q_td_target",
    "select_q_values",
]


class DQNState(struct.PyTreeNode):
    """Everything DQN learns, as one pytree (saving it is serializing it).

    :param q_net: the Q-network's parameters and optimizer state.
    :param q_net_target: the target network's parameters.
    :param key: PRNG key (advanced by the drivers; the update itself draws nothing).
    :param n_updates: number of gradient steps taken.
    """

    q_net: Trainable
    q_net_target: Any
    key: jax.Array
    n_updates: jax.Array


# ---------------------------------------------------------------------------------------------
# The math (pure functions, unit-tested against NumPy)
# ---------------------------------------------------------------------------------------------


def q_td_target(rewards: jax.Array, dones: jax.Array, discounts: jax.Array, next_q_values: jax.Array) -> jax.Array:
    """The one-step (or n-step) Q-learning target r + (1 - done) * discount * max_a Q_target(s', a).

    ``dones`` is 1 only for terminations: a time-out keeps its bootstrap.

    :param rewards: shape (batch,) (the discounted sum of k rewards for a k-step return).
    :param dones: shape (batch,).
    :param discounts: gamma, or gamma^k for a k-step return, shape (batch,).
    :param next_q_values: the target network at the next observations, shape (batch, n_actions).
    :return: the target, shape (batch,).
    """
    return rewards + (1.0 - dones) * discounts * jnp.max(next_q_values, axis=-1)


def select_q_values(q_values: jax.Array, actions: jax.Array) -> jax.Array:
    """Q(s, a) at the given action indices (SB3's ``th.gather(q, 1, actions)``).

    :param q_values: shape (batch, n_actions).
    :param actions: integer indices in [0, n_actions), shape (batch,).
    :return: shape (batch,).
    """
    return jnp.take_along_axis(q_values, actions[:, None], axis=-1)[:, 0]


def huber_loss(predictions: jax.Array, targets: jax.Array) -> jax.Array:
    """The mean Huber loss with delta 1 (``torch.nn.functional.smooth_l1_loss``, beta 1): 0.5 x^2 where
    |x| < 1, |x| - 0.5 elsewhere, x = prediction - target.

    :param predictions: shape (batch,).
    :param targets: shape (batch,).
    :return: the scalar loss.
    """
    error = jnp.abs(predictions - targets)
    return jnp.mean(jnp.where(error < 1.0, 0.5 * error**2, error - 0.5))


def clip_grad_norm(grads: Any, max_norm: float) -> tuple[Any, jax.Array]:
    """Scale the gradients by min(1, max_norm / (norm + 1e-6)), norm the global L2 norm over every leaf, as
    ``torch.nn.utils.clip_grad_norm_`` does (its 1e-6 included; optax's ``clip_by_global_norm`` has none).

    :param grads: a pytree of gradients.
    :param max_norm: the largest global norm let through.
    :return: (the clipped gradients, the global norm before clipping).
    """
    norm = optax.global_norm(grads)
    scale = jnp.minimum(1.0, max_norm / (norm + 1e-6))
    return jax.tree_util.tree_map(lambda g: g * scale.astype(g.dtype), grads), norm


def greedy_actions(q_values: jax.Array) -> jax.Array:
    """The greedy action indices argmax_a Q(s, a) (the first maximum on a tie, as ``torch.argmax``).

    :param q_values: shape (batch, n_actions).
    :return: int32 indices, shape (batch,).
    """
    return jnp.argmax(q_values, axis=-1).astype(jnp.int32)


# ---------------------------------------------------------------------------------------------
# The algorithm as init / act / update
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DQNConfig:
    """Static hyperparameters closed over by the compiled functions.

    :param max_grad_norm: the global norm the gradients are clipped to.
    :param action_start: the Discrete space's ``start`` (its first action): network output i is action start + i.
    """

    max_grad_norm: float
    action_start: int = 0


@dataclass(frozen=True)
class DQNFunctions(ObservationFeatures):
    """DQN's init / act / update (an :class:`~sbx_fast.drivers.contract.OffPolicyCore`) and the target update.

    :param observation_space: the observation space (for preprocessing).
    :param normalize_images: divide image observations by 255.
    :param q_net: the Q-network module (its ``n_actions`` outputs).
    :param tx: the Q-network's optimizer (gradients arrive clipped).
    :param config: the static hyperparameters.
    """

    q_net: DiscreteQNetwork
    tx: optax.GradientTransformation
    config: DQNConfig

    @property
    def metrics(self) -> MetricSpec:
        """The loss, as SB3's DQN logs it ("train/loss"); every step updates the network (no policy steps)."""
        return MetricSpec({"loss": "train/loss"}, policy_flag=None)

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> DQNState:
        """Fresh parameters, optimizer state, and the target as a copy of the Q-network (SB3's ``load_state_dict``).

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the network.
        :param n_actions: the number of actions (must be the module's).
        :return: the state.
        """
        if n_actions != self.q_net.n_actions:
            raise ValueError(f"n_actions={n_actions} differs from the Q-network's {self.q_net.n_actions} outputs")
        key, init_key = jax.random.split(key)
        params = self.q_net.init(init_key, self.features(sample_obs))
        return DQNState(
            q_net=create_trainable(params, self.tx),
            q_net_target=jax.tree_util.tree_map(jnp.copy, params),  # own buffers: the state is donated
            key=key,
            n_updates=jnp.zeros((), jnp.int32),
        )

    def actor_variables(self, state: DQNState) -> Any:
        """The Q-network's parameters: all that acting needs."""
        return state.q_net.params

    def q_values(self, params: Any, obs: Any) -> jax.Array:
        """Q(s, .) for a batch of observations, shape (batch, n_actions)."""
        return self.q_net.apply(params, self.features(obs))

    def act(
        self, actor_variables: Any, obs: Any, key: jax.Array, deterministic: bool, exploration_mat: jax.Array | None = None
    ) -> jax.Array:
        """The greedy actions, deterministic or not (epsilon-greedy exploration is the shell's ``predict``).

        :param actor_variables: the Q-network's parameters.
        :param obs: a batch of observations.
        :param key: unused.
        :param deterministic: unused (the greedy action either way, as SB3's ``QNetwork._predict``).
        :param exploration_mat: unused (no gSDE).
        :return: actions of the Discrete space (index + ``start``), int32, shape (batch,).
        """
        return greedy_actions(self.q_values(actor_variables, obs)) + self.config.action_start

    def loss(self, params: Any, target_params: Any, batch: Transitions) -> jax.Array:
        """The Huber loss of Q(s, a) against the TD target of the target network (no gradient into the target).

        :param params: the Q-network's parameters.
        :param target_params: the target network's parameters.
        :param batch: a minibatch (actions as stored: shape (batch, 1), floats holding the actions).
        :return: the scalar loss.
        """
        next_q = self.q_values(target_params, batch.next_observations)
        target = jax.lax.stop_gradient(q_td_target(batch.rewards, batch.dones, batch.discounts, next_q))
        actions = batch.actions.reshape(-1).astype(jnp.int32) - self.config.action_start
        return huber_loss(select_q_values(self.q_values(params, batch.observations), actions), target)

    def update(
        self, state: DQNState, batch: Transitions, key: jax.Array, learning_rate: jax.Array, step: jax.Array
    ) -> tuple[DQNState, dict[str, jax.Array]]:
        """One gradient step: loss, clipped gradient, optimizer step (the target network is left as it is).

        :param state: the state.
        :param batch: a minibatch sampled from the replay buffer.
        :param key: unused (nothing is drawn).
        :param learning_rate: the learning rate (traced).
        :param step: unused (the target update counts env steps, in the shell).
        :return: (new state, {"loss": the loss before the step}).
        """
        loss, grads = jax.value_and_grad(self.loss)(state.q_net.params, state.q_net_target, batch)
        grads, _ = clip_grad_norm(grads, self.config.max_grad_norm)
        q_net = apply_gradients(state.q_net, grads, self.tx, learning_rate)
        return state.replace(q_net=q_net, n_updates=state.n_updates + 1), {"loss": loss}

    def target_update(self, state: DQNState, tau: jax.Array | float) -> DQNState:
        """Polyak update of the target network, target <- tau * Q + (1 - tau) * target (tau 1: a copy).

        :param state: the state.
        :param tau: the interpolation factor.
        :return: the state with the new target.
        """
        return state.replace(q_net_target=soft_update(state.q_net.params, state.q_net_target, tau))

    def sample_exploration_noise(self, actor_variables: Any, key: jax.Array, n_envs: int) -> jax.Array:
        """gSDE only: DQN has none."""
        raise NotImplementedError("DQN has no gSDE exploration matrices")
