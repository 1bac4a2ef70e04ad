"""Many hyperparameter configurations in one compiled program: a population, for tuning on a JAX env.

Members that share every structural hyperparameter run as one program: the device driver's chunk vmapped over
the members (as :func:`sbx_fast.drivers.seeds.train_seeds` vmaps it over seeds), each member with its own values of
the continuous hyperparameters, carried as per-member traced arrays:

- ``learning_rate``: each member's schedule is evaluated on the host for every step, as for a model alone;
- ``gamma``: the discount of the minibatches, traced in the member's spec;
- the core's :meth:`traceable_hyperparameters <sbx_fast.drivers.contract.PopulationCore.traceable_hyperparameters>`
  (the SAC family: ``tau``, ``target_entropy``, ``qf_learning_rate``), traced in its configuration;
- the core's ``STATE_HYPERPARAMETERS`` (the SAC family: ``ent_coef``'s initial or fixed value): each member's own
  state holds them, nothing to trace.

A value equal in all members of a program stays a constant of it: members that differ only in the learning rate
compile train_seeds' program, and a model trained alone (no population) compiles what it always did.

What cannot be vectorized, and why: members that differ in one of these run as separate programs, one group after
the other (``group=True``), or are refused (``group=False``):

- the networks (``policy_kwargs``: net_arch, n_critics, n_quantiles, activation_fn, ...), ``batch_size``,
  ``buffer_size``: arrays of other shapes, and vmap stacks equal shapes only;
- ``learning_starts``, ``train_freq``, ``gradient_steps``, ``policy_delay``: control flow, decided by the step clock
  and the update counter that the members share; per-member values would turn each branch into a select that
  computes both sides (and the loop of gradient steps into the longest member's);
- anything else the program is built from: ``target_update_interval``, ``n_steps``, ``ent_coef`` learned or
  fixed, ``qf_learning_rate`` set or not, ``use_sde``, ``param_resets``, the optimizer, the replay buffer.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.drivers.device_off_policy import OffPolicySpec
from sbx_fast.drivers.seeds import check_prng, train_stacked
from sbx_fast.envs.batched import is_jax_env

__all__ = ["PopulationResult", "group_members", "member_spec", "train_population"]

# Hyperparameters the driver itself carries per member (the core's traceable ones and state ones come on top).
DRIVER_TRACED = ("learning_rate", "gamma")
# What a population sets for all its members: refused inside a member's configuration.
POPULATION_ARGUMENTS = ("seed", "n_envs", "policy", "env")
_SHAPES = "it sets the shapes of arrays in the program, and vmap stacks equal shapes only"
_CONTROL = (
    "it decides control flow through the step clock and update counter the members share (per member, every "
    "branch would become a select computing both sides)"
)
WHY_NOT: dict[str, str] = {
    "policy_kwargs": _SHAPES + " (the networks)",
    "batch_size": _SHAPES + " (the minibatch)",
    "buffer_size": _SHAPES + " (the replay storage)",
    "learning_starts": _CONTROL,
    "train_freq": _CONTROL,
    "gradient_steps": _CONTROL,
    "policy_delay": _CONTROL,
}
_WHY_OTHER = "the compiled program is built from it (a static value, not an array)"


@dataclass
class PopulationResult:
    """What :func:`train_population` returns, in the order of the configurations.

    :param models: one trained model per configuration, each as if trained alone (``predict``, ``save``,
        ``learn(..., reset_num_timesteps=False)``).
    :param configs: the configurations (each merged over the shared keyword arguments).
    :param seeds: each member's seed.
    :param curves: per member, the finished episodes: ``timesteps``, ``ep_returns``, ``ep_lengths`` (numpy).
    :param groups: the members of each compiled program (indices into ``models``), in the order they ran.
    :param traced: per group, the hyperparameters that were traced per member there (the others were equal).
    :param wall_time: seconds of the whole call (the models' construction and compilation included).
    :param group_seconds: wall time of each group's training (its compilation included).
    :param chunk_seconds: per group, the wall time of each compiled chunk (the first includes compilation).
    """

    models: list[Any]
    configs: list[dict[str, Any]]
    seeds: list[int]
    curves: list[dict[str, np.ndarray]]
    groups: list[list[int]]
    traced: list[list[str]]
    wall_time: float
    group_seconds: list[float] = field(default_factory=list)
    chunk_seconds: list[list[float]] = field(default_factory=list)

    def final_returns(self, n_episodes: int = 10) -> list[float]:
        """Each member's mean return over its last ``n_episodes`` finished episodes (NaN where none finished).

        :param n_episodes: how many of the last episodes.
        :return: one value per member.
        """
        return [float(np.mean(c["ep_returns"][-n_episodes:])) if len(c["ep_returns"]) else float("nan") for c in self.curves]


def member_spec(spec: OffPolicySpec, values: Mapping[str, Any]) -> OffPolicySpec:
    """One member's spec: the shared one with the member's traced values (pure; runs while tracing the program).

    :param spec: the spec the members share.
    :param values: name -> the member's value (a traced scalar): ``gamma`` and the core's traceable ones.
    :return: the member's spec.
    """
    if not values:
        return spec
    rest = {k: v for k, v in values.items() if k != "gamma"}
    fns = spec.fns.with_hyperparameters(rest) if rest else spec.fns
    return dataclasses.replace(spec, fns=fns, gamma=values.get("gamma", spec.gamma))


def _traced_values(model: Any) -> dict[str, float]:
    """A model's values of the hyperparameters a population may trace: gamma and its core's traceable ones."""
    values = {"gamma": float(model.gamma)}
    if hasattr(model._fns, "traceable_hyperparameters"):
        values.update(model._fns.traceable_hyperparameters())
    return values


def _frozen(value: Any) -> Hashable:
    """A hashable stand-in of a hyperparameter's value (dicts and lists by content, other unhashables by repr)."""
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _frozen(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    try:
        hash(value)
    except TypeError:
        return repr(value)
    return value


def _program_key(model: Any, config: Mapping[str, Any]) -> tuple[Hashable, Hashable]:
    """What decides a member's program: its structural hyperparameters (the configuration without the traced and
    state ones) and the core's static configuration (e.g. ent_coef learned or fixed)."""
    fns = model._fns
    carried = {*DRIVER_TRACED, *_traced_values(model), *getattr(fns, "STATE_HYPERPARAMETERS", ())}
    structural = tuple(sorted((k, _frozen(v)) for k, v in config.items() if k not in carried))
    core = fns.static_hyperparameters() if hasattr(fns, "static_hyperparameters") else None
    return structural, core


def group_members(models: Sequence[Any], configs: Sequence[Mapping[str, Any]]) -> list[list[int]]:
    """The members that can share one program, in order of their first member.

    :param models: the members' models.
    :param configs: their configurations.
    :return: lists of indices.
    """
    groups: dict[Any, list[int]] = {}
    for i, (model, config) in enumerate(zip(models, configs, strict=True)):
        groups.setdefault(_program_key(model, config), []).append(i)
    return list(groups.values())


def _why_apart(models: Sequence[Any], configs: Sequence[Mapping[str, Any]], a: int, b: int) -> str:
    """The error for two members that cannot share a program: the hyperparameter that differs and why."""
    (struct_a, core_a), (struct_b, core_b) = _program_key(models[a], configs[a]), _program_key(models[b], configs[b])
    da, db = dict(struct_a), dict(struct_b)
    for name in sorted(set(da) | set(db)):
        if da.get(name, "<default>") != db.get(name, "<default>"):
            shown = (configs[a].get(name, "<default>"), configs[b].get(name, "<default>"))
            why = WHY_NOT.get(name, _WHY_OTHER)
            return (
                f"{name} differs between population members {a} and {b} ({shown[0]!r} vs {shown[1]!r}) and cannot be "
                f"vectorized: {why}. Give the members the same {name}, or pass group=True to train one program per group"
            )
    return (
        f"population members {a} and {b} differ in the algorithm's static configuration ({core_a!r} vs {core_b!r}; "
        "e.g. ent_coef learned in one and fixed in the other), which cannot be vectorized: "
        f"{_WHY_OTHER}. Pass group=True to train one program per group"
    )


def train_population(
    algorithm: type,
    env: Any,
    configs: Sequence[Mapping[str, Any]],
    total_timesteps: int,
    seed: int | Sequence[int] = 0,
    policy: str = "MlpPolicy",
    n_envs: int = 1,
    chunk_steps: int | None = None,
    group: bool = True,
    shard: bool = True,
    **kwargs: Any,
) -> PopulationResult:
    """Train one model per configuration, the members that share their structure in one compiled program each.

    Each member gets what ``algorithm(policy, env, n_envs=n_envs, seed=its_seed, **kwargs, **config)
    .learn(total_timesteps)`` gives it alone (same keys, warm-up and updates; the floating-point results may differ
    in the last bits, where XLA batches a matrix product differently or a traced value rounds ``1 - tau`` in float32).
    The continuous hyperparameters (learning_rate, gamma, and for the SAC family tau, target_entropy,
    qf_learning_rate and ent_coef's value) may differ within a program; see the module docstring for the rest.
    Callbacks and the logger are not run; the learning curves come back instead.

    :param algorithm: SAC, TQC, DroQ or CrossQ.
    :param env: a JAX env (:class:`sbx_fast.envs.jax_env.JaxEnv`).
    :param configs: one dict of constructor arguments per member (over ``kwargs``).
    :param total_timesteps: env steps per member (over its n_envs worlds).
    :param seed: one seed for every member (the configurations then see the same random streams), or one per member.
    :param policy: the policy name.
    :param n_envs: worlds per member.
    :param chunk_steps: vec-env steps per compiled chunk (default: as ``learn()`` chooses).
    :param group: run members that differ in a structural hyperparameter as separate programs (False: refuse them,
        with the hyperparameter and why).
    :param shard: split each program's members across the devices when there are several.
    :param kwargs: constructor arguments shared by every member.
    :return: the models, their curves and how they were grouped.
    """
    start_time = time.time()
    configs = [{**kwargs, **dict(c)} for c in configs]
    if not configs:
        raise SbxFastInputError("train_population needs at least one configuration")
    for i, config in enumerate(configs):
        shared = [k for k in POPULATION_ARGUMENTS if k in config]
        if shared:
            raise SbxFastInputError(
                f"configuration {i} sets {', '.join(shared)}: the population sets those for all members "
                "(pass seed=, n_envs=, policy= and env to train_population)"
            )
    seeds = [int(seed)] * len(configs) if isinstance(seed, (int, np.integer)) else [int(s) for s in seed]
    if len(seeds) != len(configs):
        raise SbxFastInputError(f"{len(seeds)} seeds for {len(configs)} configurations: give one seed, or one per member")
    if not is_jax_env(env):
        raise SbxFastInputError(f"train_population needs a JAX env (sbx_fast.envs.jax_env.JaxEnv), got {type(env).__name__}")
    check_prng()
    models = [algorithm(policy, env, n_envs=n_envs, seed=s, **c) for s, c in zip(seeds, configs, strict=True)]
    groups = group_members(models, configs)
    if not group and len(groups) > 1:
        raise SbxFastInputError(_why_apart(models, configs, groups[0][0], groups[1][0]))
    curves: list[dict[str, np.ndarray]] = [{} for _ in models]
    traced, group_seconds, chunk_seconds = [], [], []
    for members in groups:
        values = [_traced_values(models[i]) for i in members]
        varying = [name for name in values[0] if len({v[name] for v in values}) > 1]
        per_member = {name: np.array([v[name] for v in values], np.float32) for name in varying}
        lrs = {float(models[i].lr_schedule(1.0)) for i in members}
        traced.append((["learning_rate"] if len(lrs) > 1 else []) + varying)
        group_start = time.perf_counter()
        run = train_stacked(
            [models[i] for i in members], env, total_timesteps, chunk_steps, shard, population=(member_spec, per_member)
        )
        group_seconds.append(time.perf_counter() - group_start)
        chunk_seconds.append(run.chunk_seconds)
        for i, curve in zip(members, run.curves, strict=True):
            curves[i] = curve
    return PopulationResult(
        models, configs, seeds, curves, groups, traced, time.time() - start_time, group_seconds, chunk_seconds
    )
