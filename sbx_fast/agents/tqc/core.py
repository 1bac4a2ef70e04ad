"""Truncated Quantile Critics (Kuznetsov et al. 2020, "Controlling Overestimation Bias with Truncated
Mixture of Continuous Distributional Quantile Critics", https://arxiv.org/abs/2005.04269).

SAC with distributional critics: each of the ``n_critics`` networks outputs ``n_quantiles`` quantiles of the
return. The target pools the target critics' quantiles at the next state and drops the
``top_quantiles_to_drop_per_net * n_critics`` largest (the truncation that controls overestimation); each
critic regresses all its quantiles onto all the kept target atoms with the quantile Huber loss; the actor
maximizes the mean over all quantiles of all critics. Everything else (order of the update, entropy
temperature, target networks) is SAC's, as in sb3-contrib's ``TQC.train``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from sbx_fast.agents.sac.core import SACFunctions
from sbx_fast.common.buffers import Transitions

# ---------------------------------------------------------------------------------------------
# The math
# ---------------------------------------------------------------------------------------------


def truncated_quantile_target(
    rewards: jax.Array,
    dones: jax.Array,
    discounts: jax.Array,
    next_quantiles: jax.Array,
    next_log_prob: jax.Array,
    ent_coef: jax.Array,
    n_target_quantiles: int,
) -> tuple[jax.Array, jax.Array]:
    """The pooled target atoms r + (1 - done) * discount * (z - alpha * log pi(a'|s')) over all target critics'
    quantiles z at (s', a'), and which of them survive the truncation: the ``n_target_quantiles`` smallest z.

    sb3-contrib sorts the pooled atoms and keeps the first ``n_target_quantiles``. The loss is a mean over the
    kept atoms, so their order does not matter: here a mask marks them instead, found with ``top_k`` of the few
    largest (an XLA sort of all the pooled atoms costs far more). Exactly ``n_target_quantiles`` atoms per
    sample are kept; among tied values which copy is dropped does not change the loss.

    :param rewards: shape (batch,).
    :param dones: 1 for terminations only, shape (batch,).
    :param discounts: gamma (or gamma^k for n-step returns), shape (batch,).
    :param next_quantiles: target critics' quantiles, shape (n_critics, batch, n_quantiles).
    :param next_log_prob: log pi of the next actions, shape (batch,).
    :param ent_coef: alpha.
    :param n_target_quantiles: how many of the n_critics * n_quantiles pooled atoms are kept (static).
    :return: (atoms, shape (batch, n_critics * n_quantiles); keep, 1.0 for the kept atoms and 0.0 for the dropped).
    """
    n_critics, batch, n_quantiles = next_quantiles.shape
    pooled = jnp.transpose(next_quantiles, (1, 0, 2)).reshape(batch, n_critics * n_quantiles)
    n_drop = n_critics * n_quantiles - n_target_quantiles
    if n_drop > 0:
        _, dropped = jax.lax.top_k(pooled, n_drop)
        keep = 1.0 - jnp.sum(jax.nn.one_hot(dropped, pooled.shape[-1], dtype=pooled.dtype), axis=1)
    else:
        keep = jnp.ones_like(pooled)
    atoms = rewards[:, None] + ((1.0 - dones) * discounts)[:, None] * (pooled - ent_coef * next_log_prob[:, None])
    return atoms, keep


def _quantile_huber_sums(
    quantiles: jax.Array, target: jax.Array, keep: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The loss and its slopes, summed over the pairs in one pass over every (critic, sample, quantile, atom).

    With delta = target - quantile and weight = |tau - 1[delta < 0]| (0 for dropped atoms):
    the loss sum(weight * huber(delta)) / count, and the derivative of the summed loss by each quantile,
    -sum over atoms of weight * clip(delta, -1, 1) (d huber / d delta = clip(delta, -1, 1); the weight's indicator
    has no gradient, as sb3-contrib detaches it), and by each target atom (the same sum over critics and quantiles,
    with the opposite sign).

    :return: (loss, d sum / d quantiles, d sum / d target, count: the number of pairs averaged over).
    """
    n_critics, _, n_quantiles = quantiles.shape
    tau = (jnp.arange(n_quantiles, dtype=quantiles.dtype) + 0.5) / n_quantiles
    # The atoms lead (n_target, n_critics, batch, n_quantiles), so that the sums over them run over the major
    # axis: contiguous, vectorized rows of n_critics * batch * n_quantiles (a sum over a minor axis of ~50 is not).
    delta = target.T[:, None, :, None] - quantiles[None]
    weight = jnp.where(delta < 0, 1.0 - tau, tau) * keep.T[:, None, :, None]
    abs_delta = jnp.abs(delta)
    huber = jnp.where(abs_delta > 1.0, abs_delta - 0.5, 0.5 * delta * delta)
    slope = weight * jnp.clip(delta, -1.0, 1.0)
    count = n_critics * n_quantiles * jnp.sum(keep)
    # Both sums over the atoms in one variadic reduce: one loop over the pairs with the elementwise math fused
    # into it. (Two jnp.sum calls go to XLA:CPU's library reductions, which take materialized inputs: three
    # (n_target, n_critics, batch, n_quantiles) arrays written and read back each step.) The target's sum is
    # dropped unused in training.
    loss_terms, slope_sum = jax.lax.reduce(
        (weight * huber, slope), (jnp.zeros((), delta.dtype),) * 2, lambda a, b: (a[0] + b[0], a[1] + b[1]), (0,)
    )
    return jnp.sum(loss_terms) / count, -slope_sum, jnp.sum(slope, axis=(1, 3)).T, count


@jax.custom_vjp
def _quantile_huber(quantiles: jax.Array, target: jax.Array, keep: jax.Array) -> jax.Array:
    return _quantile_huber_sums(quantiles, target, keep)[0]


def _quantile_huber_fwd(quantiles: jax.Array, target: jax.Array, keep: jax.Array) -> tuple[jax.Array, tuple]:
    # The slopes come out of the forward pass's own loop over the pairs: XLA's autodiff of the forward would
    # materialize the pairwise intermediates, and a backward pass that recomputes delta and weight is a second loop.
    loss, d_quantiles, d_target, count = _quantile_huber_sums(quantiles, target, keep)
    return loss, (d_quantiles / count, d_target / count, keep)


def _quantile_huber_bwd(residuals: tuple, g: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    d_quantiles, d_target, keep = residuals
    return d_quantiles * g, d_target * g, jnp.zeros_like(keep)


_quantile_huber.defvjp(_quantile_huber_fwd, _quantile_huber_bwd)


def quantile_huber_loss(quantiles: jax.Array, target: jax.Array, keep: jax.Array | None = None) -> jax.Array:
    """The quantile regression loss with a Huber kappa of 1, averaged (not summed) over the quantiles, as
    sb3-contrib's ``quantile_huber_loss(..., sum_over_quantiles=False)``:

    mean over (critic i, sample b, quantile j, kept target atom k) of
    |tau_j - 1[delta < 0]| * huber(delta), with delta = target_bk - quantile_ibj and tau_j = (j + 0.5) / n_quantiles.

    :param quantiles: the critics' quantiles at (s, a), shape (n_critics, batch, n_quantiles).
    :param target: target atoms, shape (batch, n_target).
    :param keep: 1.0 for the atoms that count, 0.0 for truncated ones, shape (batch, n_target); None: all count.
    :return: the scalar loss.
    """
    return _quantile_huber(quantiles, target, jnp.ones_like(target) if keep is None else keep)


def tqc_actor_loss(log_prob: jax.Array, quantiles: jax.Array, ent_coef: jax.Array) -> jax.Array:
    """mean(alpha * log pi(a|s) - mean over critics and quantiles of Z(s, a)).

    :param log_prob: shape (batch,).
    :param quantiles: the critics' quantiles at (s, a ~ pi), shape (n_critics, batch, n_quantiles).
    :param ent_coef: alpha.
    :return: the scalar loss.
    """
    return jnp.mean(ent_coef * log_prob - jnp.mean(quantiles, axis=(0, 2)))


@dataclass(frozen=True)
class TQCFunctions(SACFunctions):
    """SAC's functions with quantile critics (``critic`` outputs (n_critics, batch, n_quantiles)).

    :param n_target_quantiles: number of pooled target atoms kept after truncation.
    """

    n_target_quantiles: int = 46

    def td_target(self, batch: Transitions, next_q: jax.Array, next_log_prob: jax.Array, ent_coef: jax.Array) -> Any:
        """The pooled quantile target atoms and the mask of those kept by the truncation."""
        return truncated_quantile_target(
            batch.rewards, batch.dones, batch.discounts, next_q, next_log_prob, ent_coef, self.n_target_quantiles
        )

    def critic_loss(self, q_values: jax.Array, target: Any) -> jax.Array:
        """Quantile Huber loss of every critic's quantiles against the kept target atoms."""
        atoms, keep = target
        return quantile_huber_loss(q_values, atoms, keep)

    def actor_loss(self, log_prob: jax.Array, q_values: jax.Array, ent_coef: jax.Array) -> jax.Array:
        """alpha * log pi minus the mean of all quantiles of all critics."""
        return tqc_actor_loss(log_prob, q_values, ent_coef)
