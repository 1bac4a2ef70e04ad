"""Device driver for PPO: rollout, time-out bootstrapping, GAE, epochs and minibatches in one compiled call.

``PPO("MlpPolicy", Pendulum(), n_envs=N).learn()`` comes here (see :mod:`sbx_fast.drivers.device_off_policy` for the
off-policy side and what the two share). Each call of the compiled iteration collects ``n_steps`` steps of
the N worlds in a ``lax.scan``, with the keys the host driver uses (the rollout key split from
``state.key`` at the rollout's start, folded with the step index), then runs
:meth:`~sbx_fast.agents.ppo.core.PPOFunctions.train_on_rollout`, the very function the host driver
compiles. The hyperparameters of the update (learning rate, clip range: schedules) come from the host per
iteration, so schedules never recompile. Callbacks then see each step of the rollout (``on_step`` per
vec-env step) and the logger dumps every ``log_interval`` iterations, as on the host; a callback that
stops training stops it after the iteration (whose update has run).

The next iteration is launched before the host reads the current one, so the accelerator is not idle
while the host copies the records, runs the callbacks and logs. The result is the same as running them one after the other: an
iteration launched ahead is dropped when a callback stops training, and launched again when a callback
replaced the parameters (``set_parameters``) or changed a hyperparameter's value.

``model.device_chunk_iterations`` (default 1) compiles that many iterations into one call (a ``lax.scan``
over iterations, each with its own hyperparameters from the host, as Brax's training epoch does). With more
than one, callbacks and the logger see the model as it is at the end of its chunk, and a callback that stops
training stops it at the end of the chunk, as with the off-policy device driver's ``device_chunk_steps``. A run
whose iterations are not a multiple of K ends with a shorter chunk (one more compile, once). A larger K
saves one launch and one host turn per iteration, which matters on an accelerator where an iteration is short.

Not supported here yet: gSDE (``use_sde``) and many seeds at once (``train_seeds`` is off-policy only).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.finite import check_device_code, get_nonfinite_policy, nonfinite_code
from sbx_fast.common.rollout_buffer import RolloutData
from sbx_fast.drivers.base import begin_learn
from sbx_fast.drivers.contract import LearnCall
from sbx_fast.drivers.device_replay import ChunkRecord, replay_chunk
from sbx_fast.drivers.host_on_policy import HostOnPolicyDriver
from sbx_fast.envs.batched import BatchedJaxEnv
from sbx_fast.envs.jax_env import State

__all__ = ["OnPolicyCarry", "learn_on_policy", "ppo_chunk", "ppo_iteration"]


class OnPolicyCarry(struct.PyTreeNode):
    """What PPO's device loop carries from one iteration to the next."""

    algo: Any  # PPOState
    env: State  # the worlds' states, leading axis n_envs
    episode_starts: jax.Array  # (n_envs,) float32: the current observation starts an episode
    ep_return: jax.Array  # (n_envs,) float32
    ep_length: jax.Array  # (n_envs,) int32


@dataclass(frozen=True)
class OnPolicySpec:
    """Static description of PPO's device-driver run.

    :param fns: PPO's functions.
    :param env: the batched env.
    :param n_steps: steps per world and rollout.
    :param low: lower action bounds (Box) for the env's clipped actions.
    :param high: upper action bounds.
    """

    fns: Any
    env: BatchedJaxEnv
    n_steps: int
    low: np.ndarray
    high: np.ndarray


def ppo_iteration(spec: OnPolicySpec, carry: OnPolicyCarry, hp: Any) -> tuple[OnPolicyCarry, ChunkRecord, dict]:
    """One PPO iteration on the device: a rollout of ``n_steps`` vec-env steps, then the update (pure).

    :param spec: the static description.
    :param carry: the carried state.
    :param hp: the update's hyperparameters (``PPOHyperparams``).
    :return: (carry, per-step records (n_steps, n_envs), the update's metrics).
    """
    fns = spec.fns
    key, rollout_key = jax.random.split(carry.algo.key)
    algo = carry.algo.replace(key=key)
    params = algo.policy.params
    step_key, _ = jax.random.split(rollout_key)
    low, high = jnp.asarray(spec.low), jnp.asarray(spec.high)

    def env_step(c: OnPolicyCarry, t: jax.Array):
        obs = c.env.obs
        actions = fns.act(params, obs, jax.random.fold_in(step_key, t), False)
        env_state = spec.env.step_fn(c.env, jnp.clip(actions, low, high))
        done = env_state.done.astype(bool)
        timeout = env_state.info["truncation"] * env_state.done
        timeout_obs = jnp.where(timeout[:, None] > 0, env_state.info["final_obs"], 0.0)
        stored = RolloutData(obs, actions, env_state.reward, c.episode_starts, timeout_obs, timeout)
        ep_return, ep_length = c.ep_return + env_state.reward, c.ep_length + 1
        record = ChunkRecord(
            rewards=env_state.reward,
            dones=env_state.done,
            ep_returns=jnp.where(done, ep_return, 0.0),
            ep_lengths=jnp.where(done, ep_length, 0),
            metrics={},
        )
        c = c.replace(
            env=env_state,
            episode_starts=env_state.done.astype(jnp.float32),
            ep_return=jnp.where(done, 0.0, ep_return),
            ep_length=jnp.where(done, 0, ep_length),
        )
        return c, (stored, record)

    carry, (rollout, records) = jax.lax.scan(env_step, carry, jnp.arange(spec.n_steps))
    algo, metrics = fns.train_on_rollout(algo, rollout, carry.env.obs, carry.episode_starts, hp)
    metrics = {**metrics, "nonfinite": nonfinite_code(metrics, algo)}  # NaN/inf in a loss or a parameter
    return carry.replace(algo=algo), records, metrics


def ppo_chunk(spec: OnPolicySpec, carry: OnPolicyCarry, hps: Any) -> tuple[OnPolicyCarry, ChunkRecord, dict]:
    """K PPO iterations on the device, one after the other (pure; K = the leading axis of ``hps``).

    :param spec: the static description.
    :param carry: the carried state.
    :param hps: the K iterations' hyperparameters (``PPOHyperparams`` of arrays with a leading axis K).
    :return: (carry, per-step records (K, n_steps, n_envs), the updates' metrics (K,)).
    """

    def one(c: OnPolicyCarry, hp: Any) -> tuple[OnPolicyCarry, tuple[ChunkRecord, dict]]:
        c, records, metrics = ppo_iteration(spec, c, hp)
        return c, (records, metrics)

    carry, (records, metrics) = jax.lax.scan(one, carry, hps)  # XLA removes the loop when K is 1
    return carry, records, metrics


@dataclass(frozen=True)
class _Launched:
    """A chunk of iterations handed to the accelerator: each iteration's hyperparameters and the chunk's (not
    yet computed) outputs ``(carry, records, metrics)``."""

    hps: list[Any]
    outputs: tuple[OnPolicyCarry, ChunkRecord, dict]


def _chunk_hyperparams(model: Any, start: int, per_iteration: int, count: int, total_timesteps: int) -> list[Any]:
    """The hyperparameters of ``count`` iterations from ``start``: each from the progress its rollout will reach."""
    now = model._current_progress_remaining
    hps = []
    for i in range(count):
        model._update_current_progress_remaining(start + (i + 1) * per_iteration, total_timesteps)
        hps.append(model._hyperparams())
    model._current_progress_remaining = now
    return hps


def _stale(model: Any, launched: _Launched, carry: OnPolicyCarry, start: int, per_iteration: int, total: int) -> bool:
    """Whether the callbacks changed what a chunk launched ahead of them (at ``start``) should have started from:
    the parameters (``set_parameters``, a new ``model.state``) or a hyperparameter's value."""
    if model.state is not carry.algo:
        return True
    hps = _chunk_hyperparams(model, start, per_iteration, len(launched.hps), total)
    pairs = zip(hps, launched.hps, strict=True)
    return any(not np.array_equal(a, b) for new, old in pairs for a, b in zip(new, old, strict=True))


def _chunk_iterations(model: Any, remaining: int) -> int:
    """Iterations of the next chunk: ``model.device_chunk_iterations`` (default 1), at most ``remaining``."""
    chosen = getattr(model, "device_chunk_iterations", None)
    if chosen is None:
        return 1
    if not isinstance(chosen, (int, np.integer)) or isinstance(chosen, bool) or chosen < 1:
        raise SbxFastInputError(f"device_chunk_iterations must be an int >= 1, got {chosen!r}")
    return int(min(chosen, max(remaining, 1)))


def _spec(model: Any) -> OnPolicySpec:
    if model.use_sde:
        raise SbxFastInputError("gSDE (use_sde=True) is not supported with a JAX env (device driver) yet: use use_sde=False")
    space = model.action_space
    low = np.asarray(getattr(space, "low", -np.inf), np.float32)
    high = np.asarray(getattr(space, "high", np.inf), np.float32)
    return OnPolicySpec(fns=model._fns, env=model.env, n_steps=int(model.n_steps), low=low, high=high)


def _compiled_run(model: Any) -> dict[str, Any]:
    """The model's compiled chunk program and the carry between its calls (``model._jit_device``: the _jit prefix
    keeps it out of saved files). A new env starts a new one; new functions (PPO rebuilds them when target_kl is
    set or cleared) recompile the program in place, keeping the carry.

    :return: ``{"spec", "chunk", "carry"}``.
    """
    run = getattr(model, "_jit_device", None)
    if run is None or run["spec"].env is not model.env:
        run = model._jit_device = {"spec": None, "chunk": None, "carry": None}
    if run["spec"] is None or run["spec"].fns is not model._fns:
        spec = _spec(model)
        # No donation: the next chunk is launched while the host still reads this one's carry (learn_on_policy).
        run.update(spec=spec, chunk=jax.jit(partial(ppo_chunk, spec)))
    return run


def learn_on_policy(model: Any, call: LearnCall) -> Any:
    """PPO's ``learn()`` on a JAX env (arguments as ``OnPolicyAlgorithm.learn``).

    :return: the model.
    """
    run = _compiled_run(model)
    total_timesteps, callback, fresh_env = begin_learn(model, call)
    env: BatchedJaxEnv = model.env
    n_envs, log_interval = env.num_envs, call.log_interval
    if fresh_env or run["carry"] is None:
        run["carry"] = OnPolicyCarry(
            algo=model.state,
            env=env.states,
            episode_starts=jnp.ones((n_envs,), jnp.float32),
            ep_return=jnp.zeros((n_envs,), jnp.float32),
            ep_length=jnp.zeros((n_envs,), jnp.int32),
        )
    else:
        run["carry"] = run["carry"].replace(algo=model.state)
    callback.on_training_start(locals(), globals())
    per_iteration = model.n_steps * n_envs

    def launch(carry: OnPolicyCarry, start: int) -> _Launched:
        count = _chunk_iterations(model, -(-(total_timesteps - start) // per_iteration))
        hps = _chunk_hyperparams(model, start, per_iteration, count, total_timesteps)
        stacked = jax.tree_util.tree_map(lambda *values: np.stack(values), *hps)
        # A callback that sets or clears target_kl makes the model rebuild its functions (PPO._hyperparams).
        return _Launched(hps, _compiled_run(model)["chunk"](carry, stacked))

    iteration = 0
    launched = launch(run["carry"], model.num_timesteps) if model.num_timesteps < total_timesteps else None
    while launched is not None:
        start = model.num_timesteps
        carry, records, metrics = launched.outputs
        end = start + len(launched.hps) * per_iteration
        # Launch the next chunk before the host reads this one: the accelerator runs it while the host
        # copies the records, replays them to the callbacks and logs (JAX dispatches asynchronously).
        following = launch(carry, end) if end < total_timesteps else None
        records, metrics = jax.device_get((records, metrics))
        run["carry"] = carry
        model.state = carry.algo
        continue_training = True
        for k, hp in enumerate(launched.hps):
            callback.on_rollout_start()
            at = start + k * per_iteration
            step_records = jax.tree_util.tree_map(lambda x, k=k: x[k], records)
            continue_training = replay_chunk(model, callback, step_records, at, model.n_steps, n_envs, None)
            model.num_timesteps = at + per_iteration
            callback.on_rollout_end()
            iteration += 1
            model._update_current_progress_remaining(model.num_timesteps, total_timesteps)
            if log_interval is not None and iteration % log_interval == 0:
                model.dump_logs(iteration)
            step_metrics = {name: value[k] for name, value in metrics.items()}
            model._record_update(hp, step_metrics)
            code = int(step_metrics.get("nonfinite", 0))
            if code and get_nonfinite_policy(model) != "off":
                check_device_code(model, code, step_metrics, model._n_updates, model.num_timesteps)
            if not continue_training:
                break
        if not continue_training:
            break  # the launched next chunk is dropped: the carry stays this chunk's
        if following is not None and _stale(model, following, carry, end, per_iteration, total_timesteps):
            # A callback replaced the parameters or changed a hyperparameter: run the next chunk again from them.
            following = launch(carry.replace(algo=model.state), end)
        launched = following
    env.states = run["carry"].env
    model._last_obs = np.asarray(run["carry"].env.obs)
    model._last_episode_starts = np.asarray(run["carry"].episode_starts) > 0
    callback.on_training_end()
    return model


class DeviceOnPolicyDriver(HostOnPolicyDriver):
    """The device driver of a rollout model: ``learn()`` compiled on the device (rollout and update in one
    program); ``predict()`` is the host driver's."""

    on_device = True

    def learn(self, model: Any, call: LearnCall) -> Any:
        """As :func:`learn_on_policy` (arguments as ``model.learn``)."""
        return learn_on_policy(model, call)
