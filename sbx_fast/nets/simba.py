"""SimBa networks (Lee et al. 2025, "SimBa: Simplicity Bias for Scaling Up Parameters in Deep Reinforcement
Learning", https://arxiv.org/abs/2410.09754), as SBX's ``SimbaPolicy`` lays them out for the SAC family.

Each entry of ``net_arch`` is one pre-norm residual block (SBX's ``SimbaResidualBlock``), not one layer::

    x -> Dense(net_arch[0]) -> [x + Dense(n)(act(Dense(scale_factor * n)(Norm(x))))] per entry -> Norm -> head

The dense layers inside the blocks start from He-normal kernels, the input projection and the heads from LeCun-normal
ones (flax's ``nn.Dense`` default), all biases from zero, as in SBX. ``Norm`` is layer normalisation (SAC, TQC,
DroQ) or, for CrossQ, Batch Renormalization (:class:`sbx_fast.nets.batch_renorm.BatchRenorm`), which CrossQ's
SimbaPolicy also applies to the input before the projection. DroQ's dropout follows each block, as in SBX.

Since every block adds to the same residual stream, all entries of a ``net_arch`` must be equal
(:func:`check_simba_arch`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.nets.batch_renorm import BatchRenorm
from sbx_fast.nets.distributions import LOG_STD_MAX, LOG_STD_MIN
from sbx_fast.nets.mlp import Activation, Dropout
from sbx_fast.nets.policies import GSDEHead

SIMBA_POLICY = "SimbaPolicy"
SIMBA_SCALE_FACTOR = 4  # SBX's inverted bottleneck: the block's hidden layer is 4 times its width


@dataclass(frozen=True)
class BRNOptions:
    """Batch Renormalization in place of layer normalisation (CrossQ's SimbaPolicy).

    :param momentum: decay of the running averages (flax's convention, 0.99).
    :param epsilon: added to the variances.
    :param warmup_steps: training forwards normalized with the batch statistics before renormalizing.
    """

    momentum: float = 0.99
    epsilon: float = 0.001
    warmup_steps: int = 100_000


def check_simba_arch(arch: Sequence[int], which: str) -> tuple[int, ...]:
    """A SimbaPolicy ``net_arch``: at least one block, all of one width (each block adds to the same residual stream).

    :param arch: the block widths.
    :param which: "pi" or "qf", for the error message.
    :return: the widths as a tuple.
    """
    arch = tuple(arch)
    if not arch or len(set(arch)) != 1:
        raise SbxFastInputError(
            f"SimbaPolicy's net_arch ({which}) lists residual blocks of one width (each block adds to the same "
            f"residual stream), e.g. [256, 256] for two blocks of 256; got {list(arch)}"
        )
    return arch


def simba_policy_kwargs(policy_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """SBX's SimbaPolicy defaults under the user's ``policy_kwargs``: AdamW (optax's weight decay 1e-4) unless an
    optimizer is given.

    :param policy_kwargs: the user's dict (not modified).
    :return: a new dict.
    """
    kwargs = dict(policy_kwargs or {})
    if kwargs.get("optimizer_class") is None:
        kwargs["optimizer_class"] = optax.adamw
    return kwargs


class SimbaDense(nn.Module):
    """A dense layer with flax's initialisers (SBX's ``nn.Dense``): float32 parameters, the matmul in ``dtype``.

    :param features: number of outputs.
    :param kernel_init: the kernel's initialiser (LeCun normal by default, He normal inside the blocks).
    :param dtype: computation dtype of the matmul (``jnp.bfloat16``); the output is float32.
    """

    features: int
    kernel_init: Callable = nn.initializers.lecun_normal()
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        kernel = self.param("kernel", self.kernel_init, (x.shape[-1], self.features), jnp.float32)
        bias = self.param("bias", nn.initializers.zeros, (self.features,), jnp.float32)
        if self.dtype is not None:
            x, kernel = x.astype(self.dtype), kernel.astype(self.dtype)
        return jnp.dot(x, kernel).astype(jnp.float32) + bias


class SimbaNorm(nn.Module):
    """Layer normalisation (flax's defaults, epsilon 1e-6), or Batch Renormalization with ``brn``.

    :param brn: None for layer normalisation, else the BatchRenorm options.
    """

    brn: BRNOptions | None = None

    @nn.compact
    def __call__(self, x: jax.Array, train: bool = False) -> jax.Array:
        """Normalize ``x``; ``train`` is BatchRenorm's training mode (ignored by layer normalisation)."""
        if self.brn is None:
            return nn.LayerNorm(name="layer_norm")(x)
        options = self.brn
        renorm = BatchRenorm(momentum=options.momentum, epsilon=options.epsilon, warmup_steps=options.warmup_steps)
        return renorm(x, use_running_average=not train)


class SimbaBlock(nn.Module):
    """One pre-norm residual block: x + Dense(width)(act(Dense(scale_factor * width)(Norm(x)))).

    :param width: the residual stream's width.
    :param activation_fn: activation of the hidden layer.
    :param scale_factor: the hidden layer's width over ``width``.
    :param brn: BatchRenorm options (CrossQ), None for layer normalisation.
    :param dtype: computation dtype of the matmuls.
    """

    width: int
    activation_fn: Activation = nn.relu
    scale_factor: int = SIMBA_SCALE_FACTOR
    brn: BRNOptions | None = None
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array, train: bool = False) -> jax.Array:
        he = nn.initializers.he_normal()
        h = SimbaNorm(self.brn, name="norm")(x, train)
        h = self.activation_fn(SimbaDense(self.width * self.scale_factor, he, self.dtype, name="hidden")(h))
        return x + SimbaDense(self.width, he, self.dtype, name="out")(h)


class SimbaEncoder(nn.Module):
    """The shared trunk: (Norm with BatchRenorm) -> Dense(net_arch[0]) -> blocks (each followed by dropout) -> Norm.

    :param net_arch: one width per residual block (all equal).
    :param activation_fn: activation inside the blocks.
    :param brn: BatchRenorm options (CrossQ), None for layer normalisation.
    :param dropout_rate: dropout after each block (DroQ's critics; 0: none).
    :param dropout_rng: how dropout masks are drawn ("hash" or "threefry", see :class:`sbx_fast.nets.mlp.Dropout`).
    :param dtype: computation dtype of the matmuls.
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    brn: BRNOptions | None = None
    dropout_rate: float = 0.0
    dropout_rng: str = "hash"
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array, train: bool = False, deterministic: bool = True) -> jax.Array:
        if self.brn is not None:
            x = SimbaNorm(self.brn, name="input_norm")(x, train)
        x = SimbaDense(self.net_arch[0], dtype=self.dtype, name="embed")(x)
        for i, width in enumerate(self.net_arch):
            x = SimbaBlock(width, self.activation_fn, brn=self.brn, dtype=self.dtype, name=f"block_{i}")(x, train)
            if self.dropout_rate > 0:
                x = Dropout(self.dropout_rate, self.dropout_rng)(x, deterministic)
        return SimbaNorm(self.brn, name="final_norm")(x, train)


class SimbaActor(nn.Module):
    """The SAC family's squashed-Gaussian actor on a SimBa trunk (SBX's ``SimbaSquashedGaussianActor``, and CrossQ's
    ``SimbaActor`` with ``brn``): the mean and the clipped log standard deviation from the normalized trunk; with
    ``use_sde``, a :class:`sbx_fast.nets.policies.GSDEHead` on it instead.

    :param net_arch: one width per residual block.
    :param action_dim: number of action dimensions.
    :param activation_fn: activation inside the blocks.
    :param brn: BatchRenorm options (CrossQ), None for layer normalisation.
    :param dtype: computation dtype of the matmuls.
    :param use_sde: return (mean, log_std, latent_sde) of gSDE instead of (mean, log_std).
    :param log_std_init: gSDE's initial log_std.
    :param full_std: gSDE's std per (feature, action) pair (True) or per feature.
    :param clip_mean: gSDE's bound of the mean (0: none).
    """

    net_arch: Sequence[int]
    action_dim: int
    activation_fn: Activation = nn.relu
    brn: BRNOptions | None = None
    dtype: Any = None
    use_sde: bool = False
    log_std_init: float = -3.0
    full_std: bool = True
    clip_mean: float = 2.0

    @nn.compact
    def __call__(self, features: jax.Array, train: bool = False) -> tuple[jax.Array, ...]:
        """The Gaussian's parameters, each (batch, action_dim); ``train``: BatchRenorm's training mode."""
        latent = SimbaEncoder(self.net_arch, self.activation_fn, self.brn, dtype=self.dtype, name="encoder")(features, train)
        if self.use_sde:
            return GSDEHead(self.action_dim, self.log_std_init, self.full_std, self.clip_mean, self.dtype, name="gsde")(latent)
        mean = SimbaDense(self.action_dim, dtype=self.dtype, name="mean")(latent)
        log_std = SimbaDense(self.action_dim, dtype=self.dtype, name="log_std")(latent)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class SimbaQNetwork(nn.Module):
    """Q(s, a) on a SimBa trunk (SBX's ``SimbaContinuousCritic``; CrossQ's ``SimbaCritic`` with ``brn``).

    :param net_arch: one width per residual block.
    :param activation_fn: activation inside the blocks.
    :param brn: BatchRenorm options (CrossQ), None for layer normalisation.
    :param dropout_rate: dropout after each block (DroQ).
    :param dropout_rng: how dropout masks are drawn.
    :param dtype: computation dtype of the matmuls.
    :param n_outputs: None for one Q-value (output (batch,)), else that many (TQC's quantiles, (batch, n_outputs)).
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    brn: BRNOptions | None = None
    dropout_rate: float = 0.0
    dropout_rng: str = "hash"
    dtype: Any = None
    n_outputs: int | None = None

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True, train: bool = False) -> jax.Array:
        x = jnp.concatenate([features, action], axis=-1)
        encoder = SimbaEncoder(
            self.net_arch, self.activation_fn, self.brn, self.dropout_rate, self.dropout_rng, self.dtype, name="encoder"
        )
        x = encoder(x, train, deterministic)
        q = SimbaDense(1 if self.n_outputs is None else self.n_outputs, dtype=self.dtype, name="q")(x)
        return q[..., 0] if self.n_outputs is None else q


class SimbaQEnsemble(nn.Module):
    """``n_critics`` SimBa Q-networks as one vmapped module (own parameters, and own running statistics with
    BatchRenorm). Output (n_critics, batch), or (n_critics, batch, n_outputs).

    Called as :class:`sbx_fast.nets.mlp.QEnsemble` (``deterministic=False``: dropout on) and as
    :class:`sbx_fast.nets.batch_renorm.BRNQEnsemble` (``train=True``: BatchRenorm's training mode).

    :param net_arch: one width per residual block of each critic.
    :param n_critics: number of critics.
    :param activation_fn: activation inside the blocks.
    :param brn: BatchRenorm options (CrossQ), None for layer normalisation.
    :param dropout_rate: dropout after each block (DroQ).
    :param dropout_rng: how dropout masks are drawn.
    :param dtype: computation dtype of the matmuls.
    :param n_outputs: outputs per critic (None: one Q-value).
    """

    net_arch: Sequence[int]
    n_critics: int = 2
    activation_fn: Activation = nn.relu
    brn: BRNOptions | None = None
    dropout_rate: float = 0.0
    dropout_rng: str = "hash"
    dtype: Any = None
    n_outputs: int | None = None

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True, train: bool = False) -> jax.Array:
        ensemble = nn.vmap(
            SimbaQNetwork,
            variable_axes={"params": 0, "batch_stats": 0},
            split_rngs={"params": True, "dropout": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.n_critics,
        )
        critic = ensemble(
            self.net_arch, self.activation_fn, self.brn, self.dropout_rate, self.dropout_rng, self.dtype, self.n_outputs
        )
        return critic(features, action, deterministic, train)
