"""The pieces every algorithm state is built from, and the observation features every algorithm's functions read."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import optax
from flax import struct

from sbx_fast.common.preprocessing import preprocess_obs, zero_observations
from sbx_fast.nets.policies import set_learning_rate


class Trainable(struct.PyTreeNode):
    """Parameters with their optimizer state."""

    params: Any
    opt_state: Any


def create_trainable(params: Any, tx: optax.GradientTransformation) -> Trainable:
    """Pair ``params`` with a fresh optimizer state.

    :param params: the parameters.
    :param tx: the optimizer.
    :return: the trainable.
    """
    return Trainable(params=params, opt_state=tx.init(params))


def apply_gradients(trainable: Trainable, grads: Any, tx: optax.GradientTransformation, learning_rate: jax.Array) -> Trainable:
    """One optimizer step at ``learning_rate`` (a traced scalar: schedules never recompile).

    :param trainable: parameters and optimizer state.
    :param grads: gradients, same structure as the parameters.
    :param tx: the optimizer (built with :func:`sbx_fast.nets.policies.make_optimizer`).
    :param learning_rate: the learning rate for this step.
    :return: the updated trainable.
    """
    opt_state = set_learning_rate(trainable.opt_state, learning_rate)
    updates, opt_state = tx.update(grads, opt_state, trainable.params)
    return Trainable(params=optax.apply_updates(trainable.params, updates), opt_state=opt_state)


def soft_update(params: Any, target_params: Any, tau: float) -> Any:
    """Polyak averaging: target <- tau * params + (1 - tau) * target.

    :param params: online parameters.
    :param target_params: target parameters.
    :param tau: interpolation factor in [0, 1] (1 copies).
    :return: the new target parameters.
    """
    return jax.tree_util.tree_map(lambda p, t: tau * p + (1.0 - tau) * t, params, target_params)


@dataclass(frozen=True)
class ObservationFeatures:
    """The first fields of every algorithm's functions: how its networks read observations.

    :param observation_space: the env's observation space.
    :param normalize_images: whether image observations are scaled to [0, 1].
    """

    observation_space: gym.Space
    normalize_images: bool

    def features(self, obs: Any) -> jax.Array:
        """Observations as the networks read them: float32, one-hot for discrete spaces, images scaled (with
        ``normalize_images``), flattened, Dict entries concatenated.

        :param obs: a batch of observations.
        :return: shape (batch, n_features).
        """
        return preprocess_obs(obs, self.observation_space, self.normalize_images)

    def sample_observation(self) -> Any:
        """A batch of one zero observation as the replay buffer stores it (what the model's ``init`` is shaped
        with), made with jax.numpy so that a compiled program can re-initialise networks (``param_resets``).

        :return: an array of shape (1, *obs_shape), or a dict of them for Dict spaces.
        """
        return zero_observations(self.observation_space, jnp.zeros)

    def init_actor_critic(self, key: jax.Array, sample_obs: Any, n_actions: int) -> tuple[jax.Array, Any, Any]:
        """An actor's and a critic's initial flax variables (the subclass's fields ``actor`` and
        ``critic(features, actions)``), drawn from one split of ``key`` into the key kept, the actor's and the
        critic's: the order fixes the parameters a seed gives.

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the networks.
        :param n_actions: action dimension.
        :return: (the key to keep in the state, actor variables, critic variables).
        """
        key, actor_key, critic_key = jax.random.split(key, 3)
        features = self.features(sample_obs)
        actor_variables = self.actor.init(actor_key, features)  # type: ignore[attr-defined]
        critic_variables = self.critic.init(critic_key, features, jnp.zeros((features.shape[0], n_actions)))  # type: ignore[attr-defined]
        return key, actor_variables, critic_variables
