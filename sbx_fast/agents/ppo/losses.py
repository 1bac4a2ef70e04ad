"""The PPO family's math as pure functions of arrays: advantages (GAE with SB3's time-out bootstrap), the clipped
surrogate and value losses, the diagnostics SB3 logs, and the optimizer (unit-tested against NumPy)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    episode_starts: jax.Array,
    last_values: jax.Array,
    last_dones: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """GAE(lambda) advantages and TD(lambda) returns, as SB3's ``RolloutBuffer.compute_returns_and_advantage``.

    delta_t = r_t + gamma * V_{t+1} * (1 - start_{t+1}) - V_t;  A_t = delta_t + gamma * lambda * (1 - start_{t+1}) * A_{t+1},
    where after the last step V and the episode end come from ``last_values`` and ``last_dones``. Truncated
    episodes are bootstrapped by the caller, in the rewards (:func:`bootstrap_timeouts`).

    :param rewards: shape (T, n_envs).
    :param values: V(s_t), shape (T, n_envs).
    :param episode_starts: 1 where s_t starts an episode, shape (T, n_envs).
    :param last_values: V of the observations after the last step, shape (n_envs,).
    :param last_dones: whether the last step ended an episode, shape (n_envs,).
    :param gamma: discount.
    :param gae_lambda: GAE lambda.
    :return: (advantages, returns), each (T, n_envs).
    """
    next_non_terminal = jnp.concatenate([1.0 - episode_starts[1:], (1.0 - last_dones)[None]], axis=0)
    next_values = jnp.concatenate([values[1:], last_values[None]], axis=0)
    deltas = rewards + gamma * next_values * next_non_terminal - values

    def backward(gae: jax.Array, step: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        delta, non_terminal = step
        gae = delta + gamma * gae_lambda * non_terminal * gae
        return gae, gae

    _, advantages = jax.lax.scan(backward, jnp.zeros_like(last_values), (deltas, next_non_terminal), reverse=True)
    return advantages, advantages + values


def bootstrap_timeouts(rewards: jax.Array, timeouts: jax.Array, timeout_values: jax.Array, gamma: float) -> jax.Array:
    """SB3's time-out handling: r_t += gamma * V(terminal observation) where the episode was truncated at t.

    :param rewards: shape (T, n_envs).
    :param timeouts: 1 where truncated, shape (T, n_envs).
    :param timeout_values: V at the terminal observations (anything where not truncated), shape (T, n_envs).
    :param gamma: discount.
    :return: the rewards.
    """
    return rewards + jnp.where(timeouts > 0, gamma * timeout_values, 0.0)


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of ``x`` over the entries where ``mask`` is 1 (the valid rows of a padded minibatch).

    :param x: values, shape (batch,).
    :param mask: 0/1 weights, shape (batch,).
    :return: scalar.
    """
    return jnp.sum(x * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def normalize_advantages(advantages: jax.Array, mask: jax.Array) -> jax.Array:
    """(A - mean) / (std + 1e-8) over the valid rows, with torch's unbiased std; unchanged for a single row
    (SB3 skips normalization when ``len(advantages) == 1``).

    :param advantages: shape (batch,).
    :param mask: 0/1 weights, shape (batch,).
    :return: shape (batch,).
    """
    n = jnp.sum(mask)
    mean = masked_mean(advantages, mask)
    var = jnp.sum(mask * (advantages - mean) ** 2) / jnp.maximum(n - 1.0, 1.0)
    normalized = (advantages - mean) / (jnp.sqrt(var) + 1e-8)
    return jnp.where(n > 1, normalized, advantages)


def clipped_surrogate_loss(
    ratio: jax.Array, advantages: jax.Array, clip_range: jax.Array, mask: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """PPO's policy loss -mean(min(A r, A clip(r, 1 - eps, 1 + eps))) and the fraction of clipped ratios.

    :param ratio: pi(a|s) / pi_old(a|s), shape (batch,).
    :param advantages: (normalized) advantages, shape (batch,).
    :param clip_range: epsilon.
    :param mask: 0/1 weights of the valid rows.
    :return: (loss, clip fraction).
    """
    loss_1 = advantages * ratio
    loss_2 = advantages * jnp.clip(ratio, 1.0 - clip_range, 1.0 + clip_range)
    loss = -masked_mean(jnp.minimum(loss_1, loss_2), mask)
    clip_fraction = masked_mean((jnp.abs(ratio - 1.0) > clip_range).astype(ratio.dtype), mask)
    return loss, clip_fraction


def value_loss_fn(
    values: jax.Array,
    old_values: jax.Array,
    returns: jax.Array,
    clip_range_vf: jax.Array | None,
    mask: jax.Array,
) -> jax.Array:
    """mean((R - V_pred)^2), with V_pred = V_old + clip(V - V_old, -eps_vf, eps_vf) when ``clip_range_vf`` is given.

    :param values: current values, shape (batch,).
    :param old_values: values at collection time.
    :param returns: TD(lambda) returns.
    :param clip_range_vf: value clipping range, or None for no clipping.
    :param mask: 0/1 weights of the valid rows.
    :return: scalar loss.
    """
    if clip_range_vf is not None:
        values = old_values + jnp.clip(values - old_values, -clip_range_vf, clip_range_vf)
    return masked_mean((returns - values) ** 2, mask)


def approx_kl(log_prob: jax.Array, old_log_prob: jax.Array, mask: jax.Array) -> jax.Array:
    """The k3 estimator of KL(old || new): mean((r - 1) - log r) (SB3's approx_kl_div).

    :param log_prob: current log-probabilities.
    :param old_log_prob: log-probabilities at collection time.
    :param mask: 0/1 weights of the valid rows.
    :return: scalar.
    """
    log_ratio = log_prob - old_log_prob
    return masked_mean(jnp.exp(log_ratio) - 1.0 - log_ratio, mask)


def explained_variance(y_pred: jax.Array, y_true: jax.Array) -> jax.Array:
    """1 - Var[y - y_pred] / Var[y] (NaN when Var[y] is 0), as SB3's ``explained_variance``.

    :param y_pred: predictions, shape (n,).
    :param y_true: targets, shape (n,).
    :return: scalar.
    """
    var_y = jnp.var(y_true)
    return jnp.where(var_y == 0, jnp.nan, 1.0 - jnp.var(y_true - y_pred) / jnp.where(var_y == 0, 1.0, var_y))


def swap_and_flatten(x: jax.Array) -> jax.Array:
    """(T, n_envs, ...) -> (n_envs * T, ...), env-major as SB3's rollout buffer."""
    return jnp.swapaxes(x, 0, 1).reshape((x.shape[0] * x.shape[1], *x.shape[2:]))


def make_ppo_optimizer(
    optimizer_class: Any, optimizer_kwargs: dict[str, Any], learning_rate: float, max_grad_norm: float
) -> optax.GradientTransformation:
    """Global-norm gradient clipping, then the optimizer (Adam, eps=1e-5 by default) with a traced learning rate.

    :param optimizer_class: optax factory or PyTorch optimizer class.
    :param optimizer_kwargs: its keyword arguments.
    :param learning_rate: initial learning rate.
    :param max_grad_norm: maximum global gradient norm.
    :return: the optimizer; its state is (clip state, inject_hyperparams state).
    """
    from sbx_fast.nets.policies import make_optimizer

    return optax.chain(
        optax.clip_by_global_norm(max_grad_norm), make_optimizer(optimizer_class, optimizer_kwargs, learning_rate)
    )
