"""Batch Renormalization (Ioffe 2017, https://arxiv.org/abs/1702.03275) and CrossQ's networks built with it.

Follows sb3-contrib's ``BatchRenorm`` (``sb3_contrib/common/torch_layers.py``) to the formula, so that CrossQ
here computes what CrossQ there does:

- training mode, batch statistics: mean and **unbiased** variance over the batch (``torch.Tensor.var``);
- during warm-up (the first ``warmup_steps + 1`` training forwards: the regime switches once the
  layer's step counter, read before it is incremented, exceeds ``warmup_steps``) it normalizes with the batch
  statistics, as BatchNorm does;
- afterwards it renormalizes: r = clip(sigma_B / sigma_run, 1/r_max, r_max), d = clip((mu_B - mu_run) / sigma_run,
  -d_max, d_max) (both without gradient; sigma = sqrt(var + eps)), and normalizes with
  mean mu_B - d * sqrt(var_B) / r and variance var_B / r^2, which equals ((x - mu_B) / sigma_B) * r + d;
- every training forward moves the running statistics towards the batch's:
  running += (1 - momentum) * (batch - running), and counts one step;
- evaluation mode normalizes with the running statistics and changes nothing.

``momentum`` is the decay of the running averages as in flax's ``BatchNorm`` (0.99); sb3-contrib and PyTorch
call 1 - momentum their momentum (0.01). The running statistics (``mean``, ``var``, ``steps``) live in flax's
"batch_stats" collection, which CrossQ keeps in its state beside the parameters (and so in saved models).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import flax.linen as nn
import jax
import jax.numpy as jnp

from sbx_fast.nets.mlp import Activation, Linear, critic_ensemble
from sbx_fast.nets.policies import SquashedGaussianFields

# The smallest variance whose square root is differentiated: a feature constant over the batch (a dead
# ReLU unit) has variance 0, where d sqrt / d var is infinite.
_SQRT_FLOOR = 1e-30


def _renorm_terms(
    x: jax.Array,
    running_mean: jax.Array,
    running_var: jax.Array,
    warmed_up: jax.Array,
    epsilon: float,
    r_max: float,
    d_max: float,
) -> tuple[jax.Array, ...]:
    """Batch mean and unbiased variance, the corrections r and d, and the mean and variance to normalize with."""
    n = x.shape[0]
    batch_mean = jnp.mean(x, axis=0)
    batch_var = jnp.sum((x - batch_mean) ** 2, axis=0) / max(n - 1, 1)  # unbiased, as torch's var()
    running_std = jnp.sqrt(running_var + epsilon)
    r = jax.lax.stop_gradient(jnp.sqrt(batch_var + epsilon) / running_std)
    r = jnp.clip(r, 1.0 / r_max, r_max)
    d = jax.lax.stop_gradient((batch_mean - running_mean) / running_std)
    d = jnp.clip(d, -d_max, d_max)
    renorm_mean = batch_mean - d * jnp.sqrt(jnp.maximum(batch_var, _SQRT_FLOOR)) / r
    renorm_var = batch_var / r**2
    mean = jnp.where(warmed_up, renorm_mean, batch_mean)
    var = jnp.where(warmed_up, renorm_var, batch_var)
    return batch_mean, batch_var, r, d, mean, var


def batch_renorm_statistics(
    x: jax.Array,
    running_mean: jax.Array,
    running_var: jax.Array,
    steps: jax.Array,
    momentum: float,
    epsilon: float,
    warmup_steps: int,
    r_max: float = 3.0,
    d_max: float = 5.0,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The training-mode statistics of Batch Renormalization and the updated running averages (pure).

    :param x: inputs, shape (batch, features).
    :param running_mean: running mean, shape (features,).
    :param running_var: running variance, shape (features,).
    :param steps: training forwards done so far (int scalar, traced).
    :param momentum: decay of the running averages (0.99).
    :param epsilon: added to variances before square roots.
    :param warmup_steps: forwards that use the plain batch statistics (the regime switches once steps > warmup_steps).
    :param r_max: bound of the scale correction r.
    :param d_max: bound of the shift correction d.
    :return: (mean and variance to normalize with, new running mean, new running variance).
    """
    batch_mean, batch_var, _, _, mean, var = _renorm_terms(
        x, running_mean, running_var, steps > warmup_steps, epsilon, r_max, d_max
    )
    new_mean, new_var = _running_update(running_mean, running_var, batch_mean, batch_var, momentum)
    return mean, var, new_mean, new_var


def _running_update(
    running_mean: jax.Array, running_var: jax.Array, batch_mean: jax.Array, batch_var: jax.Array, momentum: float
) -> tuple[jax.Array, jax.Array]:
    decay = 1.0 - momentum
    new_mean = running_mean + decay * (jax.lax.stop_gradient(batch_mean) - running_mean)
    new_var = running_var + decay * (jax.lax.stop_gradient(batch_var) - running_var)
    return new_mean, new_var


def _normalize(x: jax.Array, mean: jax.Array, var: jax.Array, scale: jax.Array, bias: jax.Array, epsilon: float) -> jax.Array:
    # (x - mean) / sqrt(var + eps) * scale + bias, as a per-feature multiply-add. The shift by the batch's first row
    # (a constant that cancels) keeps large-offset inputs (raw observations) from losing digits in x * a - mean * a.
    shift = jax.lax.stop_gradient(x[:1])
    multiplier = scale * jax.lax.rsqrt(var + epsilon)
    return (x - shift) * multiplier + (bias - (mean - shift[0]) * multiplier)


@partial(jax.custom_vjp, nondiff_argnums=(6, 7, 8))
def renorm_train(
    x: jax.Array,
    scale: jax.Array,
    bias: jax.Array,
    running_mean: jax.Array,
    running_var: jax.Array,
    warmed_up: jax.Array,
    epsilon: float,
    r_max: float,
    d_max: float,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Batch Renormalization's training forward (pure), with a hand-written backward pass.

    The output equals normalizing with :func:`batch_renorm_statistics`' mean and variance, and its gradient equals
    automatic differentiation's (through the batch mean and variance; r and d without gradient). The backward pass
    needs only two sums over the batch (of the output's cotangent, and of it times the centered input) and one
    elementwise pass, where autodiff's has more reductions and batch-sized intermediates. (One variadic
    ``lax.reduce`` for the two sums, as in TQC's loss, was slower than XLA:CPU's library reductions.)

    :param x: inputs, shape (batch, features).
    :param scale: per-feature scale.
    :param bias: per-feature shift.
    :param running_mean: running mean (no gradient).
    :param running_var: running variance (no gradient).
    :param warmed_up: traced bool, renormalize (True) or use the plain batch statistics (warm-up).
    :param epsilon: added to variances before square roots.
    :param r_max: bound of the scale correction r.
    :param d_max: bound of the shift correction d.
    :return: (output, batch mean, batch variance); the two statistics are for the running averages (no gradient).
    """
    return _renorm_train_fwd(x, scale, bias, running_mean, running_var, warmed_up, epsilon, r_max, d_max)[0]


def _renorm_train_fwd(
    x: jax.Array,
    scale: jax.Array,
    bias: jax.Array,
    running_mean: jax.Array,
    running_var: jax.Array,
    warmed_up: jax.Array,
    epsilon: float,
    r_max: float,
    d_max: float,
) -> tuple[tuple[jax.Array, jax.Array, jax.Array], tuple[jax.Array, ...]]:
    batch_mean, batch_var, r, d, mean, var = _renorm_terms(x, running_mean, running_var, warmed_up, epsilon, r_max, d_max)
    y = _normalize(x, mean, var, scale, bias, epsilon)
    return (y, batch_mean, batch_var), (x, scale, batch_mean, batch_var, r, d, mean, var, warmed_up)


def _renorm_train_bwd(
    epsilon: float, r_max: float, d_max: float, residuals: tuple[jax.Array, ...], cotangents: tuple[jax.Array, ...]
) -> tuple[jax.Array | None, ...]:
    x, scale, batch_mean, batch_var, r, d, mean, var, warmed_up = residuals
    dy = cotangents[0]  # the statistics' cotangents are zero: they only feed the running averages
    n = x.shape[0]
    centered = x - batch_mean
    sum_dy, sum_dy_centered = jnp.sum(dy, axis=0), jnp.sum(dy * centered, axis=0)
    inv_std = jax.lax.rsqrt(var + epsilon)
    multiplier = scale * inv_std
    sum_dy_dev = sum_dy_centered + (batch_mean - mean) * sum_dy  # sum of dy * (x - mean)
    grad_mean = -multiplier * sum_dy  # d loss / d (the mean normalized with)
    grad_var = -0.5 * multiplier * sum_dy_dev / (var + epsilon)  # d loss / d (the variance normalized with)
    # Back to the batch statistics. Renormalized: mean = mu - d sqrt(max(v, floor)) / r, var = v / r^2.
    safe_var = jnp.maximum(batch_var, _SQRT_FLOOR)
    dmean_dvar = jnp.where(batch_var > _SQRT_FLOOR, -0.5 * d / r * jax.lax.rsqrt(safe_var), 0.0)
    grad_batch_var = jnp.where(warmed_up, grad_mean * dmean_dvar + grad_var / r**2, grad_var)
    dx = multiplier * dy + grad_mean / n + (2.0 / max(n - 1, 1)) * grad_batch_var * centered
    return dx, inv_std * sum_dy_dev, sum_dy, None, None, None


renorm_train.defvjp(_renorm_train_fwd, _renorm_train_bwd)


class BatchRenorm(nn.Module):
    """Batch Renormalization over the leading (batch) axis of (batch, features) inputs.

    :param momentum: decay of the running averages (flax's convention; sb3-contrib's momentum is 1 - this).
    :param epsilon: added to the variances (sb3-contrib: 0.001).
    :param warmup_steps: training forwards normalized with the batch statistics before renormalization starts
        (sb3-contrib: 100 000).
    :param r_max: bound of the scale correction.
    :param d_max: bound of the shift correction.
    """

    momentum: float = 0.99
    epsilon: float = 0.001
    warmup_steps: int = 100_000
    r_max: float = 3.0
    d_max: float = 5.0

    @nn.compact
    def __call__(self, x: jax.Array, use_running_average: bool = True) -> jax.Array:
        """Normalize ``x``.

        :param x: inputs, shape (batch, features).
        :param use_running_average: evaluation mode (running statistics, nothing updated); False is training
            mode, which updates the "batch_stats" collection (apply with ``mutable=["batch_stats"]``).
        :return: the normalized, scaled and shifted inputs.
        """
        features = x.shape[-1]
        running_mean = self.variable("batch_stats", "mean", lambda: jnp.zeros((features,), jnp.float32))
        running_var = self.variable("batch_stats", "var", lambda: jnp.ones((features,), jnp.float32))
        steps = self.variable("batch_stats", "steps", lambda: jnp.zeros((), jnp.int32))
        scale = self.param("scale", nn.initializers.ones, (features,), jnp.float32)
        bias = self.param("bias", nn.initializers.zeros, (features,), jnp.float32)
        x = x.astype(jnp.float32)
        if use_running_average:
            return _normalize(x, running_mean.value, running_var.value, scale, bias, self.epsilon)
        warmed_up = steps.value > self.warmup_steps
        y, batch_mean, batch_var = renorm_train(
            x, scale, bias, running_mean.value, running_var.value, warmed_up, self.epsilon, self.r_max, self.d_max
        )
        if not self.is_initializing():
            running_mean.value, running_var.value = _running_update(
                running_mean.value, running_var.value, batch_mean, batch_var, self.momentum
            )
            steps.value = steps.value + 1
        return y


@dataclass(frozen=True)
class BRNOptions:
    """The options of the BatchRenorm layers of CrossQ's networks (sb3-contrib's ``batch_norm_momentum``,
    ``batch_norm_eps``, ``renorm_warmup_steps``).

    :param momentum: decay of the running averages (flax's convention, 0.99).
    :param epsilon: added to the variances.
    :param warmup_steps: training forwards normalized with the batch statistics before renormalizing.
    """

    momentum: float = 0.99
    epsilon: float = 0.001
    warmup_steps: int = 100_000

    def normalize(self, x: jax.Array, train: bool) -> jax.Array:
        """``x`` through a :class:`BatchRenorm` layer with these options, made in the calling module's compact method.

        :param x: inputs, shape (batch, features).
        :param train: training mode (batch statistics; updates "batch_stats"), else evaluation mode.
        :return: the normalized inputs.
        """
        renorm = BatchRenorm(momentum=self.momentum, epsilon=self.epsilon, warmup_steps=self.warmup_steps)
        return renorm(x, use_running_average=not train)


def _maybe_brn(brn: BRNOptions | None, x: jax.Array, train: bool) -> jax.Array:
    return x if brn is None else brn.normalize(x, train)


class BRNQFields(nn.Module):
    """The configuration of one of CrossQ's critics, shared by :class:`BRNQNetwork` and :class:`BRNQEnsemble`.

    :param net_arch: hidden layer sizes.
    :param activation_fn: activation after each hidden layer.
    :param brn: the BatchRenorm layers' options; None: no BatchRenorm layers (CrossQ's ``batch_norm=False``).
    :param dtype: computation dtype of the matmuls.
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    brn: BRNOptions | None = BRNOptions()
    dtype: jnp.dtype | None = None


class BRNQNetwork(BRNQFields):
    """CrossQ's Q(s, a), laid out as sb3-contrib's ``create_mlp`` with BatchRenorm as a pre-linear module:
    BRN -> Linear -> act for each hidden layer, then BRN -> Linear(1); the fields are :class:`BRNQFields`'."""

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, train: bool = False) -> jax.Array:
        """Q(s, a).

        :param features: observations' features, shape (batch, n_features).
        :param action: actions, shape (batch, action_dim).
        :param train: training mode of the BatchRenorm layers (batch statistics; updates "batch_stats").
        :return: shape (batch,).
        """
        x = jnp.concatenate([features, action], axis=-1)
        for size in self.net_arch:
            x = _maybe_brn(self.brn, x, train)
            x = self.activation_fn(Linear(size, dtype=self.dtype)(x))
        x = _maybe_brn(self.brn, x, train)
        return Linear(1, dtype=self.dtype)(x)[..., 0]


class BRNQEnsemble(BRNQFields):
    """``n_critics`` :class:`BRNQNetwork` critics as one vmapped module, each with its own running statistics.
    Output shape (n_critics, batch).

    :param n_critics: number of critics (the other fields, each critic's, are :class:`BRNQFields`').
    """

    n_critics: int = 2

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, train: bool = False) -> jax.Array:
        """Every critic's :meth:`BRNQNetwork.__call__` on the same inputs."""
        return critic_ensemble(self, BRNQNetwork, ("params", "batch_stats"), ("params",))(features, action, train)


class BRNSquashedGaussianActor(SquashedGaussianFields):
    """CrossQ's actor: BRN -> Linear -> act per hidden layer, one more BRN, then the Gaussian's mean and
    (clipped) log standard deviation (sb3-contrib's ``crossq.policies.Actor``), or gSDE's head.

    :param brn: the BatchRenorm layers' options; None: no BatchRenorm layers (the other fields are
        :class:`~sbx_fast.nets.policies.SquashedGaussianFields`').
    """

    brn: BRNOptions | None = BRNOptions()

    @nn.compact
    def __call__(self, features: jax.Array, train: bool = False) -> tuple[jax.Array, ...]:
        """The Gaussian's parameters.

        :param features: observations' features, shape (batch, n_features).
        :param train: training mode of the BatchRenorm layers.
        :return: (mean, log_std), each (batch, action_dim); with ``use_sde``, (mean, log_std, latent_sde).
        """
        x = features
        for size in self.net_arch:
            x = _maybe_brn(self.brn, x, train)
            x = self.activation_fn(Linear(size, dtype=self.dtype)(x))
        if self.net_arch:
            x = _maybe_brn(self.brn, x, train)
        return self.gaussian_head(x)
