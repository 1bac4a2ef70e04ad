"""Many seeds in one program: the device driver's chunk (:mod:`sbx_fast.drivers.device_off_policy`), vmapped over seeds.

Everything that decides control flow (the step clock, the ring position, the update counter) is shared by the
seeds and never vmapped, so warm-up, train_freq and policy_delay stay real branches (see device_off_policy.py's docstring);
with several devices the seed axis is sharded across them.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.drivers.device_off_policy import (
    Clock,
    chunk_steps_for,
    fresh_carry,
    make_spec,
    off_policy_chunk,
    run_for,
    shared_axes,
)
from sbx_fast.drivers.schedule import learning_rates_after
from sbx_fast.envs.batched import BatchedJaxEnv

__all__ = ["SeedsResult", "StackedRun", "check_prng", "stack_seeds", "train_seeds", "train_stacked", "unstack_seed"]


@dataclass
class SeedsResult:
    """What :func:`train_seeds` returns.

    :param models: one trained model per seed, each as if trained alone (it can ``predict``, ``save`` and
        continue with ``learn(..., reset_num_timesteps=False)``).
    :param seeds: the seeds, in the order of ``models``.
    :param curves: per seed, the finished episodes: ``timesteps`` (env steps at the episode's end),
        ``ep_returns`` and ``ep_lengths``, numpy arrays in the order the episodes ended.
    :param wall_time: seconds the training took (compilation included).
    :param chunk_seconds: wall time of each compiled chunk, its records fetched (the first includes compilation).
    :param chunk_steps: vec-env steps of each chunk.
    """

    models: list[Any]
    seeds: list[int]
    curves: list[dict[str, np.ndarray]]
    wall_time: float
    chunk_seconds: list[float] = field(default_factory=list)
    chunk_steps: list[int] = field(default_factory=list)


def _leaves_with_axes(axes: Any, tree: Any) -> tuple[list, list, Any]:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    # one axis per leaf of ``tree``: a None subtree of the tree (e.g. no HER index) has no leaf, and no axis
    axis_leaves = treedef.flatten_up_to(axes)
    return axis_leaves, leaves, treedef


def stack_seeds(axes: Any, trees: list[Any]) -> Any:
    """Stack per-seed pytrees along a new leading axis, except the leaves whose axis is None (taken from the first).

    :param axes: the axes (as :func:`shared_axes` returns them).
    :param trees: one pytree per seed.
    :return: the stacked pytree.
    """
    axis_leaves, _, treedef = _leaves_with_axes(axes, trees[0])
    per_seed = [jax.tree_util.tree_leaves(t) for t in trees]
    stacked = [jnp.stack([p[i] for p in per_seed]) if ax == 0 else per_seed[0][i] for i, ax in enumerate(axis_leaves)]
    return jax.tree_util.tree_unflatten(treedef, stacked)


def unstack_seed(axes: Any, stacked: Any, index: int) -> Any:
    """One seed's pytree out of a stacked one (the inverse of :func:`stack_seeds`).

    :param axes: the axes.
    :param stacked: the stacked pytree.
    :param index: the seed's position.
    :return: that seed's pytree.
    """
    axis_leaves, leaves, treedef = _leaves_with_axes(axes, stacked)
    return jax.tree_util.tree_unflatten(
        treedef, [x[index] if ax == 0 else x for x, ax in zip(leaves, axis_leaves, strict=True)]
    )


def _seed_sharding(axes: Any, tree: Any, n_seeds: int) -> Any:
    """Shardings placing the seed axis across the devices (the largest count that divides the seeds), or None."""
    n_devices = max(d for d in range(1, jax.device_count() + 1) if n_seeds % d == 0)
    if n_devices == 1:
        return None
    mesh = jax.sharding.Mesh(np.array(jax.devices()[:n_devices]), ("seeds",))
    split = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("seeds"))
    replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    axis_leaves, _, treedef = _leaves_with_axes(axes, tree)
    return jax.tree_util.tree_unflatten(treedef, [split if ax == 0 else replicated for ax in axis_leaves]), replicated


def train_seeds(
    algorithm: type,
    env: Any,
    seeds: Any,
    total_timesteps: int,
    policy: str = "MlpPolicy",
    n_envs: int = 1,
    chunk_steps: int | None = None,
    shard: bool = True,
    **kwargs: Any,
) -> SeedsResult:
    """Train one model per seed in a single compiled program: the device driver's chunk, vmapped over seeds.

    Each seed gets what ``algorithm(policy, env, n_envs=n_envs, seed=seed, **kwargs).learn(total_timesteps)``
    gives it alone (same keys, same warm-up, same updates; the floating-point results may differ in the last
    bits where XLA batches a matrix product differently). The step clock and the update counter are shared by
    the seeds, so warm-up, train_freq and policy_delay stay real branches. With several devices (and shard=True)
    the seed axis is split across as many of them as divide the number of seeds. Callbacks and the logger are
    not run; the learning curves come back instead.

    :param algorithm: SAC, TQC, DroQ or CrossQ.
    :param env: a JAX env (:class:`sbx_fast.envs.jax_env.JaxEnv`).
    :param seeds: the seeds (an iterable of ints).
    :param total_timesteps: env steps per seed (over its n_envs worlds).
    :param policy: the policy name.
    :param n_envs: worlds per seed.
    :param chunk_steps: vec-env steps per compiled chunk (default: as ``learn()`` chooses).
    :param shard: split the seeds across the devices when there are several.
    :param kwargs: the algorithm's other constructor arguments (learning_rate, buffer_size, ...).
    :return: the models and their learning curves.
    """
    start_time = time.time()
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise SbxFastInputError("train_seeds needs at least one seed")
    if "seed" in kwargs:
        raise SbxFastInputError("pass the seeds as seeds=..., not seed=")
    check_prng()
    models = [algorithm(policy, env, n_envs=n_envs, seed=seed, **kwargs) for seed in seeds]
    run = train_stacked(models, env, total_timesteps, chunk_steps, shard)
    return SeedsResult(
        models, seeds, run.curves, time.time() - start_time, chunk_seconds=run.chunk_seconds, chunk_steps=run.chunk_steps
    )


def check_prng() -> None:
    """Refuse a PRNG whose streams under vmap are not those of each key alone (only threefry's are)."""
    if jax.config.jax_default_prng_impl not in ("threefry2x32", "threefry"):
        raise SbxFastInputError(
            f"train_seeds needs the threefry PRNG (jax_default_prng_impl={jax.config.jax_default_prng_impl!r}): "
            "other implementations do not give each seed its own stream under vmap"
        )


@dataclass
class StackedRun:
    """What :func:`train_stacked` returns (the models themselves are updated in place).

    :param curves: per model, its finished episodes (as :attr:`SeedsResult.curves`).
    :param chunk_seconds: wall time of each compiled chunk, its records fetched (the first includes compilation).
    :param chunk_steps: vec-env steps of each chunk.
    """

    curves: list[dict[str, np.ndarray]]
    chunk_seconds: list[float]
    chunk_steps: list[int]


def train_stacked(
    models: list[Any],
    env: Any,
    total_timesteps: int,
    chunk_steps: int | None = None,
    shard: bool = True,
    population: tuple[Callable[[Any, Any], Any], Any] | None = None,
) -> StackedRun:
    """Train ``models`` (fresh, each with its own seed, all compiling the same program) as one vmapped program.

    :param models: the models, built on ``env`` with the same structural hyperparameters.
    :param env: their JAX env (unbatched).
    :param total_timesteps: env steps per model.
    :param chunk_steps: vec-env steps per compiled chunk (default: as ``learn()`` chooses).
    :param shard: split the models across the devices when there are several.
    :param population: None (seeds: one spec, the first model's learning rates for all), or
        ``(member_spec, values)``: ``member_spec(spec, member_values) -> spec`` gives a member's spec from the shared
        one and its values (a pytree of arrays with a leading member axis, traced inside the program); each model
        then also follows its own learning-rate schedule.
    :return: the curves and the chunk timings; each model is left as if trained alone.
    """
    first = models[0]
    spec = make_spec(first)
    batched: BatchedJaxEnv = first.env
    env_keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(m.seed), 1) for m in models])
    env_states = jax.jit(jax.vmap(batched.reset_fn))(env_keys)
    carries = []
    for i, model in enumerate(models):
        model.device_chunk_steps = chunk_steps
        model._total_timesteps = int(total_timesteps)
        model.start_time = time.time_ns()
        own_env = jax.tree_util.tree_map(lambda x, i=i: x[i], env_states)
        carries.append(fresh_carry(model, own_env, jax.random.fold_in(jax.random.PRNGKey(model.seed), 2)))
        model.replay_buffer.data = None  # the stacked copy is the only one during training
    axes = shared_axes(carries[0])
    carry = stack_seeds(axes, carries)
    del carries
    clock = Clock(
        num_timesteps=jnp.int32(0),
        rollout_steps=jnp.int32(0),
        pos=jnp.int32(0),
        full=jnp.bool_(False),
        prefetched=jnp.bool_(False),
        resets_done=jnp.int32(0) if spec.param_resets else None,
    )
    shardings = _seed_sharding(axes, carry, len(models)) if shard else None
    if shardings is not None:
        carry = jax.device_put(carry, shardings[0])
        clock = jax.device_put(clock, shardings[1])
    if population is None:
        chunk = jax.jit(
            jax.vmap(partial(off_policy_chunk, spec), in_axes=(axes, None, None, None), out_axes=(axes, None, 0, None)),
            donate_argnums=(0,),
        )
    else:
        member_spec, values = population

        def member_chunk(values: Any, carry: Any, clock: Clock, lrs: jax.Array, n_active: jax.Array) -> Any:
            return off_policy_chunk(member_spec(spec, values), carry, clock, lrs, n_active)

        vmapped = jax.vmap(member_chunk, in_axes=(0, axes, None, 0, None), out_axes=(axes, None, 0, None))
        compiled = jax.jit(vmapped, donate_argnums=(1,))  # the values are an argument, not constants of the program
        chunk = partial(compiled, values)
    n_envs = batched.num_envs
    k = chunk_steps_for(first, -(-int(total_timesteps) // n_envs))
    done_steps = 0
    episodes: list[list[np.ndarray]] = [[] for _ in models]
    n_phases = 0
    chunk_seconds: list[float] = []
    chunk_sizes: list[int] = []
    while done_steps * n_envs < total_timesteps:
        n_active = min(k, -(-(int(total_timesteps) - done_steps * n_envs) // n_envs))
        if population is None:
            lrs = learning_rates_after(first, done_steps * n_envs, n_envs, k)
        else:  # (models, K): each member's own schedule
            lrs = np.stack([learning_rates_after(m, done_steps * n_envs, n_envs, k) for m in models])
        chunk_start = time.perf_counter()
        carry, clock, records, trained = chunk(carry, clock, lrs, np.int32(n_active))
        n_phases += int(np.asarray(trained).sum())
        dones = np.asarray(records.dones) > 0  # (models, K, n_envs)
        returns, lengths = np.asarray(records.ep_returns), np.asarray(records.ep_lengths)
        chunk_seconds.append(time.perf_counter() - chunk_start)
        chunk_sizes.append(n_active)
        for s in range(len(models)):
            step, world = np.nonzero(dones[s])
            timesteps = (done_steps + step + 1) * n_envs
            episodes[s].append(np.stack([timesteps, returns[s, step, world], lengths[s, step, world]], axis=1))
        done_steps += n_active
    curves = [
        _finish(model, env, unstack_seed(axes, carry, i), clock, episodes[i], done_steps * n_envs, n_phases, spec)
        for i, model in enumerate(models)
    ]
    return StackedRun(curves, chunk_seconds, chunk_sizes)


def _finish(
    model: Any, env: Any, own: Any, clock: Clock, episodes: list[np.ndarray], num_timesteps: int, n_phases: int, spec: Any
) -> dict[str, np.ndarray]:
    """Leave ``model`` as if it had trained alone (state, buffer, counters, env, episode statistics); its curve."""
    n_envs = model.env.num_envs
    model.state = own.algo
    model.replay_buffer.data = own.data
    model.replay_buffer.pos, model.replay_buffer.full = int(clock.pos), bool(clock.full)
    model.num_timesteps = num_timesteps
    model._n_updates = n_phases * spec.gradient_steps
    if clock.resets_done is not None:
        model.reset_idx = int(clock.resets_done)
    model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
    model.env = BatchedJaxEnv(env, n_envs)
    model.env.states = own.env
    model._last_obs = np.asarray(own.env.obs)
    table = np.concatenate(episodes) if episodes else np.zeros((0, 3))
    curve = {
        "timesteps": table[:, 0].astype(np.int64),
        "ep_returns": table[:, 1],
        "ep_lengths": table[:, 2].astype(np.int64),
    }
    model.ep_info_buffer = deque(maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)
    model.ep_info_buffer.extend(
        {"r": float(r), "l": int(n), "t": 0.0} for r, n in zip(curve["ep_returns"], curve["ep_lengths"], strict=True)
    )
    model._episode_num = len(curve["ep_returns"])
    model._jit_device = None
    run = run_for(model)
    run.carry, run.clock = own, clock
    return curve
