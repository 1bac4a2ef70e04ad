#!/usr/bin/env python
"""Does sbx_fast's PPO update compute what Stable-Baselines3's does?

For each env (Pendulum-v1: Box actions, Gaussian with a state-independent log_std; CartPole-v1: Discrete
actions), builds an SB3 PPO and an sbx_fast PPO with the same hyperparameters (2 envs, so the env-major
flattening of the rollout is exercised), copies SB3's initial weights into sbx_fast, lets SB3 collect one
rollout (``collect_rollouts``: real episodes, truncations inside it), hands sbx_fast the same rollout buffer
contents (observations, unclipped actions, rewards with SB3's time-out bootstrap already in them, episode
starts; last observations and dones), patches SB3's minibatch permutation (``np.random.permutation`` in
``RolloutBuffer.get``) to the one sbx_fast draws from its key, runs one update (``--epochs`` epochs, one by
default) in each, and compares every parameter and every parameter's change from the initial weights.

What sbx_fast recomputes instead of reading from SB3's buffer: the values and log-probabilities at collection
time (same weights, one batched pass) and GAE (its compiled version); both therefore are checked too.

    /work/bench-venv/bin/python bench/ppo_equivalence.py                  # both envs, one epoch
    /work/bench-venv/bin/python bench/ppo_equivalence.py --epochs 3 --env CartPole-v1

Runs on CPU (JAX_PLATFORMS=cpu unless set). Exit status 0 when everything agreed within the tolerances.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

N_ENVS = 2
HYPERPARAMETERS = dict(n_steps=256, batch_size=64, gae_lambda=0.95, gamma=0.99, ent_coef=0.01, vf_coef=0.5)

# SB3 state_dict name -> sbx_fast params path (kernels transposed)
LAYOUT = {
    "mlp_extractor.policy_net.0": "pi_layers_0",
    "mlp_extractor.policy_net.2": "pi_layers_1",
    "mlp_extractor.value_net.0": "vf_layers_0",
    "mlp_extractor.value_net.2": "vf_layers_1",
    "action_net": "action_net",
    "value_net": "value_net",
}


def sb3_flat(model) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy().astype(np.float64) for k, v in model.policy.state_dict().items()}


def sbx_fast_flat(params) -> dict[str, np.ndarray]:
    p = params["params"]
    flat = {}
    if "log_std" in p:
        flat["log_std"] = np.asarray(p["log_std"], np.float64)
    for sb3, ours in LAYOUT.items():
        flat[f"{sb3}.weight"] = np.asarray(p[ours]["kernel"], np.float64).T
        flat[f"{sb3}.bias"] = np.asarray(p[ours]["bias"], np.float64)
    return flat


def load_into_sbx_fast(model, init: dict[str, np.ndarray]) -> None:
    import jax.numpy as jnp

    params = {k: dict(v) if isinstance(v, dict) else v for k, v in model.state.policy.params["params"].items()}
    if "log_std" in params:
        params["log_std"] = jnp.asarray(init["log_std"], jnp.float32).reshape(params["log_std"].shape)
    for sb3, ours in LAYOUT.items():
        params[ours] = {
            "kernel": jnp.asarray(init[f"{sb3}.weight"].T, jnp.float32),
            "bias": jnp.asarray(init[f"{sb3}.bias"], jnp.float32),
        }
    policy = model.state.policy.replace(params={"params": params})
    model.state = model.state.replace(policy=policy)


def compare(after: dict, ref: dict, init: dict) -> list[tuple[str, float, float]]:
    rows = []
    for name in ref:
        x, y, x0 = after[name], ref[name], init[name]
        rel = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        d_ref = y - x0
        floor = max(1e-4 * np.linalg.norm(y), 1e-30)
        rel_delta = np.linalg.norm((x - x0) - d_ref) / max(np.linalg.norm(d_ref), floor)
        rows.append((name, float(rel), float(rel_delta)))
    return rows


def run(env_id: str, epochs: int, seed: int, tol_param: float, tol_delta: float) -> bool:
    import jax
    import jax.numpy as jnp
    import stable_baselines3.common.buffers as sb3_buffers
    import torch as th
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.logger import configure as sb3_configure

    from sbx_fast import PPO
    from sbx_fast.common.env_util import make_vec_env
    from sbx_fast.common.rollout_buffer import RolloutData

    kwargs = dict(HYPERPARAMETERS, n_epochs=epochs)
    sb3 = SB3PPO("MlpPolicy", sb3_make_vec_env(env_id, n_envs=N_ENVS, seed=seed), seed=seed, device="cpu", **kwargs)
    sb3.set_logger(sb3_configure(None, []))
    fast = PPO("MlpPolicy", make_vec_env(env_id, n_envs=N_ENVS, seed=seed), seed=seed, **kwargs)
    init = sb3_flat(sb3)
    load_into_sbx_fast(fast, init)
    loaded = max(r[1] for r in compare(sbx_fast_flat(fast.state.policy.params), init, init))

    # SB3 collects one rollout; its buffer then holds GAE's advantages and returns too.
    _, callback = sb3._setup_learn(N_ENVS * kwargs["n_steps"], None)
    assert sb3.collect_rollouts(sb3.env, callback, sb3.rollout_buffer, n_rollout_steps=kwargs["n_steps"])
    buf = sb3.rollout_buffer
    T = kwargs["n_steps"]
    actions = buf.actions.astype(np.float32)
    if not fast._fns.network.log_std_shape:  # Discrete: SB3 stores (T, n_envs, 1) floats, sbx_fast int32 indices
        actions = actions.reshape(T, N_ENVS).astype(np.int32)
    obs = buf.observations.astype(np.float32)
    rollout = RolloutData(
        observations=obs,
        actions=actions,
        rewards=buf.rewards.astype(np.float32),  # the time-out bootstrap is already added by SB3's collection
        episode_starts=buf.episode_starts.astype(np.float32),
        timeout_observations=np.zeros_like(obs),
        timeouts=np.zeros((T, N_ENVS), np.float32),
    )
    last_obs = np.asarray(sb3._last_obs, np.float32)
    last_dones = np.asarray(sb3._last_episode_starts, np.float32)
    sb3_values, sb3_log_probs = buf.values.copy(), buf.log_probs.copy()  # train() flattens the buffer in place

    # sbx_fast's minibatch permutations, which SB3's buffer then uses (one np.random.permutation per epoch)
    n = T * N_ENVS
    _, *epoch_keys = jax.random.split(fast.state.key, epochs + 1)
    permutations = [np.asarray(jax.random.permutation(k, n)) for k in epoch_keys]
    queue = list(permutations)
    original = sb3_buffers.np.random.permutation
    sb3_buffers.np.random.permutation = lambda size: queue.pop(0) if size == n else original(size)
    try:
        th.set_num_threads(1)
        sb3.train()
    finally:
        sb3_buffers.np.random.permutation = original
    assert not queue, "SB3 drew an unexpected number of permutations"
    after_sb3 = sb3_flat(sb3)

    hp = fast._hyperparams()
    # the values and GAE sbx_fast computes, against SB3's buffer
    params = fast.state.policy.params
    flat_obs = jnp.asarray(obs.reshape(n, -1))
    values, log_probs, _ = fast._fns.evaluate_actions(params, flat_obs, jnp.asarray(actions.reshape(n, *actions.shape[2:])))
    v_err = np.max(np.abs(np.asarray(values).reshape(T, N_ENVS) - sb3_values))
    lp_err = np.max(np.abs(np.asarray(log_probs).reshape(T, N_ENVS) - sb3_log_probs))
    state, metrics = jax.jit(fast._fns.train_on_rollout)(fast.state, rollout, last_obs, last_dones, hp)
    after_fast = sbx_fast_flat(state.policy.params)

    print(f"\n== {env_id}: sbx_fast vs SB3 PPO, {epochs} epoch(s) of {n // kwargs['batch_size']} minibatches, {N_ENVS} envs")
    print(f"weights copied into sbx_fast and read back: worst relative error {loaded:.2e}")
    print(f"collection values: max |diff| {v_err:.2e}; log-probs: max |diff| {lp_err:.2e}")
    rows = compare(after_fast, after_sb3, init)
    ok = True
    print(f"{'parameter (SB3 name)':34s} {'rel err':>10s} {'rel err of change':>18s}")
    for name, rel, rel_delta in rows:
        bad = rel > tol_param or rel_delta > tol_delta
        ok &= not bad
        print(f"{name:34s} {rel:10.2e} {rel_delta:18.2e}{'   <-- MISMATCH' if bad else ''}")
    logged = sb3.logger.name_to_value
    for key in ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction", "approx_kl"):
        a, b = float(metrics[key]), float(logged[f"train/{key}"])
        print(f"train/{key:22s} sbx_fast {a: .8e}  SB3 {b: .8e}  rel {abs(a - b) / max(abs(b), 1e-8):.2e}")
    worst = max(r[1] for r in rows), max(r[2] for r in rows)
    print(f"worst: parameter {worst[0]:.2e} (tol {tol_param:g}), change {worst[1]:.2e} (tol {tol_delta:g})")
    print("-> " + ("OK" if ok else "MISMATCH"))
    return ok


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", action="append", help="env id (repeatable; default Pendulum-v1 and CartPole-v1)")
    p.add_argument("--epochs", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tol-param", type=float, default=1e-5, help="relative error allowed on parameters")
    p.add_argument("--tol-delta", type=float, default=1e-2, help="relative error allowed on parameter changes")
    args = p.parse_args(argv)
    ok = True
    for env_id in args.env or ["Pendulum-v1", "CartPole-v1"]:
        ok &= run(env_id, args.epochs, args.seed, args.tol_param, args.tol_delta)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
