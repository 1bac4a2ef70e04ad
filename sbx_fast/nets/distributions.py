"""Action distributions as pure functions.

The SAC family acts through a tanh-squashed diagonal Gaussian: u ~ N(mean, std^2), a = tanh(u).
By the change of variables, log pi(a) = sum_j [log N(u_j; mean_j, std_j) - log(1 - tanh(u_j)^2)];
as in Stable-Baselines3 a small epsilon (1e-6) is added inside the last log for numerical safety.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0
TANH_EPS = 1e-6
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def gaussian_log_prob(x: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log-density of a diagonal Gaussian, summed over the last axis.

    :param x: points, shape (..., d).
    :param mean: means, broadcastable to x.
    :param log_std: log standard deviations, broadcastable to x.
    :return: log-densities, shape (...).
    """
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - _HALF_LOG_2PI, axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of a diagonal Gaussian, summed over the last axis.

    :param log_std: log standard deviations, shape (..., d).
    :return: entropies, shape (...).
    """
    return jnp.sum(0.5 + _HALF_LOG_2PI + log_std, axis=-1)


def tanh_log_det_jacobian(pre_tanh: jax.Array) -> jax.Array:
    """sum_j log(1 - tanh(u_j)^2 + eps): the log-determinant of the tanh squashing (with SB3's epsilon).

    :param pre_tanh: the Gaussian sample u before squashing, shape (..., d).
    :return: shape (...).
    """
    return jnp.sum(jnp.log(1.0 - jnp.tanh(pre_tanh) ** 2 + TANH_EPS), axis=-1)


def squashed_gaussian_sample(key: jax.Array, mean: jax.Array, log_std: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Sample a = tanh(mean + std * noise) and return it with its log-probability (reparameterised,
    differentiable in mean and log_std).

    :param key: PRNG key.
    :param mean: Gaussian means, shape (batch, d).
    :param log_std: Gaussian log standard deviations, shape (batch, d).
    :return: (actions in (-1, 1), log-probabilities of shape (batch,)).
    """
    noise = jax.random.normal(key, mean.shape, mean.dtype)
    pre_tanh = mean + jnp.exp(log_std) * noise
    log_prob = gaussian_log_prob(pre_tanh, mean, log_std) - tanh_log_det_jacobian(pre_tanh)
    return jnp.tanh(pre_tanh), log_prob


def squashed_gaussian_log_prob(actions: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log-probability of given squashed actions (inverts tanh; actions are clipped just inside (-1, 1)).

    :param actions: actions in [-1, 1], shape (batch, d).
    :param mean: Gaussian means.
    :param log_std: Gaussian log standard deviations.
    :return: log-probabilities, shape (batch,).
    """
    eps = jnp.finfo(actions.dtype).eps
    pre_tanh = jnp.arctanh(jnp.clip(actions, -1.0 + eps, 1.0 - eps))
    return gaussian_log_prob(pre_tanh, mean, log_std) - tanh_log_det_jacobian(pre_tanh)
