"""Multi-layer perceptrons and critic ensembles.

Weights are initialised as PyTorch's ``nn.Linear`` does (uniform in +-1/sqrt(fan_in) for weight and
bias) so that a network starts from the same distribution as Stable-Baselines3's and learning
curves are comparable.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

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


class MLP(nn.Module):
    """Hidden layers ``net_arch``, each followed by ``activation_fn``; optional layer norm / dropout after
    each dense layer (used by DroQ). No output layer.

    :param net_arch: sizes of the hidden layers.
    :param activation_fn: activation after each hidden layer.
    :param use_layer_norm: apply layer normalisation after each dense layer (before the activation).
    :param dropout_rate: dropout probability after each dense layer (0 disables it).
    :param dtype: computation dtype of the matmuls.
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    use_layer_norm: bool = False
    dropout_rate: float = 0.0
    dtype: jnp.dtype | None = None

    @nn.compact
    def __call__(self, x: jax.Array, deterministic: bool = True) -> jax.Array:
        for size in self.net_arch:
            x = Linear(size, dtype=self.dtype)(x)
            if self.dropout_rate > 0:
                x = nn.Dropout(rate=self.dropout_rate, deterministic=deterministic)(x)
            if self.use_layer_norm:
                x = nn.LayerNorm()(x)
            x = self.activation_fn(x)
        return x


class QNetwork(nn.Module):
    """Q(s, a): an MLP on the concatenated features and action, then one linear output.

    :param net_arch: hidden layer sizes.
    :param activation_fn: activation after each hidden layer.
    :param use_layer_norm: layer normalisation in the hidden layers.
    :param dropout_rate: dropout probability in the hidden layers.
    :param dtype: computation dtype of the matmuls.
    """

    net_arch: Sequence[int]
    activation_fn: Activation = nn.relu
    use_layer_norm: bool = False
    dropout_rate: float = 0.0
    dtype: jnp.dtype | None = None

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True) -> jax.Array:
        x = jnp.concatenate([features, action], axis=-1)
        x = MLP(self.net_arch, self.activation_fn, self.use_layer_norm, self.dropout_rate, self.dtype)(x, deterministic)
        return Linear(1, dtype=self.dtype)(x)[..., 0]


class QEnsemble(nn.Module):
    """``n_critics`` independent Q-networks evaluated as one vmapped module (one batched matmul per
    layer, not a Python loop). Output shape: (n_critics, batch).

    :param net_arch: hidden layer sizes of each critic.
    :param n_critics: number of critics.
    :param activation_fn: activation after each hidden layer.
    :param use_layer_norm: layer normalisation in the hidden layers.
    :param dropout_rate: dropout probability in the hidden layers.
    :param dtype: computation dtype of the matmuls.
    """

    net_arch: Sequence[int]
    n_critics: int = 2
    activation_fn: Activation = nn.relu
    use_layer_norm: bool = False
    dropout_rate: float = 0.0
    dtype: jnp.dtype | None = None

    @nn.compact
    def __call__(self, features: jax.Array, action: jax.Array, deterministic: bool = True) -> jax.Array:
        ensemble = nn.vmap(
            QNetwork,
            variable_axes={"params": 0},
            split_rngs={"params": True, "dropout": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.n_critics,
        )
        return ensemble(self.net_arch, self.activation_fn, self.use_layer_norm, self.dropout_rate, self.dtype)(
            features, action, deterministic
        )
