"""Multi-layer perceptrons and critic ensembles.

Weights are initialised as PyTorch's ``nn.Linear`` does (uniform in +-1/sqrt(fan_in) for weight and
bias) so that a network starts from the same distribution as Stable-Baselines3's and learning
curves are comparable.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

Activation = Callable[[jax.Array], jax.Array]


def torch_uniform_init(fan_in: int) -> Callable:
    """PyTorch's default ``nn.Linear`` initialiser: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).

    :param fan_in: number of inputs of the layer.
    :return: an initialiser ``init(key, shape, dtype)``.
    """
    bound = 1.0 / jnp.sqrt(max(fan_in, 1))

    def init(key: jax.Array, shape: Sequence[int], dtype=jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class Linear(nn.Module):
    """A dense layer with PyTorch's default initialisation.

    :param features: number of outputs.
    :param dtype: computation dtype (``jnp.bfloat16`` for bf16 matmuls; parameters stay float32).
    """

    features: int
    dtype: jnp.dtype | None = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        fan_in = x.shape[-1]
        kernel = self.param("kernel", torch_uniform_init(fan_in), (fan_in, self.features))
        bias = self.param("bias", torch_uniform_init(fan_in), (self.features,))
        if self.dtype is not None:
            x, kernel = x.astype(self.dtype), kernel.astype(self.dtype)
        y = jnp.dot(x, kernel)
        return y.astype(bias.dtype) + bias


def _lowbias32(x: jax.Array) -> jax.Array:
    # A bijective 32-bit integer hash with low bias (C. Wellons, "hash-prospector"): two multiply-xorshift rounds.
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def hashed_keep_mask(key: jax.Array, shape: Sequence[int], rate: float) -> jax.Array:
    """Dropout's keep mask from a counter-based hash: element i is dropped iff h(i) < rate * 2^32, with
    h(i) = lowbias32(lowbias32(i xor s0) + s1) and (s0, s1) drawn from ``key``.

    Why not ``jax.random.bernoulli``: its threefry generator costs ~20 rounds per 64 random bits, which on a
    CPU takes as long as the critic's matmuls (measured on 2 cores: 1.6 ms for a DroQ critic pass of
    2 x 256 x 256 x 2 masks, against 1.1 ms for one of its 256x256 layers; XLA's RngBitGenerator, jax's
    "rbg", is slower still there). The hash costs ~10 integer operations per element, fuses with the
    multiply, and is as reproducible: the same key gives the same mask. For a fixed key h is a bijection
    of the 32-bit integers, so the masks of one tensor are distinct draws; P(drop) = round(rate * 2^32) / 2^32.

    :param key: PRNG key (threefry, as everywhere else); only two 32-bit words are drawn from it.
    :param shape: shape of the mask.
    :param rate: drop probability in [0, 1).
    :return: boolean mask, True where the element is kept.
    """
    seeds = jax.random.bits(key, (2,), jnp.uint32)
    size = 1
    for n in shape:
        size *= int(n)
    index = jax.lax.iota(jnp.uint32, size).reshape(tuple(shape))
    hashed = _lowbias32(_lowbias32(index ^ seeds[0]) + seeds[1])
    threshold = min(int(round(rate * 2.0**32)), 2**32 - 1)
    return hashed >= jnp.uint32(threshold)


DROPOUT_RNGS = ("hash", "threefry")


class Dropout(nn.Module):
    """Inverted dropout (kept units scaled by 1 / (1 - rate)); the mask comes from the module's "dropout" rng.

    :param rate: drop probability.
    :param rng_impl: "hash" (:func:`hashed_keep_mask`, cheap on CPUs) or "threefry" (``jax.random.bernoulli``,
        as flax's ``nn.Dropout``).
    """

    rate: float
    rng_impl: str = "hash"

    @nn.compact
    def __call__(self, x: jax.Array, deterministic: bool = True) -> jax.Array:
        """Drop and rescale.

        :param x: inputs.
        :param deterministic: evaluation mode: return ``x`` unchanged.
        :return: the inputs with dropped elements zeroed and kept ones divided by 1 - rate.
        """
        if deterministic or self.rate == 0.0:
            return x
        key = self.make_rng("dropout")
        keep_prob = 1.0 - self.rate
        if self.rng_impl == "threefry":
            keep = jax.random.bernoulli(key, keep_prob, x.shape)
        else:
            keep = hashed_keep_mask(key, x.shape, self.rate)
        return jnp.where(keep, x / jnp.asarray(keep_prob, x.dtype), jnp.zeros((), x.dtype))


class MLP(nn.Module):
    """Hidden layers ``net_arch``, each followed by ``activation_fn``; optional dropout and layer norm after
    each dense layer, before the activation (DroQ's critic: Dense -> Dropout -> LayerNorm -> ReLU). No output layer.

    :param net_arch: sizes of the hidden layers.
    :param activation_fn: activation after each hidden layer.
    :param use_layer_norm: apply layer normalisation after each dense layer (before the activation).
    :param dropout_rate: dropout probability after each dense layer (0 disables it).
    :param dtype: computation dtype of the matmuls.
    :param dropout_rng: how dropout masks are drawn: "hash" or "threefry" (see :class:`Dropout`).
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    use_layer_norm: bool = False
    dropout_rate: float = 0.0
    dtype: jnp.dtype | None = None
    dropout_rng: str = "hash"

    @nn.compact
    def __call__(self, x: jax.Array, deterministic: bool = True) -> jax.Array:
        for size in self.net_arch:
            x = Linear(size, dtype=self.dtype)(x)
            if self.dropout_rate > 0:
                x = Dropout(self.dropout_rate, self.dropout_rng)(x, deterministic)
            if self.use_layer_norm:
                x = nn.LayerNorm()(x)
            x = self.activation_fn(x)
        return x


class QNetworkFields(nn.Module):
    """The configuration of one critic, shared by :class:`QNetwork` and every critic of :class:`QEnsemble`.

    :param net_arch: hidden layer sizes.
    :param activation_fn: activation after each hidden layer.
    :param use_layer_norm: layer normalisation in the hidden layers.
    :param dropout_rate: dropout probability in the hidden layers.
    :param dtype: computation dtype of the matmuls.
    :param n_outputs: None for one scalar Q-value; an int for that many outputs (TQC's quantiles).
    :param dropout_rng: how dropout masks are drawn ("hash" or "threefry", see :class:`Dropout`).
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    use_layer_norm: bool = False
    dropout_rate: float = 0.0
    dtype: jnp.dtype | None = None
    n_outputs: int | None = None
    dropout_rng: str = "hash"


class QNetwork(QNetworkFields):
    """Q(s, a): an MLP on the concatenated features and action, then one linear output (or ``n_outputs``
    of them); the fields are :class:`QNetworkFields`'."""

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True) -> jax.Array:
        """Q(s, a), shape (batch,), or (batch, n_outputs) with ``n_outputs``; ``deterministic``: no dropout."""
        x = jnp.concatenate([features, action], axis=-1)
        mlp = MLP(self.net_arch, self.activation_fn, self.use_layer_norm, self.dropout_rate, self.dtype, self.dropout_rng)
        x = mlp(x, deterministic)
        if self.n_outputs is None:
            return Linear(1, dtype=self.dtype)(x)[..., 0]
        return Linear(self.n_outputs, dtype=self.dtype)(x)


def fields_of(module: nn.Module, fields: type[nn.Module]) -> dict[str, Any]:
    """``module``'s values of the fields the module class ``fields`` declares (to configure a part of ``module``).

    :param module: a module that has every field of ``fields``.
    :param fields: a module class.
    :return: field name -> value (flax's ``parent`` and ``name`` left out).
    """
    return {f.name: getattr(module, f.name) for f in dataclasses.fields(fields) if f.name not in ("parent", "name")}


def critic_ensemble(
    ensemble: nn.Module, network: type[nn.Module], collections: Sequence[str], rngs: Sequence[str]
) -> nn.Module:
    """``ensemble.n_critics`` copies of ``network`` as one vmapped module (one batched matmul per layer, not a Python
    loop), each configured with ``ensemble``'s values of ``network``'s fields; called in ``ensemble``'s compact method.

    :param ensemble: the ensemble module (it has ``n_critics`` and every field of ``network``).
    :param network: the critic's module class.
    :param collections: the variable collections each critic has its own of ("params", "batch_stats").
    :param rngs: the PRNG streams split between the critics ("params", "dropout").
    :return: the vmapped critics, called with one critic's arguments; outputs stacked on a leading axis.
    """
    vmapped = nn.vmap(
        network,
        variable_axes=dict.fromkeys(collections, 0),
        split_rngs=dict.fromkeys(rngs, True),
        in_axes=None,
        out_axes=0,
        axis_size=ensemble.n_critics,
    )
    return vmapped(**fields_of(ensemble, network))


class QEnsemble(QNetworkFields):
    """``n_critics`` independent :class:`QNetwork` critics as one vmapped module. Output shape: (n_critics, batch),
    or (n_critics, batch, n_outputs).

    :param n_critics: number of critics (the other fields, each critic's, are :class:`QNetworkFields`').
    """

    n_critics: int = 2

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True) -> jax.Array:
        """Every critic's :meth:`QNetwork.__call__` on the same inputs."""
        return critic_ensemble(self, QNetwork, ("params",), ("params", "dropout"))(features, action, deterministic)


class DiscreteQNetwork(nn.Module):
    """Q(s, .) for a Discrete action space (SB3's DQN ``QNetwork``): an MLP on the features, then one linear
    output per action. Output shape: (batch, n_actions).

    :param net_arch: hidden layer sizes (SB3's DQN default: [64, 64]; [] is a linear Q-function).
    :param n_actions: number of actions.
    :param activation_fn: activation after each hidden layer.
    :param dtype: computation dtype of the matmuls (the Q-values are float32).
    :param extractor: a feature extractor applied to the features first (CnnPolicy's
        :class:`sbx_fast.nets.cnn.FeatureExtractor`; its parameters are the entry "extractor"), or None.
    """

    net_arch: Sequence[int]
    n_actions: int
    activation_fn: Activation = nn.relu
    dtype: jnp.dtype | None = None
    extractor: nn.Module | None = None

    @nn.compact
    def __call__(self, features: jax.Array) -> jax.Array:
        if self.extractor is not None:
            features = self.extractor(features)
        x = MLP(self.net_arch, self.activation_fn, dtype=self.dtype)(features)
        return Linear(self.n_actions, dtype=self.dtype)(x)
