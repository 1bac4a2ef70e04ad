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
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.nets.batch_renorm import BRNOptions
from sbx_fast.nets.mlp import Activation, Dropout, critic_ensemble, fields_of
from sbx_fast.nets.policies import SquashedGaussianFields

SIMBA_POLICY = "SimbaPolicy"
SIMBA_SCALE_FACTOR = 4  # SBX's inverted bottleneck: the block's hidden layer is 4 times its width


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
        return self.brn.normalize(x, train)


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


class SimbaTrunkFields(nn.Module):
    """The configuration of a SimBa trunk, shared by :class:`SimbaEncoder` and the critics that run one.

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


class SimbaEncoder(SimbaTrunkFields):
    """The shared trunk: (Norm with BatchRenorm) -> Dense(net_arch[0]) -> blocks (each followed by dropout) -> Norm;
    the fields are :class:`SimbaTrunkFields`'."""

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


class SimbaActor(SquashedGaussianFields):
    """The SAC family's squashed-Gaussian actor on a SimBa trunk (SBX's ``SimbaSquashedGaussianActor``, and CrossQ's
    ``SimbaActor`` with ``brn``): the mean and the clipped log standard deviation from the normalized trunk; with
    ``use_sde``, a :class:`sbx_fast.nets.policies.GSDEHead` on it instead.

    :param brn: BatchRenorm options (CrossQ), None for layer normalisation (the other fields are
        :class:`~sbx_fast.nets.policies.SquashedGaussianFields`'; ``net_arch``: one width per residual block).
    """

    brn: BRNOptions | None = None

    @nn.compact
    def __call__(self, features: jax.Array, train: bool = False) -> tuple[jax.Array, ...]:
        """The Gaussian's parameters, each (batch, action_dim); ``train``: BatchRenorm's training mode."""
        latent = SimbaEncoder(self.net_arch, self.activation_fn, self.brn, dtype=self.dtype, name="encoder")(features, train)
        return self.gaussian_head(latent, lambda name: SimbaDense(self.action_dim, dtype=self.dtype, name=name))


class SimbaQNetwork(SimbaTrunkFields):
    """Q(s, a) on a SimBa trunk (SBX's ``SimbaContinuousCritic``; CrossQ's ``SimbaCritic`` with ``brn``). Output
    (batch,), or (batch, n_outputs) with ``n_outputs``.

    :param n_outputs: None for one Q-value, else that many (TQC's quantiles); the other fields are the trunk's
        (:class:`SimbaTrunkFields`).
    """

    n_outputs: int | None = None

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True, train: bool = False) -> jax.Array:
        x = jnp.concatenate([features, action], axis=-1)
        x = SimbaEncoder(**fields_of(self, SimbaTrunkFields), name="encoder")(x, train, deterministic)
        q = SimbaDense(1 if self.n_outputs is None else self.n_outputs, dtype=self.dtype, name="q")(x)
        return q[..., 0] if self.n_outputs is None else q


class SimbaQEnsemble(SimbaTrunkFields):
    """``n_critics`` :class:`SimbaQNetwork` critics as one vmapped module (own parameters, and own running statistics
    with BatchRenorm). Output (n_critics, batch), or (n_critics, batch, n_outputs).

    Called as :class:`sbx_fast.nets.mlp.QEnsemble` (``deterministic=False``: dropout on) and as
    :class:`sbx_fast.nets.batch_renorm.BRNQEnsemble` (``train=True``: BatchRenorm's training mode).

    :param n_outputs: outputs per critic (None: one Q-value).
    :param n_critics: number of critics (the other fields, each critic's trunk's, are :class:`SimbaTrunkFields`').
    """

    n_outputs: int | None = None
    n_critics: int = 2

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True, train: bool = False) -> jax.Array:
        critics = critic_ensemble(self, SimbaQNetwork, ("params", "batch_stats"), ("params", "dropout"))
        return critics(features, action, deterministic, train)
