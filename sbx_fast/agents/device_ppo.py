"""Device driver for PPO: rollout, time-out bootstrapping, GAE, epochs and minibatches in one compiled call.

``PPO("MlpPolicy", Pendulum(), n_envs=N).learn()`` comes here (see :mod:`sbx_fast.agents.device` for the
off-policy side and what the two share). Each call of the compiled iteration collects ``n_steps`` steps of
the N worlds in a ``lax.scan``, with the keys the host driver uses (the rollout key split from
``state.key`` at the rollout's start, folded with the step index), then runs
:meth:`~sbx_fast.agents.ppo_core.PPOFunctions.train_on_rollout`, the very function the host driver
compiles. The hyperparameters of the update (learning rate, clip range: schedules) come from the host per
iteration, so schedules never recompile. Callbacks then see each step of the rollout (``on_step`` per
vec-env step) and the logger dumps every ``log_interval`` iterations, as on the host; a callback that
stops training stops it after the iteration (whose update has run).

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

from sbx_fast.agents.device import ChunkRecord, _replay
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.rollout_buffer import RolloutData
from sbx_fast.common.type_aliases import MaybeCallback
from sbx_fast.envs.batched import BatchedJaxEnv
from sbx_fast.envs.jax_env import State

__all__ = ["OnPolicyCarry", "learn_on_policy", "ppo_iteration"]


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
    return carry.replace(algo=algo), records, metrics


def _spec(model: Any) -> OnPolicySpec:
    if model.use_sde:
        raise SbxFastInputError("gSDE (use_sde=True) is not supported with a JAX env (device driver) yet: use use_sde=False")
    space = model.action_space
    low = np.asarray(getattr(space, "low", -np.inf), np.float32)
    high = np.asarray(getattr(space, "high", np.inf), np.float32)
    return OnPolicySpec(fns=model._fns, env=model.env, n_steps=int(model.n_steps), low=low, high=high)


def learn_on_policy(
    model: Any,
    total_timesteps: int,
    callback: MaybeCallback = None,
    log_interval: int = 1,
    tb_log_name: str = "PPO",
    reset_num_timesteps: bool = True,
    progress_bar: bool = False,
) -> Any:
    """PPO's ``learn()`` on a JAX env (arguments as ``OnPolicyAlgorithm.learn``).

    :return: the model.
    """
    from sbx_fast.agents.ppo import _METRIC_KEYS

    run = getattr(model, "_jit_device", None)
    if run is None or run["spec"].fns is not model._fns or run["spec"].env is not model.env:
        spec = _spec(model)
        run = {"spec": spec, "iteration": jax.jit(partial(ppo_iteration, spec), donate_argnums=(0,)), "carry": None}
        model._jit_device = run  # the _jit prefix keeps it out of saved files
    fresh_env = reset_num_timesteps or model._last_obs is None
    total_timesteps, callback = model._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
    env: BatchedJaxEnv = model.env
    n_envs = env.num_envs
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
    iteration = 0
    while model.num_timesteps < total_timesteps:
        start = model.num_timesteps
        # The host computes the update's hyperparameters after the rollout, from the progress it reached.
        model._update_current_progress_remaining(start + model.n_steps * n_envs, total_timesteps)
        hp = model._hyperparams()
        callback.on_rollout_start()
        carry, records, metrics = run["iteration"](run["carry"], hp)
        run["carry"] = carry
        model.state = carry.algo
        continue_training = _replay(model, callback, records, start, model.n_steps, n_envs, None)
        model.num_timesteps = start + model.n_steps * n_envs
        callback.on_rollout_end()
        iteration += 1
        model._update_current_progress_remaining(model.num_timesteps, total_timesteps)
        if log_interval is not None and iteration % log_interval == 0:
            model.dump_logs(iteration)
        model.logger.record("train/learning_rate", float(hp.learning_rate))
        epochs_run = model.n_epochs if model.target_kl is None else int(metrics["n_epochs_run"])
        model._n_updates += epochs_run
        for name in _METRIC_KEYS:
            model.logger.record(f"train/{name}", metrics[name])
        if "std" in metrics:
            model.logger.record("train/std", metrics["std"])
        model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
        model.logger.record("train/clip_range", float(hp.clip_range))
        if not continue_training:
            break
    env.states = run["carry"].env
    model._last_obs = np.asarray(run["carry"].env.obs)
    model._last_episode_starts = np.asarray(run["carry"].episode_starts) > 0
    callback.on_training_end()
    return model
