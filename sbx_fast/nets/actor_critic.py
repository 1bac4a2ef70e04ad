"""PPO's actor-critic: SB3's ``ActorCriticPolicy`` as a flax module, its action distributions as pure
functions, and its ``policy_kwargs`` parsing.

The defaults are SB3's: separate policy and value MLPs (``net_arch=dict(pi=[64, 64], vf=[64, 64])``),
tanh activations, orthogonal initialisation with gain sqrt(2) for hidden layers, 0.01 for the action head
and 1 for the value head (zero biases), a state-independent ``log_std`` parameter (initialised to
``log_std_init=0``) for Box actions, and Adam with eps=1e-5.

Action distributions (SB3's ``make_proba_distribution``):

- Box: diagonal Gaussian N(mean, exp(log_std)^2), not squashed (the driver clips to the bounds);
- Discrete: categorical over ``n`` logits;
- MultiDiscrete: independent categoricals over the splits of ``sum(nvec)`` logits;
- MultiBinary: independent Bernoullis, one logit per dimension.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import flax.linen as nn
import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import optax
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError, UnsupportedSpaceError
from sbx_fast.common.preprocessing import flat_obs_dim
from sbx_fast.nets.distributions import gaussian_entropy, gaussian_log_prob
from sbx_fast.nets.gsde import GSDEConfig
from sbx_fast.nets.mlp import Linear
from sbx_fast.nets.policies import pop_common_kwargs, resolve_activation, split_net_arch

# ---------------------------------------------------------------------------------------------
# Action distributions
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ActionDistribution:
    """The distribution family of an action space, as pure functions of the action head's output.

    :param kind: "gaussian", "categorical", "multi_categorical" or "bernoulli".
    :param action_shape: shape of one action (() for Discrete).
    :param nvec: category counts (Discrete: (n,); MultiDiscrete: nvec; else ()).
    """

    kind: str
    action_shape: tuple[int, ...]
    nvec: tuple[int, ...] = ()

    @property
    def n_outputs(self) -> int:
        """Size of the action head: means, logits, or Bernoulli logits."""
        if self.kind in ("categorical", "multi_categorical"):
            return int(sum(self.nvec))
        return int(np.prod(self.action_shape))

    def _split(self, logits: jax.Array) -> list[jax.Array]:
        return jnp.split(logits, np.cumsum(self.nvec)[:-1].tolist(), axis=-1)

    def sample(self, key: jax.Array, out: jax.Array, log_std: jax.Array | None) -> jax.Array:
        """Draw actions.

        :param key: PRNG key.
        :param out: action head output, shape (batch, n_outputs).
        :param log_std: Gaussian log std, shape (action_dim,) (None for the other families).
        :return: actions, shape (batch, *action_shape) (float32 for Box, int32 otherwise).
        """
        batch = out.shape[0]
        if self.kind == "gaussian":
            actions = out + jnp.exp(log_std) * jax.random.normal(key, out.shape, out.dtype)
            return actions.reshape((batch, *self.action_shape))
        if self.kind == "categorical":
            return jax.random.categorical(key, out, axis=-1).astype(jnp.int32)
        if self.kind == "multi_categorical":
            keys = jax.random.split(key, len(self.nvec))
            parts = [jax.random.categorical(k, lg, axis=-1) for k, lg in zip(keys, self._split(out), strict=True)]
            return jnp.stack(parts, axis=-1).astype(jnp.int32)
        bits = jax.random.bernoulli(key, jax.nn.sigmoid(out))
        return bits.astype(jnp.int32).reshape((batch, *self.action_shape))

    def mode(self, out: jax.Array) -> jax.Array:
        """The most likely action: the mean, the argmax of each categorical, or the rounded Bernoulli probability.

        :param out: action head output, shape (batch, n_outputs).
        :return: actions, shape (batch, *action_shape).
        """
        batch = out.shape[0]
        if self.kind == "gaussian":
            return out.reshape((batch, *self.action_shape))
        if self.kind == "categorical":
            return jnp.argmax(out, axis=-1).astype(jnp.int32)
        if self.kind == "multi_categorical":
            return jnp.stack([jnp.argmax(lg, axis=-1) for lg in self._split(out)], axis=-1).astype(jnp.int32)
        # torch.round(p) rounds 0.5 to 0: probability > 0.5, i.e. logit > 0.
        return (out > 0).astype(jnp.int32).reshape((batch, *self.action_shape))

    def log_prob(self, out: jax.Array, log_std: jax.Array | None, actions: jax.Array) -> jax.Array:
        """Log-probability of ``actions``, summed over action dimensions.

        :param out: action head output, shape (batch, n_outputs).
        :param log_std: Gaussian log std (None for the other families).
        :param actions: actions, shape (batch, *action_shape).
        :return: shape (batch,).
        """
        batch = out.shape[0]
        if self.kind == "gaussian":
            return gaussian_log_prob(actions.reshape(batch, -1), out, log_std)
        if self.kind == "categorical":
            logp = jax.nn.log_softmax(out, axis=-1)
            return jnp.take_along_axis(logp, actions.reshape(batch, 1).astype(jnp.int32), axis=-1)[:, 0]
        if self.kind == "multi_categorical":
            total = jnp.zeros((batch,), out.dtype)
            for i, lg in enumerate(self._split(out)):
                logp = jax.nn.log_softmax(lg, axis=-1)
                total = total + jnp.take_along_axis(logp, actions[:, i : i + 1].astype(jnp.int32), axis=-1)[:, 0]
            return total
        x = actions.reshape(batch, -1).astype(out.dtype)
        # log sigmoid(l) for 1, log sigmoid(-l) for 0 (numerically stable for large |l|).
        return jnp.sum(x * jax.nn.log_sigmoid(out) + (1.0 - x) * jax.nn.log_sigmoid(-out), axis=-1)

    def entropy(self, out: jax.Array, log_std: jax.Array | None) -> jax.Array:
        """Entropy, summed over action dimensions.

        :param out: action head output, shape (batch, n_outputs).
        :param log_std: Gaussian log std (None for the other families).
        :return: shape (batch,).
        """
        if self.kind == "gaussian":
            return jnp.broadcast_to(gaussian_entropy(log_std), out.shape[:1])
        if self.kind in ("categorical", "multi_categorical"):
            parts = [out] if self.kind == "categorical" else self._split(out)
            total = jnp.zeros(out.shape[:1], out.dtype)
            for lg in parts:
                logp = jax.nn.log_softmax(lg, axis=-1)
                total = total - jnp.sum(jnp.exp(logp) * logp, axis=-1)
            return total
        p = jax.nn.sigmoid(out)
        return -jnp.sum(p * jax.nn.log_sigmoid(out) + (1.0 - p) * jax.nn.log_sigmoid(-out), axis=-1)


def make_action_distribution(action_space: gym.Space) -> ActionDistribution:
    """The distribution family SB3 uses for ``action_space``.

    :param action_space: Box, Discrete, MultiDiscrete or MultiBinary.
    :return: the distribution.
    """
    if isinstance(action_space, spaces.Box):
        return ActionDistribution("gaussian", tuple(action_space.shape))
    if isinstance(action_space, spaces.Discrete):
        return ActionDistribution("categorical", (), (int(action_space.n),))
    if isinstance(action_space, spaces.MultiDiscrete):
        nvec = np.asarray(action_space.nvec)
        if nvec.ndim != 1:
            raise UnsupportedSpaceError(f"MultiDiscrete action spaces must be one-dimensional, got {action_space}")
        return ActionDistribution("multi_categorical", (len(nvec),), tuple(int(n) for n in nvec))
    if isinstance(action_space, spaces.MultiBinary):
        return ActionDistribution("bernoulli", tuple(np.atleast_1d(action_space.shape)))
    raise UnsupportedSpaceError(
        f"PPO only supports Box, Discrete, MultiDiscrete or MultiBinary action spaces, got {action_space}"
    )


# ---------------------------------------------------------------------------------------------
# The network
# ---------------------------------------------------------------------------------------------


def _dense(features: int, gain: float, ortho_init: bool, dtype: Any) -> nn.Module:
    if ortho_init:
        return nn.Dense(features, dtype=dtype, kernel_init=nn.initializers.orthogonal(gain), bias_init=nn.initializers.zeros)
    return Linear(features, dtype=dtype)


class ActorCritic(nn.Module):
    """SB3's ``ActorCriticPolicy`` (MLP, no shared layers): ``features -> (action head output, value, latent_pi)``.

    :param pi_arch: hidden layers of the policy network.
    :param vf_arch: hidden layers of the value network.
    :param n_outputs: size of the action head.
    :param activation_fn: activation after each hidden layer.
    :param ortho_init: orthogonal initialisation with SB3's gains (else PyTorch's default init).
    :param log_std_shape: shape of the state-independent ``log_std`` parameter (() for none: discrete actions).
    :param log_std_init: its initial value.
    :param dtype: computation dtype of the matmuls.
    """

    pi_arch: Sequence[int]
    vf_arch: Sequence[int]
    n_outputs: int
    activation_fn: Callable = nn.tanh
    ortho_init: bool = True
    log_std_shape: tuple[int, ...] = ()
    log_std_init: float = 0.0
    dtype: Any = None

    def setup(self) -> None:
        hidden = np.sqrt(2.0)
        self.pi_layers = [_dense(n, hidden, self.ortho_init, self.dtype) for n in self.pi_arch]
        self.vf_layers = [_dense(n, hidden, self.ortho_init, self.dtype) for n in self.vf_arch]
        self.action_net = _dense(self.n_outputs, 0.01, self.ortho_init, self.dtype)
        self.value_net = _dense(1, 1.0, self.ortho_init, self.dtype)
        if self.log_std_shape:
            self.log_std = self.param("log_std", nn.initializers.constant(self.log_std_init), self.log_std_shape)

    def _mlp(self, layers: Sequence[nn.Module], x: jax.Array) -> jax.Array:
        for layer in layers:
            x = self.activation_fn(layer(x))
        return x

    def __call__(self, features: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """:return: (action head output (batch, n_outputs), values (batch,), policy latent (batch, latent_dim))."""
        latent_pi = self._mlp(self.pi_layers, features)
        values = self.value_net(self._mlp(self.vf_layers, features))[:, 0]
        return self.action_net(latent_pi), values, latent_pi

    def value(self, features: jax.Array) -> jax.Array:
        """:return: values (batch,) without the policy network."""
        return self.value_net(self._mlp(self.vf_layers, features))[:, 0]

    def policy(self, features: jax.Array) -> tuple[jax.Array, jax.Array]:
        """:return: (action head output, policy latent) without the value network."""
        latent_pi = self._mlp(self.pi_layers, features)
        return self.action_net(latent_pi), latent_pi

    def get_log_std(self) -> jax.Array | None:
        """:return: the ``log_std`` parameter (None without one)."""
        return self.log_std if self.log_std_shape else None


# ---------------------------------------------------------------------------------------------
# policy_kwargs
# ---------------------------------------------------------------------------------------------

_GSDE_KEYS = ("full_std", "use_expln", "squash_output")


@dataclass(frozen=True)
class OnPolicyNetSpec:
    """The parsed ``policy_kwargs`` of PPO (SB3's ``ActorCriticPolicy`` arguments).

    :param pi_arch: policy hidden layers.
    :param vf_arch: value hidden layers.
    :param activation_fn: activation function (default tanh).
    :param ortho_init: orthogonal initialisation.
    :param log_std_init: initial log std of the Gaussian (or of gSDE's exploration).
    :param normalize_images: divide image observations by 255.
    :param optimizer_class: optax optimizer factory or PyTorch optimizer class.
    :param optimizer_kwargs: its keyword arguments (Adam gets eps=1e-5 when None, as in SB3).
    :param dtype: matmul dtype.
    :param gsde: gSDE options (full_std, use_expln, squash_output) as given.
    """

    pi_arch: tuple[int, ...] = (64, 64)
    vf_arch: tuple[int, ...] = (64, 64)
    activation_fn: Callable = nn.tanh
    ortho_init: bool = True
    log_std_init: float = 0.0
    normalize_images: bool = True
    optimizer_class: Any = optax.adam
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)
    dtype: Any = None
    gsde: dict[str, Any] = field(default_factory=dict)


def _is_adam(optimizer_class: Any) -> bool:
    return optimizer_class is optax.adam or (
        isinstance(optimizer_class, type)
        and optimizer_class.__name__ == "Adam"
        and optimizer_class.__module__.startswith("torch")
    )


def parse_on_policy_kwargs(policy_kwargs: dict[str, Any] | None) -> OnPolicyNetSpec:
    """Parse SB3-style ``policy_kwargs`` for PPO and A2C.

    :param policy_kwargs: the user's dict (net_arch, activation_fn, ortho_init, log_std_init, optimizer_class,
        optimizer_kwargs, normalize_images, dtype, and gSDE's full_std / use_expln / squash_output).
    :return: the parsed specification.
    """
    kwargs = dict(policy_kwargs or {})
    net_arch = kwargs.pop("net_arch", None)
    if isinstance(net_arch, list) and net_arch and isinstance(net_arch[0], dict):
        net_arch = net_arch[0]  # SB3 < 1.8 style [dict(pi=..., vf=...)]
    pi_arch, vf_arch = split_net_arch(net_arch, "vf", (64, 64), ())
    dtype = pop_common_kwargs(kwargs)
    gsde = {key: kwargs.pop(key) for key in _GSDE_KEYS if key in kwargs}
    optimizer_class = kwargs.pop("optimizer_class", optax.adam)
    optimizer_kwargs = kwargs.pop("optimizer_kwargs", None)
    if optimizer_kwargs is None:
        # SB3: "Small values to avoid NaN in Adam optimizer".
        optimizer_kwargs = {"eps": 1e-5} if _is_adam(optimizer_class) else {}
    spec = OnPolicyNetSpec(
        pi_arch=pi_arch,
        vf_arch=vf_arch,
        activation_fn=resolve_activation(kwargs.pop("activation_fn", nn.tanh)),
        ortho_init=bool(kwargs.pop("ortho_init", True)),
        log_std_init=float(kwargs.pop("log_std_init", 0.0)),
        normalize_images=bool(kwargs.pop("normalize_images", True)),
        optimizer_class=optimizer_class,
        optimizer_kwargs=dict(optimizer_kwargs),
        dtype=dtype,
        gsde=gsde,
    )
    kwargs.pop("use_sde", None)  # the algorithm's own argument decides
    if kwargs:
        raise SbxFastInputError(f"Unsupported policy_kwargs for PPO and A2C: {sorted(kwargs)}")
    return spec


def build_actor_critic(
    spec: OnPolicyNetSpec, observation_space: gym.Space, action_space: gym.Space, use_sde: bool
) -> tuple[ActorCritic, ActionDistribution, GSDEConfig | None]:
    """The network, the action distribution and gSDE's options of an on-policy model (PPO, A2C).

    :param spec: the parsed ``policy_kwargs``.
    :param observation_space: the observation space (its flat size is gSDE's latent size without hidden layers).
    :param action_space: the action space.
    :param use_sde: gSDE (Box actions only; the actions are not squashed).
    :return: (network, distribution, gSDE's options or None without gSDE).
    """
    dist = make_action_distribution(action_space)
    log_std_shape = (dist.n_outputs,) if dist.kind == "gaussian" else ()
    gsde_config = None
    if use_sde:
        if dist.kind != "gaussian":
            raise SbxFastInputError(f"gSDE (use_sde=True) needs a Box action space, got {action_space}")
        if spec.gsde.get("squash_output", False):
            raise SbxFastInputError("PPO's and A2C's gSDE do not squash actions: remove squash_output from policy_kwargs")
        full_std = bool(spec.gsde.get("full_std", True))
        gsde_config = GSDEConfig(full_std=full_std, use_expln=bool(spec.gsde.get("use_expln", False)))
        latent_dim = spec.pi_arch[-1] if spec.pi_arch else flat_obs_dim(observation_space)
        log_std_shape = (latent_dim, dist.n_outputs if full_std else 1)
    elif spec.gsde.get("squash_output", False):
        raise SbxFastInputError("squash_output=True is only available when using gSDE (use_sde=True)")
    network = ActorCritic(
        pi_arch=spec.pi_arch,
        vf_arch=spec.vf_arch,
        n_outputs=dist.n_outputs,
        activation_fn=spec.activation_fn,
        ortho_init=spec.ortho_init,
        log_std_shape=log_std_shape,
        log_std_init=spec.log_std_init,
        dtype=spec.dtype,
    )
    return network, dist, gsde_config
