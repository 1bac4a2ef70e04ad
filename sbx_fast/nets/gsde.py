"""Generalized State-Dependent Exploration (gSDE) as pure functions.

Paper: Raffin, Kober and Stulp, "Smooth Exploration for Robotic Reinforcement Learning" (CoRL 2021),
https://arxiv.org/abs/2005.05719. The contract is Stable-Baselines3's ``StateDependentNoiseDistribution``;
the code is ours, and every piece of hidden state there is an explicit argument here.

An exploration matrix ``theta_eps`` of shape (latent_sde_dim, action_dim) is drawn with entries
``theta_eps[i, j] ~ N(0, sigma[i, j]^2)``, ``sigma = get_std(log_std)``, and held for several steps. The noise
of an action is linear in the policy's last-layer features z(s) (``latent_sde``)::

    eps(s) = z(s) @ theta_eps                      (one matrix, or one per env: a batched matmul)
    u      = mean(s) + eps(s)                      (the Gaussian action)
    a      = tanh(u)  if squash_output else u

Over the draw of the matrix, u is Gaussian with per-dimension std
``sigma_hat_j(s) = sqrt(sum_i (z_i(s) sigma_ij)^2 + epsilon)`` (SB3 adds epsilon inside the root), which gives the
log-probability in closed form (:func:`log_prob`); under tanh squashing it follows by the change of variables,
``log pi(a) = log N(u; mean, sigma_hat) - sum_j log(1 - tanh(u_j)^2 + epsilon)``, and the entropy has no closed form:
estimate it as ``-mean(log_prob)`` (:func:`entropy_estimate`), as SB3's SAC does.

Typical use::

    log_std = init_log_std(latent_dim, action_dim, log_std_init=-3.0)           # a trainable parameter
    mats = sample_exploration_matrices(key, log_std, action_dim, n_envs)          # at a resample point
    noise = get_noise(latent, mats)                                               # each step, per env
    actions = jnp.tanh(mean + noise)                                              # SAC; PPO: mean + noise
    # training (one matrix per gradient step, shared by the batch, differentiable in log_std):
    actions, logp = sample(key, mean, latent, log_std, squash_output=True)

Shapes: ``latent_sde`` is (batch, latent_sde_dim); ``mean``, ``sigma_hat`` and actions are (batch, action_dim);
``log_std`` is (latent_sde_dim, action_dim) with ``full_std=True`` or (latent_sde_dim, 1) with ``full_std=False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

GSDE_EPSILON = 1e-6
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass(frozen=True)
class GSDEConfig:
    """The static options of gSDE, as SB3's ``StateDependentNoiseDistribution`` takes them.

    :param full_std: one std parameter per (feature, action) pair, shape (latent_sde_dim, action_dim); False: one
        per feature, shape (latent_sde_dim, 1), shared by the actions.
    :param use_expln: map log_std to a std through expln (exp below 0, log1p(x) + 1 above) instead of exp: keeps the
        std above zero without letting it grow fast.
    :param learn_features: let gradients from the noise and from sigma_hat flow into the features ``latent_sde``
        (False detaches them, as SB3 does by default; SB3's SAC family sets it True).
    :param squash_output: squash the Gaussian action with tanh (SAC family) or not (PPO).
    :param epsilon: added to the variance inside the square root, to expln's argument and to the tanh correction.
    """

    full_std: bool = True
    use_expln: bool = False
    learn_features: bool = False
    squash_output: bool = False
    epsilon: float = GSDE_EPSILON


def init_log_std(latent_sde_dim: int, action_dim: int, log_std_init: float = -2.0, full_std: bool = True) -> jax.Array:
    """The initial value of the log_std parameter (SB3's ``proba_distribution_net``).

    :param latent_sde_dim: size of the features ``latent_sde`` (the last hidden layer of the policy).
    :param action_dim: number of action dimensions.
    :param log_std_init: the value of every entry (SB3: -2 for the distribution, -3 in the SAC family, 0 in PPO).
    :param full_std: shape (latent_sde_dim, action_dim) if True, else (latent_sde_dim, 1).
    :return: the parameter, float32.
    """
    shape = (latent_sde_dim, action_dim) if full_std else (latent_sde_dim, 1)
    return jnp.full(shape, log_std_init, jnp.float32)


def get_std(
    log_std: jax.Array,
    action_dim: int,
    full_std: bool = True,
    use_expln: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> jax.Array:
    """The std of the exploration matrix's entries, sigma, shape (latent_sde_dim, action_dim).

    exp(log_std), or with ``use_expln``: exp(log_std) where log_std <= 0 and log1p(log_std + epsilon) + 1 above
    (continuous at 0, grows like a log). Differentiable in log_std (no NaN gradients from the unused branch).

    :param log_std: the parameter, shape (latent_sde_dim, action_dim) if ``full_std`` else (latent_sde_dim, 1).
    :param action_dim: number of action dimensions (the width a (latent_sde_dim, 1) parameter is broadcast to).
    :param full_std: whether ``log_std`` has one entry per (feature, action) pair.
    :param use_expln: use expln instead of exp.
    :param epsilon: keeps expln's log1p argument positive.
    :return: sigma, shape (latent_sde_dim, action_dim).
    """
    if full_std and log_std.shape[-1] != action_dim:
        raise ValueError(f"full_std=True needs log_std of shape (latent_sde_dim, {action_dim}), got {log_std.shape}")
    if not full_std and log_std.shape[-1] != 1:
        raise ValueError(f"full_std=False needs log_std of shape (latent_sde_dim, 1), got {log_std.shape}")
    if use_expln:
        below = jnp.exp(jnp.minimum(log_std, 0.0))
        above = jnp.log1p(jnp.maximum(log_std, 0.0) + epsilon) + 1.0
        std = jnp.where(log_std <= 0.0, below, above)
    else:
        std = jnp.exp(log_std)
    return jnp.broadcast_to(std, (*log_std.shape[:-1], action_dim))


def sample_exploration_matrix(
    key: jax.Array,
    log_std: jax.Array,
    action_dim: int,
    batch_shape: tuple[int, ...] = (),
    full_std: bool = True,
    use_expln: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> jax.Array:
    """Draw exploration matrices theta_eps ~ N(0, sigma^2) entrywise (reparameterised: sigma * N(0, 1), so
    differentiable in log_std). The same key gives the same matrices.

    :param key: PRNG key.
    :param log_std: the parameter (see :func:`get_std`).
    :param action_dim: number of action dimensions.
    :param batch_shape: leading shape, () for one matrix, (n_envs,) for one per env.
    :param full_std: see :func:`get_std`.
    :param use_expln: see :func:`get_std`.
    :param epsilon: see :func:`get_std`.
    :return: shape (*batch_shape, latent_sde_dim, action_dim).
    """
    std = get_std(log_std, action_dim, full_std, use_expln, epsilon)
    return std * jax.random.normal(key, (*batch_shape, *std.shape), std.dtype)


def sample_exploration_matrices(
    key: jax.Array,
    log_std: jax.Array,
    action_dim: int,
    n_envs: int,
    full_std: bool = True,
    use_expln: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> jax.Array:
    """One independent exploration matrix per env (SB3's ``exploration_matrices``).

    :param key: PRNG key.
    :param log_std: the parameter (see :func:`get_std`).
    :param action_dim: number of action dimensions.
    :param n_envs: number of envs (matrices).
    :param full_std: see :func:`get_std`.
    :param use_expln: see :func:`get_std`.
    :param epsilon: see :func:`get_std`.
    :return: shape (n_envs, latent_sde_dim, action_dim).
    """
    return sample_exploration_matrix(key, log_std, action_dim, (n_envs,), full_std, use_expln, epsilon)


def get_noise(latent_sde: jax.Array, exploration_mat: jax.Array, learn_features: bool = False) -> jax.Array:
    """The state-dependent noise eps(s) = z(s) @ theta_eps.

    :param latent_sde: features z(s), shape (batch, latent_sde_dim).
    :param exploration_mat: one matrix (latent_sde_dim, action_dim) shared by the batch, or one per row,
        (batch, latent_sde_dim, action_dim) (per-env matrices: a batched matmul).
    :param learn_features: let the gradient flow into ``latent_sde`` (False: it is detached).
    :return: the noise, shape (batch, action_dim).
    """
    if not learn_features:
        latent_sde = jax.lax.stop_gradient(latent_sde)
    if exploration_mat.ndim == 2:
        return latent_sde @ exploration_mat
    if exploration_mat.shape[0] != latent_sde.shape[0]:
        raise ValueError(
            f"{exploration_mat.shape[0]} exploration matrices for a batch of {latent_sde.shape[0]} features: "
            "pass one matrix per row, or a single (latent_sde_dim, action_dim) matrix"
        )
    return jnp.einsum("bi,bij->bj", latent_sde, exploration_mat)


def action_std(
    latent_sde: jax.Array,
    log_std: jax.Array,
    action_dim: int | None = None,
    full_std: bool = True,
    use_expln: bool = False,
    learn_features: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> jax.Array:
    """sigma_hat_j(s) = sqrt(sum_i (z_i(s) sigma_ij)^2 + epsilon): the std of the Gaussian action over the matrix draw.

    :param latent_sde: features z(s), shape (batch, latent_sde_dim).
    :param log_std: the parameter (see :func:`get_std`).
    :param action_dim: number of action dimensions (None: log_std's last dimension, which needs ``full_std``).
    :param full_std: see :func:`get_std`.
    :param use_expln: see :func:`get_std`.
    :param learn_features: let the gradient flow into ``latent_sde`` (False: it is detached).
    :param epsilon: added to the variance.
    :return: sigma_hat, shape (batch, action_dim).
    """
    if action_dim is None:
        action_dim = log_std.shape[-1]
    if not learn_features:
        latent_sde = jax.lax.stop_gradient(latent_sde)
    std = get_std(log_std, action_dim, full_std, use_expln, epsilon)
    return jnp.sqrt(jnp.square(latent_sde) @ jnp.square(std) + epsilon)


def _gaussian_log_prob(x: jax.Array, mean: jax.Array, std: jax.Array) -> jax.Array:
    z = (x - mean) / std
    return jnp.sum(-0.5 * z * z - jnp.log(std) - _HALF_LOG_2PI, axis=-1)


def _tanh_log_det(gaussian_actions: jax.Array, epsilon: float) -> jax.Array:
    return jnp.sum(jnp.log(1.0 - jnp.tanh(gaussian_actions) ** 2 + epsilon), axis=-1)


def log_prob_gaussian_actions(
    gaussian_actions: jax.Array,
    mean: jax.Array,
    sigma_hat: jax.Array,
    squash_output: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> jax.Array:
    """Log-probability of actions given before squashing (u, not tanh(u)): no inverse tanh, so exact for any u.

    :param gaussian_actions: u = mean + noise, shape (batch, action_dim).
    :param mean: the mean, shape (batch, action_dim).
    :param sigma_hat: from :func:`action_std`, shape (batch, action_dim).
    :param squash_output: subtract the tanh correction sum_j log(1 - tanh(u_j)^2 + epsilon) (the density of tanh(u)).
    :param epsilon: inside the tanh correction (SB3's 1e-6).
    :return: log-probabilities, shape (batch,).
    """
    log_p = _gaussian_log_prob(gaussian_actions, mean, sigma_hat)
    if squash_output:
        log_p = log_p - _tanh_log_det(gaussian_actions, epsilon)
    return log_p


def log_prob(
    actions: jax.Array,
    mean: jax.Array,
    sigma_hat: jax.Array,
    squash_output: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> jax.Array:
    """Log-probability of given actions (SB3's ``log_prob``): with squashing, u = atanh(a), the actions clipped to
    [-1 + eps, 1 - eps] (eps the dtype's machine epsilon) first, as SB3's ``TanhBijector.inverse`` does.

    :param actions: actions, shape (batch, action_dim) (in (-1, 1) with ``squash_output``).
    :param mean: the mean of the Gaussian action (before squashing), shape (batch, action_dim).
    :param sigma_hat: from :func:`action_std`, shape (batch, action_dim).
    :param squash_output: whether the actions are tanh-squashed.
    :param epsilon: inside the tanh correction.
    :return: log-probabilities, shape (batch,).
    """
    if squash_output:
        eps = jnp.finfo(actions.dtype).eps
        actions = jnp.arctanh(jnp.clip(actions, -1.0 + eps, 1.0 - eps))
    return log_prob_gaussian_actions(actions, mean, sigma_hat, squash_output, epsilon)


def entropy(sigma_hat: jax.Array) -> jax.Array:
    """Entropy of the unsquashed Gaussian action, sum_j (0.5 + 0.5 log(2 pi) + log sigma_hat_j) (PPO's entropy).

    Under tanh squashing there is no closed form (SB3 returns None): use :func:`entropy_estimate`.

    :param sigma_hat: from :func:`action_std`, shape (batch, action_dim).
    :return: entropies, shape (batch,).
    """
    return jnp.sum(0.5 + _HALF_LOG_2PI + jnp.log(sigma_hat), axis=-1)


def entropy_estimate(log_prob_of_samples: jax.Array) -> jax.Array:
    """The entropy estimated from sampled actions' log-probabilities, -mean(log pi) (for squashed actions).

    :param log_prob_of_samples: log-probabilities of actions sampled from the distribution, shape (batch,).
    :return: a scalar.
    """
    return -jnp.mean(log_prob_of_samples)


def sample(
    key: jax.Array | None,
    mean: jax.Array,
    latent_sde: jax.Array,
    log_std: jax.Array,
    exploration_mat: jax.Array | None = None,
    full_std: bool = True,
    use_expln: bool = False,
    learn_features: bool = False,
    squash_output: bool = False,
    epsilon: float = GSDE_EPSILON,
) -> tuple[jax.Array, jax.Array]:
    """Sample actions with their log-probabilities (SB3's ``log_prob_from_params``), differentiable in ``mean``,
    ``log_std`` (through the matrix and sigma_hat) and, with ``learn_features``, ``latent_sde``.

    :param key: PRNG key of a fresh matrix, shared by the whole batch (SB3's ``reset_noise()`` before each gradient
        step); ignored when ``exploration_mat`` is given.
    :param mean: mean of the Gaussian action, shape (batch, action_dim).
    :param latent_sde: features z(s), shape (batch, latent_sde_dim).
    :param log_std: the parameter (see :func:`get_std`).
    :param exploration_mat: a matrix drawn before (one, or one per row); None: draw one from ``key``.
    :param full_std: see :func:`get_std`.
    :param use_expln: see :func:`get_std`.
    :param learn_features: let the gradient flow into ``latent_sde``.
    :param squash_output: return tanh(u) and the log-probability of the squashed action.
    :param epsilon: added to the variance and inside the tanh correction.
    :return: (actions, shape (batch, action_dim); log-probabilities, shape (batch,)).
    """
    action_dim = mean.shape[-1]
    if exploration_mat is None:
        if key is None:
            raise ValueError("sample needs a key or an exploration matrix")
        exploration_mat = sample_exploration_matrix(key, log_std, action_dim, (), full_std, use_expln, epsilon)
    gaussian_actions = mean + get_noise(latent_sde, exploration_mat, learn_features)
    sigma_hat = action_std(latent_sde, log_std, action_dim, full_std, use_expln, learn_features, epsilon)
    log_p = log_prob_gaussian_actions(gaussian_actions, mean, sigma_hat, squash_output, epsilon)
    actions = jnp.tanh(gaussian_actions) if squash_output else gaussian_actions
    return actions, log_p


def mode(mean: jax.Array, squash_output: bool = False) -> jax.Array:
    """The deterministic action: the mean (tanh(mean) with squashing).

    :param mean: mean of the Gaussian action, shape (batch, action_dim).
    :param squash_output: whether actions are tanh-squashed.
    :return: actions, shape (batch, action_dim).
    """
    return jnp.tanh(mean) if squash_output else mean
