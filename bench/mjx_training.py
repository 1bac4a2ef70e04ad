#!/usr/bin/env python
"""Training on the MJX elastic quadruped: sbx_fast's device driver against Brax's own training agents.

Three parts, each selectable with ``--parts`` (default ``ppo,sac,seeds``):

1. ``ppo``: ``sbx_fast.PPO("MlpPolicy", ElasticQuadrupedMJX(), n_envs=N, ...)`` (the device driver: rollout and
   update compiled) against ``brax.training.agents.ppo.train`` on the same env, matched hyperparameters.
2. ``sac``: ``sbx_fast.SAC`` (device driver, UTD 1 by default: ``gradient_steps = n_envs``) against
   ``brax.training.agents.sac.train`` (``grad_updates_per_step = n_envs``).
3. ``seeds``: ``sbx_fast.train_seeds(SAC, env, seeds=range(1))`` against ``range(16)``, same per-seed budget:
   the wall time of the chunks after the first (which compiles) and the ratio wall(16) / wall(1).

What is measured, the same way for both libraries:

- Training is split into ``--phases`` P equal phases (default 4). Brax: ``num_evals = P + 1``, so its training
  loop runs P epochs and reports ``training/sps`` after each (Brax times each epoch with ``block_until_ready``);
  sbx_fast: a first ``learn()`` of one phase (it compiles), then ``learn(rest, reset_num_timesteps=False)``,
  timed up to ``jax.block_until_ready(model.state)``; SAC's device chunk is one phase. The steady env steps/s
  is the env steps of phases 2..P over their time, so compilation is left out; the first phase's time is the
  *first call*, and *compile est.* is the first call minus its steps at the steady rate.
- The return: one evaluation function for both, a jitted batched rollout of the MJX env (no auto-reset): the
  deterministic policy (PPO: the Gaussian's mean, clipped by the env; SAC: tanh of the mean) in ``--eval-worlds``
  worlds for one episode each (300 control steps, 5 s at 60 Hz, unless it falls), the same reset keys for both
  libraries; mean (and std over worlds) of the undiscounted episode return, and the mean episode length.
- Brax gets the env as a ``brax.envs.base.Env`` (:class:`BraxView`): ``pipeline_state`` is our whole env state
  (so that Brax's ``AutoResetWrapper``, which restores ``pipeline_state`` and ``obs``, also restores our step
  counter and episode origin), ``done`` is the *termination* only (a fall), and Brax's ``EpisodeWrapper`` with
  ``episode_length`` = our time limit (300 control steps) marks the time-limit step as ``done`` with
  ``truncation = 1``, as our env does (``done = 1`` and ``info["truncation"] = 1``) for sbx_fast.
- Brax's built-in evaluator is pointed at a zero-cost stand-in env (:class:`NullEnv`), since both libraries are
  evaluated by the function above: its compile and its rollouts stay out of Brax's time (PPO runs with
  ``run_evals=False`` anyway; SAC's ``train`` has no such switch).

Every library runs in its own subprocess (``--worker``), one at a time, with a time limit per job and a total
budget (``--budget-s``); the report (``--out FILE``, and ``FILE.jsonl`` with the raw records) is rewritten after
every job, so a crash or a timeout loses only its own row.

brax 0.14.2's agents call ``jax.device_put_replicated``, which JAX removed in 0.10 (0.10.x raises an
AttributeError that points to a replacement). :func:`install_device_put_replicated` puts a drop-in replacement
in its place only where it is missing: the value stacked ``len(devices)`` times along a new leading axis and
placed with ``jax.device_put`` and a ``NamedSharding`` over that axis (the JAX docs' recommended route; JAX's own
former implementation did the same). The report says which one ran.

    python bench/mjx_training.py --quick                        # this CPU: tiny nets, few steps, a few minutes
    python bench/mjx_training.py --gpu --out $OUT/mjx_training_cuda.md   # one H100 (about 5 minutes)
    python bench/mjx_training.py --parts sac --sac-n-envs 256 --sac-timesteps 60000

On the GPU machine (no network), with the wheels of bench/README.md in ``.whl/`` (brax, jaxopt, ml_collections,
tensorboardX besides MuJoCo's)::

    python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl && \
      PYTHONPATH=/tmp/site:$PWD MUJOCO_GL=disable python3 bench/mjx_training.py --gpu --out $OUT/mjx_training_cuda.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

TAG = "@@MJX "
JOBS = {  # job name -> (part, library label)
    "ppo_sbx_fast": ("ppo", "sbx_fast PPO (device driver)"),
    "ppo_brax": ("ppo", "Brax ppo.train"),
    "sac_sbx_fast": ("sac", "sbx_fast SAC (device driver)"),
    "sac_brax": ("sac", "Brax sac.train"),
    "seeds_1": ("seeds", "sbx_fast train_seeds(SAC), 1 seed"),
    "seeds_n": ("seeds", "sbx_fast train_seeds(SAC), N seeds"),
}
PART_JOBS = {"ppo": ("ppo_sbx_fast", "ppo_brax"), "sac": ("sac_sbx_fast", "sac_brax"), "seeds": ("seeds_1", "seeds_n")}

# Presets: "gpu" is sized for ONE H100 call of about 350 s including compiles (MJX programs take ~13 s each to
# compile there; every job compiles two or three); "quick" is a harness check on a small CPU.
PRESETS: dict[str, dict[str, Any]] = {
    "gpu": dict(
        ppo_n_envs=512, ppo_n_steps=16, ppo_batch_size=2048, ppo_epochs=4, ppo_net="128,128", ppo_timesteps=491_520,
        ppo_chunk_iterations=1,
        sac_n_envs=128, sac_timesteps=20_480, sac_utd=1.0, sac_batch_size=256, sac_net="256,256", sac_learning_starts=0,
        seeds_n_envs=16, seeds_timesteps=8_000, seeds_chunks=5, seeds_n=16,
        phases=4, eval_worlds=16, timeout_ppo=90, timeout_sac=110, timeout_seeds=90, budget_s=340,
    ),
    "quick": dict(
        ppo_n_envs=16, ppo_n_steps=16, ppo_batch_size=64, ppo_epochs=2, ppo_net="16,16", ppo_timesteps=2048,
        ppo_chunk_iterations=1,
        sac_n_envs=8, sac_timesteps=320, sac_utd=1.0, sac_batch_size=64, sac_net="32,32", sac_learning_starts=0,
        seeds_n_envs=4, seeds_timesteps=120, seeds_chunks=3, seeds_n=16,
        phases=4, eval_worlds=4, timeout_ppo=400, timeout_sac=400, timeout_seeds=400, budget_s=0,
    ),
}  # fmt: skip

DIFFERENCES = {
    "ppo": [
        "Matched: plain diagonal Gaussian with a state-independent log std starting at 0 (Brax "
        "`distribution_type='normal'`, `noise_std_type='log'`, `init_noise_std=1`), actions clipped to [-1, 1] by "
        "the env; tanh hidden layers; orthogonal init with gain sqrt(2) and 0.01 for the action mean; Brax's "
        "`vf_loss_coefficient = 2 * vf_coef` (its value loss carries an extra 0.5); `max_grad_norm`; "
        "per-minibatch advantage normalization; no observation normalization, reward scaling 1, action repeat 1.",
        "Value head init: SB3 orthogonal gain 1, Brax sqrt(2) (one kernel init for all its value layers).",
        "Adam eps: sbx_fast 1e-5 (SB3's), Brax 1e-8 (optax's default).",
        "Minibatches: SB3 shuffles single transitions; Brax shuffles whole unrolls of n_steps "
        "(a minibatch = batch_size / n_steps unrolls), hence batch_size must be a multiple of n_steps here.",
        "Advantages: SB3 computes GAE once per rollout; Brax recomputes GAE and value targets in every minibatch "
        "with the current value network, bootstrapping each unroll from its own last next observation.",
        "Time-limit truncation: sbx_fast (as SB3) adds gamma * V(final obs) to the truncated step's reward; Brax "
        "(`bootstrap_on_timeout=False`, its default) zeroes that step's TD error and advantage.",
        "Auto-reset: sbx_fast draws a new random start for every episode; Brax's AutoResetWrapper restarts each "
        "world from that world's first start (reset noise 0.05 rad, no randomization, no observation noise here).",
        "Compiled calls: Brax runs one per training epoch (its iterations in a scan); sbx_fast one per "
        "`device_chunk_iterations` iterations (`--ppo-chunk-iterations`, default 1; the setup column says which).",
    ],
    "sac": [
        "Matched: tanh-squashed Gaussian policy, 2 critics, ReLU, batch, tau, gamma, learning rate (Brax's "
        "alpha optimizer is fixed at 3e-4, equal to the default learning rate), alpha starting at 1, "
        "gradient steps per env step (UTD), replay size, warm-up = learning_starts = min_replay_size, kernels "
        "initialized as PyTorch's default (variance_scaling(1/3, fan_in, uniform), as sbx_fast), no observation "
        "normalization, reward scaling 1.",
        "Std of the Gaussian: SB3 exp(clip(log_std, -20, 2)); Brax softplus(x) + 0.001.",
        "Target entropy: sbx_fast -dim(A) = -8; Brax -0.5 dim(A) = -4 (fixed in brax.training.agents.sac.losses).",
        "Biases: PyTorch-style uniform in sbx_fast, zeros in Brax.",
        "Order inside a gradient step: sbx_fast (SB3) critic, then alpha and actor through the updated critic; "
        "Brax alpha, critic, actor through the critic of before the step.",
        "Time-limit truncation: sbx_fast stores time-outs apart and bootstraps through them (next obs = final "
        "obs); Brax masks the critic error of truncated transitions (its next obs there is the reset obs).",
        "Critic loss scale: Brax 0.5 mean over critics, SB3 0.5 sum (a factor 2 that Adam normalizes away).",
        "Warm-up actions (only if learning_starts > 0): SB3 uniform random, Brax the initial policy.",
        "Auto-reset as for PPO (Brax restarts each world from its first start).",
    ],
    "seeds": [
        "Same SAC hyperparameters as the sac part, own n_envs; `train_seeds` vmaps one compiled chunk over the "
        "seeds; the first chunk (compile) is left out, as bench/suite.py --preset device does; target on a GPU: "
        "wall(16) / wall(1) <= 2.",
    ],
}


# ---------------------------------------------------------------------------------------------
# JAX compatibility: jax.device_put_replicated (removed in JAX 0.10) for brax.training
# ---------------------------------------------------------------------------------------------


def device_put_replicated(x: Any, devices: list[Any]) -> Any:
    """Drop-in replacement of the removed ``jax.device_put_replicated``: every leaf of ``x`` stacked
    ``len(devices)`` times along a new leading axis, that axis sharded over ``devices``.

    The mesh axis is named ``"i"``, the axis name of brax's pmapped training functions, so that the arrays' sharding
    equals the one those functions return: with another name (JAX's own implementation used
    ``"_device_put_replicated"``) the new ``jax.pmap`` sees a different input sharding on its second call and
    compiles the training epoch a second time (measured here with brax 0.14.2, jax 0.10.2).

    :param x: a pytree of arrays or scalars.
    :param devices: the devices (brax passes ``jax.local_devices()[:n]``).
    :return: the pytree of stacked, sharded arrays.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    if not devices:
        raise ValueError("device_put_replicated needs a non-empty sequence of devices")
    mesh = jax.sharding.Mesh(np.array(list(devices)), ("i",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("i"))
    return jax.tree.map(lambda leaf: jax.device_put(jnp.stack([jnp.asarray(leaf)] * len(devices)), sharding), x)


def install_device_put_replicated() -> str:
    """Give ``jax`` a ``device_put_replicated`` if it has none (JAX >= 0.10), for brax.training.

    :return: ``"native"`` when JAX still has it, ``"replacement"`` when this module's was installed.
    """
    import jax

    try:
        jax.device_put_replicated  # noqa: B018  (JAX 0.10.x raises AttributeError from its deprecation hook)
        return "native"
    except AttributeError:
        jax.device_put_replicated = device_put_replicated
        return "replacement"


def install_jax_compat() -> str:
    """What brax.training 0.14.2 needs from JAX and may miss on newer JAX, installed only where missing.

    ``jax.device_put_replicated`` (see :func:`install_device_put_replicated`), and the module
    ``jax.experimental.pjit``, which ``brax.training.replay_buffers`` imports (its ``pjit`` has been deprecated
    for ``jax.jit`` since JAX 0.8, and only brax's PjitWrapper, unused by PPO and SAC here, calls it): a stand-in
    module whose ``pjit`` is ``jax.jit`` if the import fails.

    :return: a note for the report, e.g. ``"device_put_replicated: replacement"``.
    """
    import jax

    note = f"device_put_replicated: {install_device_put_replicated()}"
    try:
        import jax.experimental.pjit  # noqa: F401
    except ImportError:
        import types

        stub = types.ModuleType("jax.experimental.pjit")
        stub.pjit = jax.jit
        sys.modules["jax.experimental.pjit"] = stub
        jax.experimental.pjit = stub
        note += "; jax.experimental.pjit: stand-in (jax.jit)"
    return note


# ---------------------------------------------------------------------------------------------
# The env, as Brax sees it
# ---------------------------------------------------------------------------------------------


def brax_env_classes() -> tuple[type, type]:
    """The Brax views (imported lazily: the parent process never imports JAX or Brax).

    :return: (BraxView, NullEnv).
    """
    import jax.numpy as jnp
    from brax.envs import base as brax_base

    class BraxView(brax_base.Env):
        """Our functional env as a ``brax.envs.base.Env``, without our auto-reset.

        ``pipeline_state`` holds our whole state (physics, step count, episode origin, keys), so Brax's
        AutoResetWrapper restores all of it; ``done`` is the termination (a fall) only: Brax's EpisodeWrapper adds
        the time limit itself, with ``truncation = 1`` (our env's own ``truncation`` fires at the same step).

        :param env: the JAX env (``ElasticQuadrupedMJX``).
        """

        def __init__(self, env: Any):
            self._env = env

        def reset(self, rng: Any) -> Any:
            state = self._env.reset(rng)
            zero = jnp.zeros((), jnp.float32)
            return brax_base.State(state, state.obs, state.reward, zero, dict(state.metrics), {})

        def step(self, state: Any, action: Any) -> Any:
            inner = self._env.step(state.pipeline_state, action)
            terminated = inner.done * (1.0 - inner.info["truncation"])
            return state.replace(
                pipeline_state=inner, obs=inner.obs, reward=inner.reward, done=terminated, metrics=dict(inner.metrics)
            )

        @property
        def observation_size(self) -> int:
            return self._env.observation_size

        @property
        def action_size(self) -> int:
            return self._env.action_size

        @property
        def backend(self) -> str:
            return "mjx"

    class NullEnv(brax_base.Env):
        """A zero-cost env of the same sizes, for Brax's built-in evaluator (both libraries are evaluated apart).

        :param obs_size: observation length.
        :param action_size: action length.
        """

        def __init__(self, obs_size: int, action_size: int):
            self._obs_size, self._action_size = obs_size, action_size

        def reset(self, rng: Any) -> Any:
            zero = jnp.zeros((), jnp.float32)
            return brax_base.State(None, jnp.zeros((self._obs_size,), jnp.float32), zero, zero, {}, {})

        def step(self, state: Any, action: Any) -> Any:
            return state

        @property
        def observation_size(self) -> int:
            return self._obs_size

        @property
        def action_size(self) -> int:
            return self._action_size

        @property
        def backend(self) -> str:
            return "mjx"

    return BraxView, NullEnv


# ---------------------------------------------------------------------------------------------
# One evaluation for both libraries
# ---------------------------------------------------------------------------------------------


def evaluate(env: Any, policy: Callable[[Any, Any], Any], params: Any, n_worlds: int, seed: int) -> dict[str, Any]:
    """Mean undiscounted return of one episode in each of ``n_worlds`` worlds, deterministic policy.

    :param env: the JAX env, without auto-reset (a world that ends keeps stepping, masked out).
    :param policy: ``policy(params, obs) -> actions`` for a batch of observations (pure, jit-able).
    :param params: the policy's parameters (an argument, so the rollout compiles once per policy structure).
    :param n_worlds: worlds, one episode each.
    :param seed: seed of the reset keys (the same for every library).
    :return: ``return_mean``, ``return_std``, ``return_min``, ``return_max``, ``length_mean``, ``eval_s``.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    horizon = int(env.task.max_episode_steps)

    def rollout(params: Any, key: Any) -> tuple[Any, Any]:
        states = jax.vmap(env.reset)(jax.random.split(key, n_worlds))
        zeros = jnp.zeros((n_worlds,), jnp.float32)

        def body(carry: tuple, _: Any) -> tuple[tuple, None]:
            state, ret, length, alive = carry
            state = jax.vmap(env.step)(state, policy(params, state.obs))
            ret, length = ret + alive * state.reward, length + alive
            return (state, ret, length, alive * (1.0 - state.done)), None

        (_, ret, length, _), _ = jax.lax.scan(body, (states, zeros, zeros, zeros + 1.0), None, length=horizon)
        return ret, length

    start = time.perf_counter()
    ret, length = jax.block_until_ready(jax.jit(rollout)(params, jax.random.PRNGKey(seed)))
    ret, length = np.asarray(ret, np.float64), np.asarray(length, np.float64)
    return {
        "return_mean": float(ret.mean()),
        "return_std": float(ret.std()),
        "return_min": float(ret.min()),
        "return_max": float(ret.max()),
        "length_mean": float(length.mean()),
        "eval_s": time.perf_counter() - start,
    }


# ---------------------------------------------------------------------------------------------
# Sizes shared by both libraries
# ---------------------------------------------------------------------------------------------


def net(spec: str) -> list[int]:
    """``"128,128"`` -> ``[128, 128]``."""
    return [int(x) for x in spec.split(",") if x.strip()]


def ppo_sizes(cfg: dict[str, Any]) -> dict[str, int]:
    """Rollout size, iterations (rounded up to a multiple of the phases) and Brax's minibatch layout.

    :param cfg: the run's settings.
    :return: ``rollout``, ``iterations``, ``per_phase``, ``timesteps``, ``num_minibatches``, ``brax_batch_size``.
    """
    n_envs, n_steps, batch, phases = cfg["ppo_n_envs"], cfg["ppo_n_steps"], cfg["ppo_batch_size"], cfg["phases"]
    rollout = n_envs * n_steps
    if rollout % batch or batch % n_steps or n_envs % (rollout // batch):
        raise ValueError(
            f"PPO batch_size={batch} must divide n_envs * n_steps = {rollout} and be a multiple of n_steps={n_steps} "
            "(Brax's minibatches are whole unrolls)"
        )
    per_phase = max(1, math.ceil(cfg["ppo_timesteps"] / rollout / phases))
    minibatches = rollout // batch
    return dict(
        rollout=rollout,
        iterations=per_phase * phases,
        per_phase=per_phase,
        timesteps=per_phase * phases * rollout,
        num_minibatches=minibatches,
        brax_batch_size=n_envs // minibatches,
    )


def vec_sizes(n_envs: int, timesteps: int, phases: int) -> dict[str, int]:
    """Vec-env steps rounded up to a multiple of the phases (one device chunk or Brax epoch per phase).

    :return: ``vec_steps``, ``chunk`` (vec-env steps per phase), ``timesteps``.
    """
    chunk = max(1, math.ceil(timesteps / n_envs / phases))
    return dict(vec_steps=chunk * phases, chunk=chunk, timesteps=chunk * phases * n_envs)


def sac_common(cfg: dict[str, Any], n_envs: int, buffer_size: int) -> dict[str, Any]:
    """The canonical SAC hyperparameters of a run with ``n_envs`` worlds (sbx_fast's names)."""
    return dict(
        learning_rate=3e-4,
        buffer_size=buffer_size,
        learning_starts=cfg["sac_learning_starts"],
        batch_size=cfg["sac_batch_size"],
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=max(1, round(cfg["sac_utd"] * n_envs)),
        policy_kwargs=dict(net_arch=net(cfg["sac_net"])),
    )


def ppo_common(cfg: dict[str, Any]) -> dict[str, Any]:
    """The canonical PPO hyperparameters (sbx_fast's names)."""
    arch = net(cfg["ppo_net"])
    return dict(
        n_steps=cfg["ppo_n_steps"],
        batch_size=cfg["ppo_batch_size"],
        n_epochs=cfg["ppo_epochs"],
        gamma=0.99,
        gae_lambda=0.95,
        learning_rate=3e-4,
        ent_coef=0.0,
        clip_range=0.2,
        vf_coef=0.5,
        max_grad_norm=0.5,
        policy_kwargs=dict(net_arch=dict(pi=arch, vf=arch)),
    )


# ---------------------------------------------------------------------------------------------
# Workers (one per subprocess)
# ---------------------------------------------------------------------------------------------


def steady(steps: list[int], seconds: list[float]) -> dict[str, Any]:
    """Steady rate over phases 2..P, the first phase's time, and the compile estimate.

    :param steps: env steps of each phase.
    :param seconds: wall time of each phase.
    :return: ``steady_sps``, ``first_call_s``, ``compile_est_s``, ``timed_steps``, ``timed_s``.
    """
    timed_steps, timed_s = sum(steps[1:]), sum(seconds[1:])
    rate = timed_steps / timed_s if timed_s > 0 else float("nan")
    return dict(
        steady_sps=rate,
        first_call_s=seconds[0],
        compile_est_s=seconds[0] - steps[0] / rate,
        timed_steps=timed_steps,
        timed_s=timed_s,
    )


def _sbx_learn_in_phases(model: Any, first_steps: int, rest_steps: int) -> dict[str, Any]:
    """A first learn() (compiles), then the timed rest; both up to block_until_ready."""
    import jax

    start = time.perf_counter()
    model.learn(first_steps)
    jax.block_until_ready(model.state)
    first = time.perf_counter() - start
    start = time.perf_counter()
    model.learn(rest_steps, reset_num_timesteps=False)
    jax.block_until_ready(model.state)
    return steady([first_steps, rest_steps], [first, time.perf_counter() - start])


def _sbx_train_and_evaluate(
    model: Any,
    first: int,
    total: int,
    policy_params: Callable[[Any], Any],
    start: float,
    built: float,
    cfg: dict[str, Any],
) -> dict[str, Any]:
    """Train an sbx_fast model in phases (the first compiles), then evaluate its deterministic policy with the
    evaluation both libraries share.

    :param model: the model, built at ``start`` (perf_counter) in ``built`` seconds.
    :param first: env steps of the first (compiling) phase; ``total``: all env steps.
    :param policy_params: model -> what its ``act`` takes, read after training (PPO: the policy's params;
        the SAC family: the actor variables).
    :return: the phase record with its "eval", env_steps, construct_s and train_wall_s entries.
    """
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    record = _sbx_learn_in_phases(model, first, total - first)
    train_wall, fns = time.perf_counter() - start, model._fns
    params = policy_params(model)
    record["eval"] = evaluate(
        ElasticQuadrupedMJX(), lambda p, o: fns.act(p, o, None, True), params, cfg["eval_worlds"], cfg["eval_seed"]
    )
    record.update(env_steps=int(model.num_timesteps), construct_s=built, train_wall_s=train_wall)
    return record


def ppo_sbx_fast(cfg: dict[str, Any]) -> dict[str, Any]:
    """sbx_fast PPO on the MJX quadruped (device driver)."""
    from sbx_fast import PPO
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    sizes, kwargs = ppo_sizes(cfg), ppo_common(cfg)
    start = time.perf_counter()
    model = PPO("MlpPolicy", ElasticQuadrupedMJX(), n_envs=cfg["ppo_n_envs"], seed=cfg["seed"], **kwargs)
    # iterations per compiled call (Brax: one call per epoch of per_phase iterations)
    model.device_chunk_iterations = cfg.get("ppo_chunk_iterations", 1)
    built = time.perf_counter() - start
    first = sizes["per_phase"] * sizes["rollout"]
    record = _sbx_train_and_evaluate(model, first, sizes["timesteps"], lambda m: m.state.policy.params, start, built, cfg)
    record.update(
        received=dict(n_envs=cfg["ppo_n_envs"], device_chunk_iterations=model.device_chunk_iterations, **kwargs),
    )
    return record


def _brax_progress(
    epoch_hook: Callable[[int], None] | None = None,
) -> tuple[list[tuple[int, float]], Callable[[int, Any], None]]:
    """A progress_fn keeping (env steps, training/sps) of each training epoch (evaluation-only calls skipped).

    :param epoch_hook: called with the number of epochs done after each one (to start and stop a profiler trace
        around one epoch, say).
    """
    epochs: list[tuple[int, float]] = []

    def progress(step: int, metrics: Any) -> None:
        if "training/sps" in metrics:
            epochs.append((int(step), float(metrics["training/sps"])))
            if epoch_hook is not None:
                epoch_hook(len(epochs))

    return epochs, progress


def _brax_phases(epochs: list[tuple[int, float]], steps_per_epoch: int) -> dict[str, Any]:
    """Per-epoch seconds from Brax's own sps (steps of the epoch / its block_until_ready-timed duration)."""
    seconds = [steps_per_epoch / sps for _, sps in epochs]
    record = steady([steps_per_epoch] * len(epochs), seconds)
    record["epoch_sps"] = [round(sps, 1) for _, sps in epochs]
    return record


def _brax_train_and_evaluate(
    train: Callable[..., Any],
    env: Any,
    brax_view: type,
    null_env: type,
    network_factory: Any,
    kwargs: dict[str, Any],
    steps_per_epoch: int,
    cfg: dict[str, Any],
    epoch_hook: Callable[[int], None] | None = None,
) -> tuple[dict[str, Any], list[tuple[int, float]], float]:
    """Run a Brax agent's ``train`` on our env (its own evaluator pointed at a zero-cost stand-in), time its
    epochs, and evaluate the trained deterministic policy with the evaluation both libraries share.

    :param epoch_hook: passed to :func:`_brax_progress`.

    :return: (the phase record with its "eval" entry, Brax's epochs as (steps, sps), train() wall seconds).
    """
    import jax

    epochs, progress = _brax_progress(epoch_hook)
    start = time.perf_counter()
    make_policy, params, _ = train(
        brax_view(env),
        network_factory=network_factory,
        progress_fn=progress,
        eval_env=null_env(env.observation_size, env.action_size),
        **kwargs,
    )
    train_wall = time.perf_counter() - start
    record = _brax_phases(epochs, steps_per_epoch)
    key = jax.random.PRNGKey(0)
    record["eval"] = evaluate(
        env, lambda p, o: make_policy(p, deterministic=True)(o, key)[0], params, cfg["eval_worlds"], cfg["eval_seed"]
    )
    return record, epochs, train_wall


def ppo_brax(cfg: dict[str, Any], epoch_hook: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Brax's ppo.train on the same env, matched hyperparameters (``epoch_hook``: see :func:`_brax_progress`)."""
    shim = install_jax_compat()
    import functools

    import jax
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from flax import linen

    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    BraxView, NullEnv = brax_env_classes()
    sizes, hp = ppo_sizes(cfg), ppo_common(cfg)
    env = ElasticQuadrupedMJX()
    arch = tuple(net(cfg["ppo_net"]))
    orthogonal = jax.nn.initializers.orthogonal
    network_factory = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=arch,
        value_hidden_layer_sizes=arch,
        activation=linen.tanh,
        distribution_type="normal",
        noise_std_type="log",
        init_noise_std=1.0,
        policy_network_kernel_init_fn=orthogonal,
        policy_network_kernel_init_kwargs=dict(scale=math.sqrt(2)),
        mean_kernel_init_fn=orthogonal,
        mean_kernel_init_kwargs=dict(scale=0.01),
        value_network_kernel_init_fn=orthogonal,
        value_network_kernel_init_kwargs=dict(scale=math.sqrt(2)),
    )
    kwargs = dict(
        num_timesteps=sizes["timesteps"],
        episode_length=int(env.task.max_episode_steps),
        action_repeat=1,
        num_envs=cfg["ppo_n_envs"],
        unroll_length=hp["n_steps"],
        batch_size=sizes["brax_batch_size"],
        num_minibatches=sizes["num_minibatches"],
        num_updates_per_batch=hp["n_epochs"],
        discounting=hp["gamma"],
        gae_lambda=hp["gae_lambda"],
        learning_rate=hp["learning_rate"],
        entropy_cost=hp["ent_coef"],
        clipping_epsilon=hp["clip_range"],
        vf_loss_coefficient=2 * hp["vf_coef"],
        max_grad_norm=hp["max_grad_norm"],
        normalize_advantage=True,
        normalize_observations=False,
        reward_scaling=1.0,
        num_evals=cfg["phases"] + 1,
        run_evals=False,
        num_eval_envs=1,
        seed=cfg["seed"],
    )
    record, epochs, train_wall = _brax_train_and_evaluate(
        ppo.train, env, BraxView, NullEnv, network_factory, kwargs, sizes["per_phase"] * sizes["rollout"], cfg, epoch_hook
    )
    network = dict(hidden=arch, activation="tanh", distribution="normal, log std 0", init="orthogonal sqrt2 / 0.01")
    record.update(
        env_steps=len(epochs) * sizes["per_phase"] * sizes["rollout"],
        train_wall_s=train_wall,
        jax_compat=shim,
        received=dict(kwargs, network=network),
    )
    return record


def sac_sbx_fast(cfg: dict[str, Any]) -> dict[str, Any]:
    """sbx_fast SAC on the MJX quadruped (device driver)."""
    from sbx_fast import SAC
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    n_envs = cfg["sac_n_envs"]
    sizes = vec_sizes(n_envs, cfg["sac_timesteps"], cfg["phases"])
    kwargs = sac_common(cfg, n_envs, sizes["timesteps"])
    start = time.perf_counter()
    model = SAC("MlpPolicy", ElasticQuadrupedMJX(), n_envs=n_envs, seed=cfg["seed"], **kwargs)
    model.device_chunk_steps = sizes["chunk"]
    built = time.perf_counter() - start
    first = sizes["chunk"] * n_envs
    record = _sbx_train_and_evaluate(
        model, first, sizes["timesteps"], lambda m: m._fns.actor_variables(m.state), start, built, cfg
    )
    record.update(
        gradient_steps_done=int(model._n_updates),
        received=dict(n_envs=n_envs, device_chunk_steps=sizes["chunk"], **kwargs),
    )
    return record


def torch_kernel_init(*_args: Any, **_kwargs: Any) -> Any:
    """PyTorch's default Linear kernel init (U(+-1/sqrt(fan_in))), as sbx_fast's SAC uses; accepts (and ignores)
    the kwargs Brax passes (``make_sac_networks`` passes the policy's positionally)."""
    import jax

    return jax.nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform")


def sac_brax(cfg: dict[str, Any]) -> dict[str, Any]:
    """Brax's sac.train on the same env, matched hyperparameters."""
    shim = install_jax_compat()
    import functools

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac
    from flax import linen

    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    BraxView, NullEnv = brax_env_classes()
    n_envs = cfg["sac_n_envs"]
    sizes = vec_sizes(n_envs, cfg["sac_timesteps"], cfg["phases"])
    hp = sac_common(cfg, n_envs, sizes["timesteps"])
    env = ElasticQuadrupedMJX()
    arch = tuple(hp["policy_kwargs"]["net_arch"])
    network_factory = functools.partial(
        sac_networks.make_sac_networks,
        hidden_layer_sizes=arch,
        activation=linen.relu,
        policy_network_kernel_init_fn=torch_kernel_init,
        q_network_kernel_init_fn=torch_kernel_init,
    )
    prefill = -(-hp["learning_starts"] // n_envs) * n_envs  # Brax's prefill, rounded up to whole vec-env steps
    steps_per_epoch = max(1, math.ceil((sizes["timesteps"] - prefill) / n_envs / cfg["phases"])) * n_envs
    kwargs = dict(
        num_timesteps=sizes["timesteps"],
        episode_length=int(env.task.max_episode_steps),
        action_repeat=1,
        num_envs=n_envs,
        learning_rate=hp["learning_rate"],
        discounting=hp["gamma"],
        batch_size=hp["batch_size"],
        tau=hp["tau"],
        min_replay_size=hp["learning_starts"],
        max_replay_size=hp["buffer_size"],
        grad_updates_per_step=hp["gradient_steps"],
        reward_scaling=1.0,
        normalize_observations=False,
        num_evals=cfg["phases"] + 1,
        deterministic_eval=True,
        num_eval_envs=1,
        seed=cfg["seed"],
    )
    record, epochs, train_wall = _brax_train_and_evaluate(
        sac.train, env, BraxView, NullEnv, network_factory, kwargs, steps_per_epoch, cfg
    )
    network = dict(hidden=arch, activation="relu", distribution="tanh normal", init="variance_scaling(1/3, fan_in, uniform)")
    record.update(
        env_steps=prefill + len(epochs) * steps_per_epoch,
        train_wall_s=train_wall,
        jax_compat=shim,
        received=dict(kwargs, network=network),
    )
    return record


def seeds_job(cfg: dict[str, Any], n_seeds: int) -> dict[str, Any]:
    """``train_seeds(SAC, env, seeds=range(n_seeds))``: wall time of the chunks after the first."""
    import numpy as np

    from sbx_fast import SAC, train_seeds
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    n_envs = cfg["seeds_n_envs"]
    sizes = vec_sizes(n_envs, cfg["seeds_timesteps"], cfg["seeds_chunks"])
    kwargs = sac_common(cfg, n_envs, sizes["timesteps"])
    start = time.perf_counter()
    result = train_seeds(
        SAC,
        ElasticQuadrupedMJX(),
        seeds=range(n_seeds),
        total_timesteps=sizes["timesteps"],
        n_envs=n_envs,
        chunk_steps=sizes["chunk"],
        **kwargs,
    )
    train_wall = time.perf_counter() - start
    steps = [n * n_envs * n_seeds for n in result.chunk_steps]  # over all seeds
    record = steady(steps, list(result.chunk_seconds))
    finals = [float(np.mean(c["ep_returns"][-10:])) for c in result.curves if len(c["ep_returns"])]
    record.update(
        n_seeds=n_seeds,
        env_steps=sizes["timesteps"] * n_seeds,
        train_wall_s=train_wall,
        chunk_seconds=[round(s, 3) for s in result.chunk_seconds],
        training_return=float(np.mean(finals)) if finals else None,
        received=dict(n_envs=n_envs, chunk_steps=sizes["chunk"], total_timesteps=sizes["timesteps"], **kwargs),
    )
    return record


WORKERS: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
    "ppo_sbx_fast": ppo_sbx_fast,
    "ppo_brax": ppo_brax,
    "sac_sbx_fast": sac_sbx_fast,
    "sac_brax": sac_brax,
    "seeds_1": lambda cfg: seeds_job(cfg, 1),
    "seeds_n": lambda cfg: seeds_job(cfg, cfg["seeds_n"]),
}


def run_worker(spec: str) -> None:
    """Run one job in this process and print its record as one ``@@MJX`` JSON line."""
    job = json.loads(spec)
    name, cfg = job["job"], job["cfg"]
    process_start = time.perf_counter()
    import jax

    device = jax.devices()[0]
    record: dict[str, Any] = {"job": name, "ok": False}
    try:
        record.update(WORKERS[name](cfg))
        record["ok"] = True
    except Exception as error:  # the parent reports it in the job's row and goes on
        import traceback

        traceback.print_exc()
        record["error"] = f"{type(error).__name__}: {error}"[:500]
    record.update(
        device=f"{device.platform}: {device.device_kind}",
        n_devices=jax.device_count(),
        jax=jax.__version__,
        process_s=time.perf_counter() - process_start,
        loadavg=os.getloadavg()[0],
    )
    print(TAG + json.dumps(record, default=str), flush=True)


# ---------------------------------------------------------------------------------------------
# The parent: jobs in subprocesses, the report
# ---------------------------------------------------------------------------------------------


def launch(name: str, cfg: dict[str, Any], timeout: float, log_path: Path | None) -> dict[str, Any]:
    """Run one job in a fresh process (its own session, killed as a group on timeout).

    :return: the job's record (``ok`` False with ``error`` on a crash or a timeout).
    """
    spec = json.dumps({"job": name, "cfg": cfg})
    command = [sys.executable, os.path.abspath(__file__), "--worker", spec]
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
        output += f"\n[timed out after {timeout:.0f} s]"
    if log_path is not None:
        log_path.write_text(output)
    wall = time.perf_counter() - start
    for line in reversed(output.splitlines()):
        if line.startswith(TAG):
            record = json.loads(line[len(TAG) :])
            record["job_wall_s"] = wall
            return record
    tail = " | ".join(line for line in output.splitlines()[-4:] if line.strip())
    reason = f"no result in {timeout:.0f} s (timed out)" if proc.returncode in (-9, None) else f"exit {proc.returncode}"
    return {"job": name, "ok": False, "error": f"{reason}: {tail}"[:500], "job_wall_s": wall}


def _fmt(value: Any, spec: str = ",.0f") -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def setup_text(name: str, cfg: dict[str, Any]) -> str:
    """One cell describing the job's size."""
    part = JOBS[name][0]
    if part == "ppo":
        s = ppo_sizes(cfg)
        return (
            f"{cfg['ppo_n_envs']} envs x {cfg['ppo_n_steps']} steps, {s['iterations']} iterations, "
            f"batch {cfg['ppo_batch_size']}, {cfg['ppo_epochs']} epochs, net {cfg['ppo_net']}"
            + (f", {cfg['ppo_chunk_iterations']} iterations per call" if name == "ppo_sbx_fast" else "")
        )
    if part == "sac":
        n = cfg["sac_n_envs"]
        return f"{n} envs, UTD {max(1, round(cfg['sac_utd'] * n)) / n:g}, batch {cfg['sac_batch_size']}, net {cfg['sac_net']}"
    n_seeds, n = (1 if name == "seeds_1" else cfg["seeds_n"]), cfg["seeds_n_envs"]
    return (
        f"{n_seeds} seed(s) x {n} envs, {cfg['seeds_timesteps']} steps per seed, UTD {max(1, round(cfg['sac_utd'] * n)) / n:g}"
    )


def row(name: str, cfg: dict[str, Any], record: dict[str, Any] | None) -> str:
    """One markdown row (``None``: not run)."""
    part, label = JOBS[name]
    if name == "seeds_n":
        label = label.replace("N seeds", f"{cfg['seeds_n']} seeds")
    cells = [part, label, setup_text(name, cfg)]
    if record is None or not record.get("ok"):
        reason = "not run" if record is None else f"failed: {record.get('error', '?')}"
        return "| " + " | ".join(cells + ["-"] * 8 + [reason.replace("|", "/")]) + " |"
    ev = record.get("eval")
    ret = (
        f"{ev['return_mean']:.2f} ± {ev['return_std']:.2f}"
        if ev
        else f"training: {_fmt(record.get('training_return'), '.2f')}"
    )
    notes = []
    if record.get("epoch_sps"):
        notes.append(f"Brax sps per epoch {record['epoch_sps']}")
    if record.get("chunk_seconds"):
        notes.append(f"chunk s {record['chunk_seconds']}")
    if record.get("jax_compat"):
        notes.append(record["jax_compat"])
    cells += [
        _fmt(record["steady_sps"]), _fmt(record["first_call_s"], ".1f"), _fmt(record["compile_est_s"], ".1f"),
        _fmt(record.get("timed_s"), ".1f"), _fmt(record.get("train_wall_s"), ".1f"), _fmt(record.get("env_steps")),
        ret, _fmt(ev["length_mean"], ".0f") if ev else "-", "; ".join(notes),
    ]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def ratios(records: dict[str, dict[str, Any]]) -> list[str]:
    """The headline ratios, where both sides ran."""

    def ok(name: str) -> dict[str, Any] | None:
        record = records.get(name)
        return record if record and record.get("ok") else None

    lines = []
    for part in ("ppo", "sac"):
        mine, theirs = ok(f"{part}_sbx_fast"), ok(f"{part}_brax")
        if mine and theirs:
            lines.append(
                f"- {part.upper()}: sbx_fast / Brax steady env steps/s = {mine['steady_sps'] / theirs['steady_sps']:.2f}; "
                f"returns {mine['eval']['return_mean']:.2f} vs {theirs['eval']['return_mean']:.2f}"
            )
    one, many = ok("seeds_1"), ok("seeds_n")
    if one and many:
        lines.append(
            f"- Seeds: wall({many['n_seeds']}) / wall(1) = {many['timed_s'] / one['timed_s']:.2f} for the same per-seed "
            f"budget (chunks after the first; target on a GPU <= 2); aggregate env steps/s "
            f"{many['steady_sps'] / one['steady_sps']:.1f}x"
        )
    return lines


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def _gpus() -> str:
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=20,
        )
        return "; ".join(line.strip() for line in out.stdout.splitlines() if line.strip()) or "none found by nvidia-smi"
    except (OSError, subprocess.SubprocessError):
        return "none (no nvidia-smi)"


def header(cfg: dict[str, Any], command: str, records: dict[str, dict[str, Any]], gpus: str) -> list[str]:
    """The report's header: machine, versions, command, hyperparameters, differences."""
    devices = sorted({r["device"] for r in records.values() if r.get("device")})
    shims = sorted({r["jax_compat"] for r in records.values() if r.get("jax_compat")})
    loads = [r["loadavg"] for r in records.values() if "loadavg" in r]
    versions = ", ".join(f"{p} {_version(p)}" for p in ("jax", "jaxlib", "brax", "mujoco", "mujoco-mjx", "flax", "optax"))
    ppo, sac = ppo_common(cfg), sac_common(cfg, cfg["sac_n_envs"], 0)
    lines = [
        "# MJX elastic quadruped (trot): sbx_fast device driver vs Brax training agents",
        "",
        f"- Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; GPU: {gpus}; "
        f"JAX device: {', '.join(devices) or '-'}; Python {platform.python_version()}",
        f"- Versions: {versions}; JAX compatibility for brax: {', '.join(shims) or '-'}",
        f"- Command: `{command}`",
        f"- 1-minute load average seen by the workers: {min(loads):.2f} to {max(loads):.2f}" if loads else "- Load: -",
        f"- Phases: {cfg['phases']} (the first, with the compile, is left out of env steps/s); evaluation: "
        f"{cfg['eval_worlds']} worlds x 1 episode (<= 300 steps), deterministic policy, reset seed {cfg['eval_seed']}; "
        f"training seed {cfg['seed']}",
        f"- PPO (both): {json.dumps(ppo)}",
        f"- SAC (both): {json.dumps({k: v for k, v in sac.items() if k != 'buffer_size'})}, buffer = all env steps, "
        "ent_coef auto (1.0 at start)",
        "",
        "Differences that are not matched:",
        "",
    ]
    for part in ("ppo", "sac", "seeds"):
        lines += [f"- **{part}**: {text}" for text in DIFFERENCES[part]]
    return lines


def write_report(path: Path | None, lines: list[str], records: dict[str, dict[str, Any]]) -> None:
    """Rewrite the markdown report and its jsonl of raw records."""
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    with open(path.with_suffix(".jsonl"), "w") as f:
        for record in records.values():
            f.write(json.dumps(record, default=str) + "\n")


def report_lines(cfg: dict[str, Any], command: str, jobs: list[str], records: dict[str, dict], gpus: str) -> list[str]:
    """Header, table (every planned job: its result, its failure, or "not run") and ratios."""
    lines = header(cfg, command, records, gpus) + [
        "",
        "| part | library | setup | env steps/s (excl. compile) | first phase (s) | compile est. (s) | timed (s) "
        "| train wall (s) | env steps | eval return (mean ± std over worlds) | ep. length | notes |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    lines += [row(name, cfg, records.get(name)) for name in jobs]
    summary = ratios(records)
    lines += [""] + summary if summary else []
    received = [
        f"- {name}: `{json.dumps(records[name]['received'], default=str)}`"
        for name in jobs
        if "received" in records.get(name, {})
    ]
    return lines + (["", "What each library received (its own argument names):", ""] + received if received else [])


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command line; every size defaults to the chosen preset's value."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--parts", default="ppo,sac,seeds", help="comma-separated subset of ppo,sac,seeds")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--quick", action="store_true", help="short CPU run (tiny nets, few steps)")
    group.add_argument("--gpu", action="store_true", help="the default: one H100 run of about 350 s")
    p.add_argument("--out", type=Path, default=None, help="markdown report (raw records in FILE.jsonl, logs in FILE.logs/)")
    p.add_argument("--n-envs", type=int, default=None, help="shorthand: n_envs of the ppo and sac parts")
    p.add_argument("--timesteps", type=int, default=None, help="shorthand: env steps of the ppo and sac parts")
    for key in PRESETS["gpu"]:
        kind = type(PRESETS["gpu"][key])
        p.add_argument(
            "--" + key.replace("_", "-"),
            type=kind,
            default=None,
            help=f"(gpu {PRESETS['gpu'][key]}, quick {PRESETS['quick'][key]})",
        )
    p.add_argument("--seed", type=int, default=0, help="training seed of both libraries")
    p.add_argument("--eval-seed", type=int, default=1234, help="seed of the evaluation's reset keys")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    return p.parse_args(argv)


def config(args: argparse.Namespace) -> dict[str, Any]:
    """The run's settings: the preset, then the shorthands, then explicit options."""
    cfg = dict(PRESETS["quick" if args.quick else "gpu"])
    for part in ("ppo", "sac"):
        if args.n_envs is not None:
            cfg[f"{part}_n_envs"] = args.n_envs
        if args.timesteps is not None:
            cfg[f"{part}_timesteps"] = args.timesteps
    for key in PRESETS["gpu"]:
        value = getattr(args, key)
        if value is not None:
            cfg[key] = value
    cfg.update(seed=args.seed, eval_seed=args.eval_seed)
    return cfg


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.worker is not None:
        run_worker(args.worker)
        return
    cfg = config(args)
    parts = [s.strip() for s in args.parts.split(",") if s.strip()]
    unknown = [s for s in parts if s not in PART_JOBS]
    if unknown:
        raise SystemExit(f"unknown part(s) {unknown}; choose from {sorted(PART_JOBS)}")
    if "ppo" in parts:
        ppo_sizes(cfg)  # refuse an impossible minibatch layout before any job starts
    jobs = [name for part in parts for name in PART_JOBS[part]]
    command = "python " + " ".join(shlex.quote(a) for a in sys.argv)
    log_dir = args.out.with_suffix(".logs") if args.out else None
    if log_dir:
        log_dir.mkdir(parents=True, exist_ok=True)
    gpus, records = _gpus(), {}
    deadline = time.monotonic() + cfg["budget_s"] if cfg["budget_s"] > 0 else math.inf
    print("\n".join(header(cfg, command, records, gpus)), flush=True)
    for name in jobs:
        left = deadline - time.monotonic()
        if left < 20:
            print(f"{name}: not run (budget of {cfg['budget_s']} s spent)", flush=True)
            continue
        timeout = min(cfg[f"timeout_{JOBS[name][0]}"], left)
        print(f"\n[{name}] running (limit {timeout:.0f} s) ...", flush=True)
        records[name] = launch(name, cfg, timeout, log_dir / f"{name}.log" if log_dir else None)
        print(row(name, cfg, records[name]), f"({records[name].get('job_wall_s', 0):.0f} s)", flush=True)
        write_report(args.out, report_lines(cfg, command, jobs, records, gpus), records)
    print("\n" + "\n".join(report_lines(cfg, command, jobs, records, gpus)), flush=True)
    write_report(args.out, report_lines(cfg, command, jobs, records, gpus), records)


if __name__ == "__main__":
    main()
