"""The acting part of sbx_fast's flax networks as a list of layers and an action head, for the exported policy
(:mod:`sbx_fast.common.export`, format in :mod:`sbx_fast.deploy.policy_file`).

Each network is read from its flax module (the hyperparameters) and its variables (the arrays), by the names flax
gives the submodules; one function per actor class: the SAC family's squashed Gaussian actor, CrossQ's
BatchRenorm actor (evaluation mode: the running statistics, folded into one per-feature affine map), TD3's
deterministic actor, DQN's Q-network and PPO's / A2C's actor-critic (its policy half).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.deploy.policy_file import ACTIVATIONS
from sbx_fast.nets import gsde
from sbx_fast.nets.actor_critic import ActorCritic
from sbx_fast.nets.batch_renorm import BRNSquashedGaussianActor
from sbx_fast.nets.mlp import DiscreteQNetwork
from sbx_fast.nets.policies import DeterministicActor, SquashedGaussianActor, resolve_activation

__all__ = ["ArrayTable", "ActorProgram", "actor_program", "activation_name"]


@dataclass
class ArrayTable:
    """The arrays of an exported policy, each under a generated name."""

    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    def add(self, prefix: str, value: Any, dtype: Any = np.float32) -> str:
        """Store ``value`` (cast to ``dtype``) and return its name.

        :param prefix: the start of the name (a counter is appended).
        :param value: an array (numpy or JAX).
        :param dtype: the stored dtype.
        """
        name = f"{prefix}_{len(self.arrays)}"
        self.arrays[name] = np.asarray(value, dtype=dtype)
        return name

    def dense(self, params: dict[str, Any], prefix: str) -> dict[str, str]:
        """A dense layer's spec from flax's ``{"kernel", "bias"}``."""
        weight, bias = self.add(f"{prefix}_w", params["kernel"]), self.add(f"{prefix}_b", params["bias"])
        return {"op": "dense", "weight": weight, "bias": bias}


@dataclass
class ActorProgram:
    """What a network computes when acting: ``layers`` (features -> latent), the ``head`` (latent -> actions in the
    policy's space) and, for sampling, the noise the head reads (None where the network has no distribution)."""

    layers: list[dict[str, Any]]
    head: dict[str, Any]
    noise: dict[str, Any] | None


def activation_name(fn: Callable) -> str:
    """The name of one of sbx_fast's activations (``policy_kwargs``' ``activation_fn``, resolved).

    :param fn: the function the network applies.
    :return: its name in :data:`sbx_fast.deploy.policy_file.ACTIVATIONS`.
    """
    import jax
    import jax.numpy as jnp

    for name in ACTIVATIONS:
        if fn is resolve_activation(name):
            return name
    aliases = {jnp.tanh: "tanh", jax.nn.relu: "relu", jax.nn.sigmoid: "sigmoid", jax.nn.silu: "silu", jax.nn.swish: "silu"}
    if fn in aliases:
        return aliases[fn]
    raise SbxFastInputError(
        f"activation_fn {fn!r} cannot be exported: the exported runtimes know {list(ACTIVATIONS)}; train with one of "
        "them (policy_kwargs=dict(activation_fn='relu'), a name or flax.linen's function)"
    )


def _mlp_layers(table: ArrayTable, mlp: dict[str, Any] | None, n_layers: int, activation: str) -> list[dict[str, Any]]:
    """Dense -> activation for each hidden layer of an ``MLP`` (its params ``Linear_i``; None without layers)."""
    layers: list[dict[str, Any]] = []
    for i in range(n_layers):
        layers += [table.dense(mlp[f"Linear_{i}"], f"hidden{i}"), {"op": "activation", "fn": activation}]
    return layers


def _brn_affine(table: ArrayTable, params: dict[str, Any], stats: dict[str, Any], epsilon: float) -> dict[str, Any]:
    """BatchRenorm in evaluation mode, (x - mean) / sqrt(var + eps) * scale + bias, as x * a + b."""
    var, mean = np.asarray(stats["var"], np.float32), np.asarray(stats["mean"], np.float32)
    multiplier = np.asarray(params["scale"], np.float32) / np.sqrt(var + np.float32(epsilon))
    shift = np.asarray(params["bias"], np.float32) - mean * multiplier
    return {"op": "affine", "scale": table.add("brn_scale", multiplier), "shift": table.add("brn_shift", shift)}


def _squashed_gaussian_head(
    table: ArrayTable, params: dict[str, Any], mean_name: str, module: Any, sde: Any, deterministic: bool
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The SAC family's head: tanh(mean) (gSDE: the mean clipped first); sampled, tanh(mean + std * noise) with the
    state-dependent log std (clipped to [-20, 2]) or gSDE's noise ``latent @ (sigma * N(0, 1))``."""
    action_dim = int(module.action_dim)
    if module.use_sde:
        head_params = params["gsde"]
        head = {"kind": "squashed_gaussian", "mean": table.dense(head_params["Linear_0"], "mean")}
        head["clip_mean"] = float(module.clip_mean) if module.clip_mean > 0 else None
        if deterministic:
            return head, None
        std = gsde.get_std(head_params["log_std"], action_dim, sde.full_std, sde.use_expln, sde.epsilon)
        head["sde_std"] = table.add("sde_std", std)
        return head, {"distribution": "normal", "shape": [int(n) for n in std.shape], "held": True}
    head = {"kind": "squashed_gaussian", "mean": table.dense(params[mean_name], "mean"), "clip_mean": None}
    if deterministic:
        return head, None
    next_name = f"Linear_{int(mean_name.split('_')[1]) + 1}"
    head["log_std"] = table.dense(params[next_name], "log_std")
    return head, {"distribution": "normal", "shape": [action_dim], "held": False}


def _sac_actor(table: ArrayTable, module: SquashedGaussianActor, variables: Any, sde: Any, det: bool) -> ActorProgram:
    params = variables["params"]
    act = activation_name(module.activation_fn)
    layers = _mlp_layers(table, params.get("MLP_0"), len(module.net_arch), act)
    head, noise = _squashed_gaussian_head(table, params, "Linear_0", module, sde, det)
    return ActorProgram(layers, head, noise)


def _crossq_actor(table: ArrayTable, module: BRNSquashedGaussianActor, variables: Any, sde: Any, det: bool) -> ActorProgram:
    params, stats = variables["params"], variables.get("batch_stats", {})
    act = activation_name(module.activation_fn)
    layers: list[dict[str, Any]] = []
    n_brn = 0

    def brn() -> None:
        nonlocal n_brn
        if module.brn is not None:
            name = f"BatchRenorm_{n_brn}"
            layers.append(_brn_affine(table, params[name], stats[name], module.brn.epsilon))
            n_brn += 1

    for i in range(len(module.net_arch)):
        brn()
        layers += [table.dense(params[f"Linear_{i}"], f"hidden{i}"), {"op": "activation", "fn": act}]
    if module.net_arch:
        brn()
    head, noise = _squashed_gaussian_head(table, params, f"Linear_{len(module.net_arch)}", module, sde, det)
    return ActorProgram(layers, head, noise)


def _td3_actor(table: ArrayTable, module: DeterministicActor, variables: Any) -> ActorProgram:
    params = variables["params"]
    layers = _mlp_layers(table, params.get("MLP_0"), len(module.net_arch), activation_name(module.activation_fn))
    return ActorProgram(layers, {"kind": "tanh", "mean": table.dense(params["Linear_0"], "mean"), "clip_mean": None}, None)


def _q_network(table: ArrayTable, module: DiscreteQNetwork, variables: Any) -> ActorProgram:
    params = variables["params"]
    layers = _mlp_layers(table, params.get("MLP_0"), len(module.net_arch), activation_name(module.activation_fn))
    return ActorProgram(layers, {"kind": "categorical", "mean": table.dense(params["Linear_0"], "q")}, None)


_PPO_HEADS = {"gaussian": "gaussian", "categorical": "categorical", "multi_categorical": "multi_categorical"}
_PPO_NOISE = {"gaussian": "normal", "categorical": "gumbel", "multi_categorical": "gumbel", "bernoulli": "logistic"}


def _actor_critic(table: ArrayTable, module: ActorCritic, variables: Any, fns: Any, det: bool) -> ActorProgram:
    params = variables["params"]
    act = activation_name(module.activation_fn)
    layers: list[dict[str, Any]] = []
    for i in range(len(module.pi_arch)):
        layers += [table.dense(params[f"pi_layers_{i}"], f"hidden{i}"), {"op": "activation", "fn": act}]
    dist = fns.dist
    head: dict[str, Any] = {"kind": _PPO_HEADS.get(dist.kind, "bernoulli"), "mean": table.dense(params["action_net"], "out")}
    if dist.kind == "multi_categorical":
        head["nvec"] = [int(n) for n in dist.nvec]
    if det:
        return ActorProgram(layers, head, None)
    if fns.gsde is not None:
        cfg = fns.gsde
        std = gsde.get_std(params["log_std"], dist.n_outputs, cfg.full_std, cfg.use_expln, cfg.epsilon)
        head["sde_std"] = table.add("sde_std", std)
        return ActorProgram(layers, head, {"distribution": "normal", "shape": [int(n) for n in std.shape], "held": True})
    if dist.kind == "gaussian":
        head["log_std"] = {"param": table.add("log_std", params["log_std"])}
    return ActorProgram(layers, head, {"distribution": _PPO_NOISE[dist.kind], "shape": [dist.n_outputs], "held": False})


def actor_program(model: Any, deterministic: bool, table: ArrayTable) -> ActorProgram:
    """The acting network of ``model`` (an sbx_fast algorithm) as layers, a head and the noise.

    :param model: the model (its compiled functions ``model._fns`` and its state).
    :param deterministic: the mode only (True), or the sampling policy.
    :param table: where the arrays go (the program names them).
    :return: the program.
    """
    fns = model._fns
    if isinstance(getattr(fns, "network", None), ActorCritic):  # PPO, A2C
        return _actor_critic(table, fns.network, model.state.policy.params, fns, deterministic)
    module = getattr(fns, "q_net", None) if hasattr(fns, "q_net") else getattr(fns, "actor", None)
    variables = fns.actor_variables(model.state)
    if isinstance(module, (DiscreteQNetwork, DeterministicActor)):
        if not deterministic:
            raise SbxFastInputError(
                f"{model.algo_name}'s policy is deterministic (its exploration, "
                f"{'epsilon-greedy' if isinstance(module, DiscreteQNetwork) else 'action_noise'}, is not part of the "
                "policy): export it with deterministic=True"
            )
        if isinstance(module, DiscreteQNetwork):
            return _q_network(table, module, variables)
        return _td3_actor(table, module, variables)
    sde = getattr(fns, "sde", None)
    if isinstance(module, BRNSquashedGaussianActor):
        return _crossq_actor(table, module, variables, sde, deterministic)
    if isinstance(module, SquashedGaussianActor):
        return _sac_actor(table, module, variables, sde, deterministic)
    raise SbxFastInputError(f"{model.algo_name}'s network {type(module).__name__} has no exporter")
