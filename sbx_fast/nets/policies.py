"""From SB3's ``policy`` / ``policy_kwargs`` to flax modules and optax optimizers.

``policy_kwargs`` written for Stable-Baselines3 keep working: ``net_arch`` as a list or
``dict(pi=..., qf=...)``, ``activation_fn`` as a flax/jax function, a name ("relu"), or a PyTorch
activation class (translated by name, without importing torch), ``optimizer_class`` as an optax
optimizer or a PyTorch optimizer class (translated by name). An option we do not support is an
error that names it, never silently ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from sbx_fast.common.errors import SbxFastInputError, is_int
from sbx_fast.nets.distributions import LOG_STD_MAX, LOG_STD_MIN
from sbx_fast.nets.gsde import init_log_std
from sbx_fast.nets.mlp import MLP, Linear

_ACTIVATIONS: dict[str, Callable] = {
    "relu": nn.relu,
    "tanh": nn.tanh,
    "elu": nn.elu,
    "gelu": nn.gelu,
    "leaky_relu": nn.leaky_relu,
    "leakyrelu": nn.leaky_relu,
    "silu": nn.silu,
    "swish": nn.silu,
    "sigmoid": nn.sigmoid,
    "softplus": nn.softplus,
    "selu": nn.selu,
    "celu": nn.celu,
    "mish": lambda x: x * jnp.tanh(jax.nn.softplus(x)),
    "identity": lambda x: x,
}


def resolve_activation(activation_fn: Any) -> Callable[[jax.Array], jax.Array]:
    """Accept a jax/flax function, a name, or a PyTorch activation class (matched by class name).

    :param activation_fn: the user's activation.
    :return: a jax function.
    """
    if isinstance(activation_fn, str):
        name = activation_fn.lower()
    elif isinstance(activation_fn, type):
        # A class such as torch.nn.ReLU: translate by name, without importing torch.
        name = activation_fn.__name__.lower()
    elif callable(activation_fn):
        return activation_fn
    else:
        name = repr(activation_fn)
    if name not in _ACTIVATIONS:
        raise SbxFastInputError(
            f"Unknown activation_fn {activation_fn!r}: pass a jax function (e.g. flax.linen.relu) "
            f"or one of {sorted(_ACTIVATIONS)}"
        )
    return _ACTIVATIONS[name]


def _torch_optimizer(name: str, kwargs: dict[str, Any]) -> tuple[Callable, dict[str, Any]]:
    kwargs = dict(kwargs)
    out: dict[str, Any] = {}
    if "betas" in kwargs:
        out["b1"], out["b2"] = kwargs.pop("betas")
    if "eps" in kwargs:
        out["eps"] = kwargs.pop("eps")
    if name == "adam":
        if kwargs.pop("weight_decay", 0.0):
            raise SbxFastInputError("Adam with weight_decay (L2 in the gradient) is not supported: use AdamW")
        factory = optax.adam
    elif name == "adamw":
        out["weight_decay"] = kwargs.pop("weight_decay", 0.01)
        factory = optax.adamw
    elif name == "rmsprop":
        # torch: square average from 0, eps added outside the square root: optax's initial_scale 0, eps_in_sqrt False.
        if kwargs.pop("weight_decay", 0.0):
            raise SbxFastInputError("RMSprop with weight_decay (L2 in the gradient) is not supported")
        out["decay"] = kwargs.pop("alpha", 0.99)
        out.setdefault("eps", 1e-8)
        out["eps_in_sqrt"] = False
        out["momentum"] = kwargs.pop("momentum", 0.0) or None
        out["centered"] = kwargs.pop("centered", False)
        factory = optax.rmsprop
    elif name == "sgd":
        out["momentum"] = kwargs.pop("momentum", 0.0) or None
        out["nesterov"] = kwargs.pop("nesterov", False)
        factory = optax.sgd
    else:
        raise SbxFastInputError(f"PyTorch optimizer {name!r} has no translation: pass an optax optimizer such as optax.adam")
    kwargs.pop("lr", None)
    if kwargs:
        raise SbxFastInputError(f"optimizer_kwargs {sorted(kwargs)} are not supported for {name}")
    return factory, out


def make_optimizer(
    optimizer_class: Any, optimizer_kwargs: dict[str, Any] | None, learning_rate: float
) -> optax.GradientTransformation:
    """An optax optimizer whose learning rate is a state entry, so a schedule changes it without a recompile.

    :param optimizer_class: an optax optimizer factory (``optax.adam``) or a PyTorch optimizer class.
    :param optimizer_kwargs: its keyword arguments (PyTorch names are translated).
    :param learning_rate: the initial learning rate.
    :return: the optimizer.
    """
    kwargs = dict(optimizer_kwargs or {})
    if isinstance(optimizer_class, type) and optimizer_class.__module__.startswith("torch"):
        optimizer_class, kwargs = _torch_optimizer(optimizer_class.__name__.lower(), kwargs)
    if not callable(optimizer_class):
        raise SbxFastInputError(
            f"optimizer_class must be an optax optimizer factory such as optax.adam, got {optimizer_class!r}"
        )
    return optax.inject_hyperparams(optimizer_class)(learning_rate=learning_rate, **kwargs)


def set_learning_rate(opt_state: Any, learning_rate: jax.Array) -> Any:
    """Replace the learning rate held in an ``inject_hyperparams`` optimizer state (pure).

    :param opt_state: the optimizer state.
    :param learning_rate: the new learning rate (traced).
    :return: the new optimizer state.
    """
    hyperparams = dict(opt_state.hyperparams)
    hyperparams["learning_rate"] = jnp.asarray(learning_rate, dtype=jnp.asarray(hyperparams["learning_rate"]).dtype)
    return opt_state._replace(hyperparams=hyperparams)


class GSDEHead(nn.Module):
    """The gSDE output of the SAC family's actors (SB3's ``Actor`` with ``use_sde=True``): the Gaussian's mean,
    clipped to [-clip_mean, clip_mean] (SB3's hard tanh), the state-independent ``log_std`` parameter of the
    exploration matrix, and the features ``latent_sde`` the noise is linear in (the last hidden layer).

    :param action_dim: number of action dimensions.
    :param log_std_init: initial value of log_std.
    :param full_std: log_std of shape (latent_dim, action_dim) if True, else (latent_dim, 1).
    :param clip_mean: bound of the mean (0: no clipping).
    :param dtype: computation dtype of the mean's matmul.
    """

    action_dim: int
    log_std_init: float = -3.0
    full_std: bool = True
    clip_mean: float = 2.0
    dtype: Any = None

    @nn.compact
    def __call__(self, latent: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        mean = Linear(self.action_dim, dtype=self.dtype)(latent).astype(jnp.float32)
        if self.clip_mean > 0.0:
            mean = jnp.clip(mean, -self.clip_mean, self.clip_mean)
        latent_dim = latent.shape[-1]
        log_std = self.param("log_std", lambda _: init_log_std(latent_dim, self.action_dim, self.log_std_init, self.full_std))
        return mean, log_std, latent.astype(jnp.float32)


def gsde_log_std(actor_variables: Any) -> jax.Array:
    """The log_std parameter of a gSDE actor (its :class:`GSDEHead` is named "gsde").

    :param actor_variables: the actor's flax variables.
    :return: log_std, shape (latent_dim, action_dim) or (latent_dim, 1).
    """
    return actor_variables["params"]["gsde"]["log_std"]


class SquashedGaussianFields(nn.Module):
    """The configuration of the SAC family's squashed-Gaussian actors (:class:`SquashedGaussianActor`, and SimBa's and
    CrossQ's), and their output layers (:meth:`gaussian_head`).

    :param net_arch: hidden layer sizes (SimBa: one width per residual block).
    :param action_dim: number of action dimensions.
    :param activation_fn: activation after each hidden layer.
    :param dtype: computation dtype of the matmuls.
    :param use_sde: return (mean, log_std, latent_sde) of gSDE instead of (mean, log_std) (see :class:`GSDEHead`).
    :param log_std_init: gSDE's initial log_std.
    :param full_std: gSDE's std per (feature, action) pair (True) or per feature.
    :param clip_mean: gSDE's bound of the mean (0: none).
    """

    net_arch: Sequence[int]
    action_dim: int
    activation_fn: Callable = nn.relu
    dtype: Any = None
    use_sde: bool = False
    log_std_init: float = -3.0
    full_std: bool = True
    clip_mean: float = 2.0

    def gaussian_head(self, latent: jax.Array, dense: Callable[[str], nn.Module] | None = None) -> tuple[jax.Array, ...]:
        """The actor's output on its last hidden layer, built in the actor's compact ``__call__``: with ``use_sde``
        a :class:`GSDEHead` named "gsde", else the Gaussian's mean and its log standard deviation, clipped.

        :param latent: the last hidden layer, shape (batch, latent_dim).
        :param dense: the output layer of a name ("mean", "log_std"); None: :class:`Linear` layers named by flax.
        :return: (mean, log_std), each (batch, action_dim); with ``use_sde``, (mean, log_std, latent_sde).
        """
        if self.use_sde:
            return GSDEHead(self.action_dim, self.log_std_init, self.full_std, self.clip_mean, self.dtype, name="gsde")(latent)
        make = dense or (lambda _: Linear(self.action_dim, dtype=self.dtype))
        mean = make("mean")(latent)
        log_std = make("log_std")(latent)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class SquashedGaussianActor(SquashedGaussianFields):
    """The SAC family's actor: an MLP, then the mean and the (clipped) log standard deviation of a Gaussian that is
    squashed by tanh; with ``use_sde``, a :class:`GSDEHead` instead (the fields are :class:`SquashedGaussianFields`')."""

    @nn.compact
    def __call__(self, features: jax.Array) -> tuple[jax.Array, ...]:
        """The Gaussian's parameters (see :meth:`SquashedGaussianFields.gaussian_head`) of a batch of features."""
        return self.gaussian_head(MLP(self.net_arch, self.activation_fn, dtype=self.dtype)(features))


class DeterministicActor(nn.Module):
    """TD3's and DDPG's actor (SB3's ``td3.policies.Actor``): an MLP, one linear output per action dimension, tanh.

    :param net_arch: hidden layer sizes.
    :param action_dim: number of action dimensions.
    :param activation_fn: activation after each hidden layer.
    :param dtype: computation dtype of the matmuls (the output is float32).
    """

    net_arch: Sequence[int]
    action_dim: int
    activation_fn: Callable = nn.relu
    dtype: Any = None

    @nn.compact
    def __call__(self, features: jax.Array) -> jax.Array:
        """Actions in [-1, 1], shape (batch, action_dim)."""
        latent = MLP(self.net_arch, self.activation_fn, dtype=self.dtype)(features)
        return jnp.tanh(Linear(self.action_dim, dtype=self.dtype)(latent).astype(jnp.float32))


_DTYPES = {None: None, "float32": None, "bfloat16": jnp.bfloat16, "bf16": jnp.bfloat16}


@dataclass(frozen=True)
class OffPolicyNetSpec:
    """The parsed ``policy_kwargs`` of the SAC family.

    :param pi_arch: actor hidden layers.
    :param qf_arch: critic hidden layers.
    :param activation_fn: activation function.
    :param n_critics: number of critics in the ensemble.
    :param normalize_images: divide image observations by 255.
    :param optimizer_class: optax optimizer factory or PyTorch optimizer class.
    :param optimizer_kwargs: its keyword arguments.
    :param log_std_init: initial log std of gSDE's exploration matrix (SB3's SAC default -3).
    :param dtype: matmul dtype (None = float32; "bfloat16" for bf16 matmuls).
    :param extra: algorithm-specific keys passed through.
    :param use_sde: build gSDE actors (the algorithm's ``use_sde``).
    :param use_expln: gSDE's expln instead of exp for the std.
    :param full_std: gSDE's std per (feature, action) pair (True) or per feature.
    :param clip_mean: gSDE's bound of the actor's mean (SB3's hard tanh; 0: none).
    """

    pi_arch: tuple[int, ...]
    qf_arch: tuple[int, ...]
    activation_fn: Callable
    n_critics: int = 2
    normalize_images: bool = True
    optimizer_class: Any = optax.adam
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)
    log_std_init: float = -3.0
    dtype: Any = None
    extra: dict[str, Any] = field(default_factory=dict)
    use_sde: bool = False
    use_expln: bool = False
    full_std: bool = True
    clip_mean: float = 2.0

    def actor_sde_kwargs(self) -> dict[str, Any]:
        """The gSDE fields of the actor modules."""
        return dict(use_sde=self.use_sde, log_std_init=self.log_std_init, full_std=self.full_std, clip_mean=self.clip_mean)


_IGNORED_SB3_KEYS = ("share_features_extractor", "features_extractor_kwargs")


def split_net_arch(
    net_arch: Any, other: str, default: tuple[int, ...], missing: tuple[int, ...]
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The actor's and the other network's hidden layers from SB3's ``net_arch``: one list for both, or
    ``dict(pi=[...], <other>=[...])``.

    :param net_arch: the user's value (None: ``default`` for both).
    :param other: the dict key of the other network ("qf" or "vf").
    :param default: the layers of both networks without a ``net_arch``.
    :param missing: the layers of a network the dict leaves out.
    :return: (the actor's layers, the other network's layers), positive ints.
    """
    if net_arch is None:
        archs = (default, default)
    elif isinstance(net_arch, dict):
        unknown = set(net_arch) - {"pi", other}
        if unknown:
            raise SbxFastInputError(f"net_arch dict keys must be 'pi' and '{other}', got unknown keys {sorted(unknown)}")
        archs = (tuple(net_arch.get("pi", missing)), tuple(net_arch.get(other, missing)))
    elif isinstance(net_arch, (list, tuple)):
        archs = (tuple(net_arch), tuple(net_arch))
    else:
        raise SbxFastInputError(f"net_arch must be a list of layer sizes or dict(pi=[...], {other}=[...]), got {net_arch!r}")
    for arch in archs:
        if not all(is_int(n) and n > 0 for n in arch):
            raise SbxFastInputError(f"net_arch layer sizes must be positive ints, got {list(arch)}")
    return tuple(int(n) for n in archs[0]), tuple(int(n) for n in archs[1])


def pop_common_kwargs(kwargs: dict[str, Any]) -> Any:
    """Take what every algorithm reads alike from ``policy_kwargs``: ``features_extractor_class`` (SB3's flattening
    extractors only), the SB3 keys that change nothing here, and ``dtype``.

    :param kwargs: a copy of the user's dict, from which those keys are removed.
    :return: the matmul dtype (None: float32).
    """
    extractor = kwargs.pop("features_extractor_class", None)
    if extractor is not None and getattr(extractor, "__name__", "") not in ("FlattenExtractor", "CombinedExtractor"):
        raise SbxFastInputError(
            f"features_extractor_class={extractor!r} is not supported: sbx_fast's MLP policies flatten observations"
        )
    for key in _IGNORED_SB3_KEYS:
        kwargs.pop(key, None)
    dtype_name = kwargs.pop("dtype", None)
    if dtype_name not in _DTYPES:
        raise SbxFastInputError(f"policy_kwargs dtype must be one of {[k for k in _DTYPES if k]}, got {dtype_name!r}")
    return _DTYPES[dtype_name]


def parse_off_policy_kwargs(
    policy_kwargs: dict[str, Any] | None, extra_keys: Sequence[str] = (), use_sde: bool = False
) -> OffPolicyNetSpec:
    """Parse SB3-style ``policy_kwargs`` for SAC-family algorithms.

    gSDE's options (``log_std_init``, ``use_expln``, ``full_std``, ``clip_mean``) are accepted with or without
    ``use_sde``, as SB3 does; a ``use_sde`` key is overridden by the algorithm's argument, as in SB3.

    :param policy_kwargs: the user's dict.
    :param extra_keys: algorithm-specific keys that are passed through in ``spec.extra``.
    :param use_sde: the algorithm's ``use_sde``.
    :return: the parsed specification.
    """
    kwargs = dict(policy_kwargs or {})
    pi_arch, qf_arch = split_net_arch(kwargs.pop("net_arch", None), "qf", (256, 256), (256, 256))
    dtype = pop_common_kwargs(kwargs)
    kwargs.pop("use_sde", None)
    if "sde_net_arch" in kwargs:
        raise SbxFastInputError("policy_kwargs sde_net_arch is not supported (SB3 removed it): gSDE uses the actor's features")
    extra = {key: kwargs.pop(key) for key in extra_keys if key in kwargs}
    spec = OffPolicyNetSpec(
        pi_arch=pi_arch,
        qf_arch=qf_arch,
        activation_fn=resolve_activation(kwargs.pop("activation_fn", nn.relu)),
        n_critics=int(kwargs.pop("n_critics", 2)),
        normalize_images=bool(kwargs.pop("normalize_images", True)),
        optimizer_class=kwargs.pop("optimizer_class", optax.adam),
        optimizer_kwargs=dict(kwargs.pop("optimizer_kwargs", None) or {}),
        log_std_init=float(kwargs.pop("log_std_init", -3.0)),
        dtype=dtype,
        extra=extra,
        use_sde=bool(use_sde),
        use_expln=bool(kwargs.pop("use_expln", False)),
        full_std=bool(kwargs.pop("full_std", True)),
        clip_mean=float(kwargs.pop("clip_mean", 2.0)),
    )
    if kwargs:
        raise SbxFastInputError(f"Unsupported policy_kwargs: {sorted(kwargs)}")
    if spec.n_critics < 1:
        raise SbxFastInputError(f"n_critics must be >= 1, got {spec.n_critics}")
    return spec
