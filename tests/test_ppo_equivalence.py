"""One update of sbx_fast's PPO equals Stable-Baselines3's from the same weights and the same rollout.

For each env (Pendulum-v1: Box actions, a Gaussian with a state-independent log_std; CartPole-v1: Discrete), an SB3
PPO and an sbx_fast PPO with the same hyperparameters (2 envs, so the env-major flattening of the rollout is
exercised); SB3's initial weights copied into sbx_fast; SB3 collects one rollout (``collect_rollouts``: real
episodes, truncations inside it) and sbx_fast gets the same buffer contents (observations, unclipped actions, rewards
with SB3's time-out bootstrap already in them, episode starts; last observations and dones); SB3's minibatch
permutation (``np.random.permutation`` in ``RolloutBuffer.get``) is patched to the one sbx_fast draws from its key;
one update (1 or 3 epochs of 8 minibatches of 64) in each; every parameter and every parameter's change from the
initial weights compared (1e-5 and 1e-2 relative), and the logged train/* metrics.

sbx_fast recomputes the values and log-probabilities of the collection (same weights, one batched pass) and GAE (its
compiled version) instead of reading them from SB3's buffer, so these are checked too.

Needs the bench extra (torch, stable-baselines3): ``pytest -m bench tests/test_ppo_equivalence.py``. What it reaches
into, beyond sbx_fast's public API: ``model._fns`` (``evaluate_actions``, ``train_on_rollout``,
``network.log_std_shape``), ``model._hyperparams()``, ``sbx_fast.common.rollout_buffer.RolloutData`` and the
parameter names of ``model.state.policy.params`` (``LAYOUT``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.bench
th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

N_ENVS = 2
HYPERPARAMETERS = dict(n_steps=256, batch_size=64, gae_lambda=0.95, gamma=0.99, ent_coef=0.01, vf_coef=0.5)
TOL_PARAM, TOL_DELTA, TOL_METRIC = 1e-5, 1e-2, 1e-4
# SB3 state_dict name -> sbx_fast params path (kernels transposed)
LAYOUT = {
    "mlp_extractor.policy_net.0": "pi_layers_0",
    "mlp_extractor.policy_net.2": "pi_layers_1",
    "mlp_extractor.value_net.0": "vf_layers_0",
    "mlp_extractor.value_net.2": "vf_layers_1",
    "action_net": "action_net",
    "value_net": "value_net",
}


def sb3_flat(model: Any) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy().astype(np.float64) for k, v in model.policy.state_dict().items()}


def sbx_fast_flat(params: Any) -> dict[str, np.ndarray]:
    p = params["params"]
    flat = {}
    if "log_std" in p:
        flat["log_std"] = np.asarray(p["log_std"], np.float64)
    for sb3, ours in LAYOUT.items():
        flat[f"{sb3}.weight"] = np.asarray(p[ours]["kernel"], np.float64).T
        flat[f"{sb3}.bias"] = np.asarray(p[ours]["bias"], np.float64)
    return flat


def load_into_sbx_fast(model: Any, init: dict[str, np.ndarray]) -> None:
    import jax.numpy as jnp

    params = {k: dict(v) if isinstance(v, dict) else v for k, v in model.state.policy.params["params"].items()}
    if "log_std" in params:
        params["log_std"] = jnp.asarray(init["log_std"], jnp.float32).reshape(params["log_std"].shape)
    for sb3, ours in LAYOUT.items():
        params[ours] = {
            "kernel": jnp.asarray(init[f"{sb3}.weight"].T, jnp.float32),
            "bias": jnp.asarray(init[f"{sb3}.bias"], jnp.float32),
        }
    model.state = model.state.replace(policy=model.state.policy.replace(params={"params": params}))


def compare(after: dict, ref: dict, init: dict) -> list[tuple[str, float, float]]:
    """(name, relative error of the parameter, relative error of its change from init)."""
    rows = []
    for name in ref:
        x, y, x0 = after[name], ref[name], init[name]
        rel = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        d_ref = y - x0
        floor = max(1e-4 * np.linalg.norm(y), 1e-30)
        rel_delta = np.linalg.norm((x - x0) - d_ref) / max(np.linalg.norm(d_ref), floor)
        rows.append((name, float(rel), float(rel_delta)))
    return rows


@pytest.mark.parametrize("epochs", [1, 3])
@pytest.mark.parametrize("env_id", ["Pendulum-v1", "CartPole-v1"])
def test_ppo_update_equals_sb3(env_id, epochs):
    import jax
    import jax.numpy as jnp
    import stable_baselines3.common.buffers as sb3_buffers
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.logger import configure

    from sbx_fast import PPO
    from sbx_fast.common.env_util import make_vec_env
    from sbx_fast.common.rollout_buffer import RolloutData

    kwargs = dict(HYPERPARAMETERS, n_epochs=epochs)
    sb3 = SB3PPO("MlpPolicy", sb3_make_vec_env(env_id, n_envs=N_ENVS, seed=0), seed=0, device="cpu", **kwargs)
    sb3.set_logger(configure(None, []))
    fast = PPO("MlpPolicy", make_vec_env(env_id, n_envs=N_ENVS, seed=0), seed=0, **kwargs)
    init = sb3_flat(sb3)
    load_into_sbx_fast(fast, init)
    assert max(r[1] for r in compare(sbx_fast_flat(fast.state.policy.params), init, init)) < 1e-6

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
    queue = [np.asarray(jax.random.permutation(k, n)) for k in epoch_keys]
    original = sb3_buffers.np.random.permutation
    sb3_buffers.np.random.permutation = lambda size: queue.pop(0) if size == n else original(size)
    threads = th.get_num_threads()
    try:
        th.set_num_threads(1)
        sb3.train()
    finally:
        sb3_buffers.np.random.permutation = original
        th.set_num_threads(threads)
    assert not queue, "SB3 drew an unexpected number of permutations"

    params = fast.state.policy.params
    flat_actions = jnp.asarray(actions.reshape(n, *actions.shape[2:]))
    values, log_probs, _ = fast._fns.evaluate_actions(params, jnp.asarray(obs.reshape(n, -1)), flat_actions)
    np.testing.assert_allclose(np.asarray(values).reshape(T, N_ENVS), sb3_values, atol=1e-5)
    np.testing.assert_allclose(np.asarray(log_probs).reshape(T, N_ENVS), sb3_log_probs, atol=1e-5)
    state, metrics = jax.jit(fast._fns.train_on_rollout)(fast.state, rollout, last_obs, last_dones, fast._hyperparams())

    rows = compare(sbx_fast_flat(state.policy.params), sb3_flat(sb3), init)
    bad = [f"{name}: {rel:.2e} / change {d:.2e}" for name, rel, d in rows if rel > TOL_PARAM or d > TOL_DELTA]
    logged = sb3.logger.name_to_value
    for key in ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction", "approx_kl"):
        a, b = float(metrics[key]), float(logged[f"train/{key}"])
        # policy_gradient_loss is a mean of terms of both signs (~1e-3): its error is relative to its terms' size
        if abs(a - b) > TOL_METRIC * max(abs(b), 1e-2):
            bad.append(f"train/{key}: sbx_fast {a:.8e}, SB3 {b:.8e}")
    worst = max(r[1] for r in rows), max(r[2] for r in rows)
    assert not bad, f"{env_id}, {epochs} epoch(s) (worst parameter {worst[0]:.2e}, change {worst[1]:.2e}):\n" + "\n".join(bad)
