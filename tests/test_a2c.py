"""A2C: the loss and PyTorch's RMSprop against NumPy, every action space with one and two envs, Dict observations,
gSDE, SB3's logger keys, save/load, the device driver on the JAX Pendulum, learning CartPole, and (bench) one update
against Stable-Baselines3's A2C from the same weights and rollout."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from gymnasium import spaces

from sbx_fast import A2C
from sbx_fast.agents.a2c.core import A2CFunctions, a2c_losses, torch_rmsprop_kwargs
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.rollout_buffer import RolloutData
from sbx_fast.drivers.contract import OnPolicyCore

# Tiny networks and rollouts: each run is a fraction of a second plus one compilation.
TINY = dict(n_steps=8, policy_kwargs=dict(net_arch=[16]))

ACTION_SPACES = {
    "box": spaces.Box(-2.0, 2.0, (2,), np.float32),
    "discrete": spaces.Discrete(3),
    "multidiscrete": spaces.MultiDiscrete([2, 3]),
    "multibinary": spaces.MultiBinary(3),
}
LOGGED = ("entropy_loss", "policy_loss", "value_loss", "explained_variance", "n_updates", "learning_rate")


def _vec_env(make_env, n_envs: int, name: str = "box", **kwargs):
    return make_vec_env(lambda: make_env(name, **kwargs), n_envs=n_envs, seed=0)


# -- the math against NumPy ------------------------------------------------------------------------


@pytest.mark.parametrize("normalize", [False, True])
def test_losses_match_numpy(normalize):
    rng = np.random.default_rng(0)
    adv, log_prob, entropy, values, returns = (rng.normal(size=12).astype(np.float32) for _ in range(5))
    pg, vf, ent = a2c_losses(*(jnp.asarray(x) for x in (adv, log_prob, entropy, values, returns)), jnp.ones(12), normalize)
    a = (adv - adv.mean()) / (adv.std(ddof=1) + 1e-8) if normalize else adv
    np.testing.assert_allclose(float(pg), -np.mean(a * log_prob), rtol=1e-5)
    np.testing.assert_allclose(float(vf), np.mean((returns - values) ** 2), rtol=1e-5)
    np.testing.assert_allclose(float(ent), -np.mean(entropy), rtol=1e-5)


def test_loss_combines_the_terms_with_the_coefficients(make_env):
    model = A2C("MlpPolicy", _vec_env(make_env, 1), seed=0, ent_coef=0.3, vf_coef=0.7, **TINY)
    fns: A2CFunctions = model._fns
    assert isinstance(fns, OnPolicyCore)
    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, (6, 3)).astype(np.float32)
    batch = fns.make_batch(
        obs.reshape(3, 2, 3),
        rng.normal(size=(3, 2, 2)).astype(np.float32),
        rng.normal(size=(3, 2)).astype(np.float32),
        np.zeros((3, 2), np.float32),
        rng.normal(size=(3, 2)).astype(np.float32),
        np.zeros((3, 2), np.float32),
        rng.normal(size=2).astype(np.float32),
        np.zeros(2, np.float32),
    )
    params = model.state.policy.params
    loss, metrics = fns.loss(params, batch, jnp.ones(6), model._hyperparams())
    values, log_prob, entropy = (np.asarray(x) for x in fns.evaluate_actions(params, batch.observations, batch.actions))
    adv, ret = np.asarray(batch.advantages), np.asarray(batch.returns)
    pg, vf, ent = -np.mean(adv * log_prob), np.mean((ret - values) ** 2), -np.mean(entropy)
    np.testing.assert_allclose(
        [float(metrics[k]) for k in ("policy_loss", "value_loss", "entropy_loss")], [pg, vf, ent], rtol=1e-5
    )
    np.testing.assert_allclose(float(loss), pg + 0.3 * ent + 0.7 * vf, rtol=1e-5)


def test_rmsprop_is_torchs():
    """optax.rmsprop with torch_rmsprop_kwargs takes PyTorch's RMSprop steps: v = a v + (1 - a) g^2 from 0,
    p -= lr g / (sqrt(v) + eps), eps outside the root (optax's default puts it inside)."""
    lr, alpha, eps = 7e-4, 0.99, 1e-5
    tx = optax.inject_hyperparams(optax.rmsprop)(learning_rate=lr, **torch_rmsprop_kwargs(alpha, eps))
    rng = np.random.default_rng(0)
    p = rng.normal(size=5)
    params, v = jnp.asarray(p, jnp.float32), np.zeros(5)
    state = tx.init(params)
    for _ in range(4):
        g = rng.normal(size=5) * 1e-3  # small gradients: where eps inside or outside the root differ most
        updates, state = tx.update(jnp.asarray(g, jnp.float32), state, params)
        params = optax.apply_updates(params, updates)
        v = alpha * v + (1 - alpha) * g**2
        p = p - lr * g / (np.sqrt(v) + eps)
    np.testing.assert_allclose(np.asarray(params), p, rtol=1e-6, atol=1e-7)


def test_defaults_and_optimizers(make_env):
    env = _vec_env(make_env, 1)
    model = A2C("MlpPolicy", env, _init_setup_model=False)
    assert (model.learning_rate, model.n_steps, model.gamma, model.gae_lambda) == (7e-4, 5, 0.99, 1.0)
    assert (model.ent_coef, model.vf_coef, model.max_grad_norm, model.normalize_advantage) == (0.0, 0.5, 0.5, False)
    assert model.policy_kwargs == dict(optimizer_class=optax.rmsprop, optimizer_kwargs=torch_rmsprop_kwargs(0.99, 1e-5))
    assert A2C("MlpPolicy", env, rms_prop_eps=1e-3, _init_setup_model=False).policy_kwargs["optimizer_kwargs"]["eps"] == 1e-3
    assert A2C("MlpPolicy", env, use_rms_prop=False, _init_setup_model=False).policy_kwargs == {}  # Adam, eps 1e-5
    own = A2C("MlpPolicy", env, policy_kwargs=dict(optimizer_class=optax.sgd), _init_setup_model=False)
    assert own.policy_kwargs == dict(optimizer_class=optax.sgd)  # the policy's own optimizer wins, as in SB3
    for use_rms_prop, name in ((True, "rms"), (False, "adam")):
        tiny = dict(TINY, policy_kwargs=dict(net_arch=[16]))
        opt_state = A2C("MlpPolicy", env, use_rms_prop=use_rms_prop, **tiny).state.policy.opt_state[1]
        assert any(name in type(s).__name__.lower() for s in jax.tree_util.tree_leaves(opt_state, is_leaf=_is_state))


def _is_state(x) -> bool:
    return type(x).__name__.startswith("ScaleBy")


# -- runs ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("space_name", list(ACTION_SPACES))
def test_action_spaces(make_env, space_name, n_envs):
    space = ACTION_SPACES[space_name]
    env = _vec_env(make_env, n_envs, action_space=space)
    model = A2C("MlpPolicy", env, seed=0, **TINY)
    model.learn(total_timesteps=3 * 8 * n_envs)
    assert model.num_timesteps == 3 * 8 * n_envs
    assert model._n_updates == 3
    obs = env.reset()
    for deterministic in (True, False):
        actions, _ = model.predict(obs, deterministic=deterministic)
        assert actions.shape == (n_envs, *space.shape)
        assert all(space.contains(a) for a in actions)
    keys = model.logger.name_to_value
    for key in LOGGED:
        assert f"train/{key}" in keys, key
    assert ("train/std" in keys) == (space_name == "box")
    assert keys["train/n_updates"] == 3
    assert np.isfinite(float(keys["train/value_loss"]))
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(model.state))


def test_dict_observations(make_env):
    model = A2C("MultiInputPolicy", make_env("dict"), seed=0, **TINY)
    model.learn(total_timesteps=16)
    obs, _ = make_env("dict").reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,)


def test_one_update_per_rollout_moves_the_parameters(make_env):
    model = A2C("MlpPolicy", _vec_env(make_env, 2), seed=0, normalize_advantage=True, **TINY)
    before = [np.asarray(x) for x in jax.tree_util.tree_leaves(model.state.policy.params)]
    model.learn(total_timesteps=16)
    after = [np.asarray(x) for x in jax.tree_util.tree_leaves(model.state.policy.params)]
    assert model._n_updates == 1
    assert any(not np.array_equal(a, b) for a, b in zip(before, after, strict=True))
    assert model._driver.jit_train._cache_size() == 1
    model.learn(total_timesteps=32, reset_num_timesteps=False)
    assert model._n_updates == 3 and model._driver.jit_train._cache_size() == 1


@pytest.mark.parametrize("sde_sample_freq", [-1, 4])
def test_gsde(make_env, sde_sample_freq):
    env = _vec_env(make_env, 2, action_space=ACTION_SPACES["box"])
    model = A2C("MlpPolicy", env, use_sde=True, sde_sample_freq=sde_sample_freq, seed=0, **TINY)
    assert model.state.policy.params["params"]["log_std"].shape == (16, 2)  # (latent_dim, action_dim): full_std
    model.learn(total_timesteps=32)
    assert model._n_updates == 2 and "train/std" in model.logger.name_to_value
    with pytest.raises((AssertionError, ValueError), match="Box action space"):
        A2C("MlpPolicy", _vec_env(make_env, 1, action_space=spaces.Discrete(3)), use_sde=True, **TINY)


def test_save_load_round_trip(make_env, tmp_path):
    env = _vec_env(make_env, 1, action_space=ACTION_SPACES["box"])
    model = A2C("MlpPolicy", env, seed=0, rms_prop_eps=1e-4, **TINY)
    model.learn(total_timesteps=16)
    obs = env.reset()
    expected, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "a2c")
    loaded = A2C.load(tmp_path / "a2c", env=env)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    assert loaded.n_steps == 8 and loaded.policy_kwargs["optimizer_kwargs"]["eps"] == 1e-4
    for a, b in zip(jax.tree_util.tree_leaves(loaded.state), jax.tree_util.tree_leaves(model.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # the optimizer state too
    loaded.learn(total_timesteps=8)  # trains on after loading (the update count was saved, as in SB3)
    assert loaded._n_updates == 3
    predict_only = A2C.load(tmp_path / "a2c")
    np.testing.assert_array_equal(predict_only.predict(obs, deterministic=True)[0], expected)


def test_device_driver_on_the_jax_pendulum():
    from sbx_fast.envs.pendulum import Pendulum

    model = A2C("MlpPolicy", Pendulum(), n_envs=8, seed=0, policy_kwargs=dict(net_arch=[16]))
    assert model._driver.on_device
    model.learn(total_timesteps=400, log_interval=1)  # 10 updates of 5 steps x 8 worlds
    assert model.num_timesteps == 400 and model._n_updates == 10
    keys = model.logger.name_to_value
    assert keys["train/n_updates"] == 10 and "train/std" in keys
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(model.state))
    actions, _ = model.predict(np.zeros((3, 3), np.float32), deterministic=True)
    assert actions.shape == (3, 1)


def test_learns_cartpole():
    """RL Zoo's CartPole-v1 hyperparameters for A2C (8 envs, ent_coef 0, SB3's defaults otherwise: n_steps 5,
    RMSprop at 7e-4), 30k of the zoo's 500k steps. Deterministic returns over 10 episodes at 30k on a 2-core AMD
    EPYC: seeds 0-5 gave 423, 500, 375, 352, 490, 414 (seed 1: 464 at 20k, 483 at 40k), each in 15-25 s."""
    start = time.perf_counter()
    model = A2C("MlpPolicy", make_vec_env("CartPole-v1", n_envs=8, seed=1), ent_coef=0.0, seed=1)
    model.learn(total_timesteps=30_000)
    mean_return, _ = evaluate_policy(model, make_vec_env("CartPole-v1", n_envs=1, seed=100), n_eval_episodes=10)
    assert mean_return >= 200, f"{mean_return} after {time.perf_counter() - start:.0f} s"


# -- one update against Stable-Baselines3 ----------------------------------------------------------

# SB3 state_dict name -> sbx_fast params path (kernels transposed)
LAYOUT = {
    "mlp_extractor.policy_net.0": "pi_layers_0",
    "mlp_extractor.policy_net.2": "pi_layers_1",
    "mlp_extractor.value_net.0": "vf_layers_0",
    "mlp_extractor.value_net.2": "vf_layers_1",
    "action_net": "action_net",
    "value_net": "value_net",
}


def _sb3_flat(model) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy().astype(np.float64) for k, v in model.policy.state_dict().items()}


def _fast_flat(params) -> dict[str, np.ndarray]:
    p = params["params"]
    flat = {"log_std": np.asarray(p["log_std"], np.float64)} if "log_std" in p else {}
    for sb3, ours in LAYOUT.items():
        flat[f"{sb3}.weight"] = np.asarray(p[ours]["kernel"], np.float64).T
        flat[f"{sb3}.bias"] = np.asarray(p[ours]["bias"], np.float64)
    return flat


def _load_weights(model, init: dict[str, np.ndarray]) -> None:
    params = dict(model.state.policy.params["params"])
    if "log_std" in params:
        params["log_std"] = jnp.asarray(init["log_std"], jnp.float32).reshape(params["log_std"].shape)
    for sb3, ours in LAYOUT.items():
        params[ours] = {
            "kernel": jnp.asarray(init[f"{sb3}.weight"].T, jnp.float32),
            "bias": jnp.asarray(init[f"{sb3}.bias"], jnp.float32),
        }
    # The optimizer state stays the initial one: RMSprop's square average (and Adam's moments) start at 0 in both.
    policy = model.state.policy
    model.state = model.state.replace(policy=policy.replace(params={"params": params}))


EQUIVALENCE_CASES = {
    "cartpole-rmsprop": ("CartPole-v1", dict(use_rms_prop=True)),
    "cartpole-adam": ("CartPole-v1", dict(use_rms_prop=False)),
    "pendulum-rmsprop": ("Pendulum-v1", dict(use_rms_prop=True)),
    "pendulum-adam-normalized": ("Pendulum-v1", dict(use_rms_prop=False, normalize_advantage=True)),
    "pendulum-rmsprop-gsde": ("Pendulum-v1", dict(use_rms_prop=True, use_sde=True)),
    "cartpole-torch-rmsprop-class": ("CartPole-v1", dict(torch_class=True)),
}


@pytest.mark.bench
@pytest.mark.parametrize("case", list(EQUIVALENCE_CASES))
def test_one_update_equals_sb3(case):
    """SB3's A2C collects one rollout (2 envs, real episode ends); sbx_fast gets SB3's weights and the same rollout
    (rewards with SB3's time-out bootstrap in them) and runs one update; every parameter must agree to ~1e-5
    (relative), and so must each parameter's change (the update itself) and the logged losses. sbx_fast recomputes
    the collection values and GAE itself, so those are checked too. ``torch_class`` passes ``th.optim.RMSprop`` with
    SB3's A2C arguments explicitly to both (sbx_fast's PyTorch-optimizer translation)."""
    import torch as th
    from stable_baselines3 import A2C as SB3A2C
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.logger import configure as sb3_configure

    env_id, options = EQUIVALENCE_CASES[case]
    options = dict(options)
    n_envs, n_steps, seed = 2, 64, 0
    kwargs = dict(n_steps=n_steps, ent_coef=0.01, vf_coef=0.5, gae_lambda=0.95, learning_rate=7e-4, **options)
    fast_kwargs = dict(kwargs)
    if kwargs.pop("torch_class", False):
        torch_rmsprop = dict(optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(alpha=0.99, eps=1e-5, weight_decay=0))
        kwargs["policy_kwargs"] = fast_kwargs["policy_kwargs"] = torch_rmsprop
        fast_kwargs.pop("torch_class")
    th.manual_seed(seed)
    sb3 = SB3A2C("MlpPolicy", sb3_make_vec_env(env_id, n_envs=n_envs, seed=seed), seed=seed, device="cpu", **kwargs)
    sb3.set_logger(sb3_configure(None, []))
    fast = A2C("MlpPolicy", make_vec_env(env_id, n_envs=n_envs, seed=seed), seed=seed, **fast_kwargs)
    init = _sb3_flat(sb3)
    _load_weights(fast, init)

    _, callback = sb3._setup_learn(n_envs * n_steps, None)
    assert sb3.collect_rollouts(sb3.env, callback, sb3.rollout_buffer, n_rollout_steps=n_steps)
    buf = sb3.rollout_buffer
    actions = buf.actions.astype(np.float32)
    if not fast._fns.network.log_std_shape:  # Discrete: SB3 stores (T, n_envs, 1) floats, sbx_fast int32 indices
        actions = actions.reshape(n_steps, n_envs).astype(np.int32)
    obs = buf.observations.astype(np.float32)
    rollout = RolloutData(
        observations=obs,
        actions=actions,
        rewards=buf.rewards.astype(np.float32),  # SB3's collection already added the time-out bootstrap
        episode_starts=buf.episode_starts.astype(np.float32),
        timeout_observations=np.zeros_like(obs),
        timeouts=np.zeros((n_steps, n_envs), np.float32),
    )
    last_obs = np.asarray(sb3._last_obs, np.float32)
    last_dones = np.asarray(sb3._last_episode_starts, np.float32)
    sb3_values, sb3_advantages = buf.values.copy(), buf.advantages.copy()
    th.set_num_threads(1)
    sb3.train()
    after_sb3 = _sb3_flat(sb3)

    fns, params = fast._fns, fast.state.policy.params
    n = n_steps * n_envs
    values, _, _ = fns.evaluate_actions(params, obs.reshape(n, -1), actions.reshape(n, *actions.shape[2:]))
    np.testing.assert_allclose(np.asarray(values).reshape(n_steps, n_envs), sb3_values, rtol=1e-5, atol=1e-5)
    values = values.reshape(n_steps, n_envs)
    no_log_probs = jnp.zeros_like(values)  # A2C reads none
    last_values = fns.value(params, last_obs)
    batch = fns.make_batch(
        obs, actions, rollout.rewards, rollout.episode_starts, values, no_log_probs, last_values, last_dones
    )
    np.testing.assert_allclose(np.asarray(batch.advantages), sb3_advantages.swapaxes(0, 1).ravel(), rtol=1e-4, atol=1e-4)

    state, metrics = jax.jit(fns.train_on_rollout)(fast.state, rollout, last_obs, last_dones, fast._hyperparams())
    after_fast = _fast_flat(state.policy.params)
    assert set(after_fast) == set(after_sb3)
    worst = [0.0, 0.0]
    for name in after_sb3:
        x, y, x0 = after_fast[name], after_sb3[name], init[name]
        rel = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        change = y - x0
        rel_change = np.linalg.norm((x - x0) - change) / max(np.linalg.norm(change), 1e-4 * np.linalg.norm(y), 1e-30)
        worst = [max(worst[0], rel), max(worst[1], rel_change)]
        assert rel < 1e-5, (name, rel)
        assert rel_change < 1e-3, (name, rel_change)
    print(f"{case}: worst relative error of a parameter {worst[0]:.1e}, of a parameter's change {worst[1]:.1e}")
    logged = sb3.logger.name_to_value
    for key in ("policy_loss", "value_loss", "entropy_loss", "explained_variance"):
        np.testing.assert_allclose(float(metrics[key]), logged[f"train/{key}"], rtol=1e-4, atol=1e-6, err_msg=key)
    if "log_std" in init:
        np.testing.assert_allclose(float(metrics["std"]), logged["train/std"], rtol=1e-5)


@pytest.mark.bench
def test_torch_rmsprop_steps_equal_optax():
    """PyTorch's RMSprop (as SB3's A2C builds it) against optax with torch_rmsprop_kwargs, over several steps of
    the same gradients (the square average accumulates: the one-update test sees only its first step)."""
    import torch as th

    rng = np.random.default_rng(0)
    p0 = rng.normal(size=(4, 3)).astype(np.float32)
    grads = [(rng.normal(size=(4, 3)) * 10.0 ** rng.integers(-6, 0)).astype(np.float32) for _ in range(6)]
    param = th.nn.Parameter(th.tensor(p0))
    opt = th.optim.RMSprop([param], lr=7e-4, alpha=0.99, eps=1e-5, weight_decay=0)
    tx = optax.inject_hyperparams(optax.rmsprop)(learning_rate=7e-4, **torch_rmsprop_kwargs(0.99, 1e-5))
    params = jnp.asarray(p0)
    state = tx.init(params)
    for g in grads:
        param.grad = th.tensor(g)
        opt.step()
        updates, state = tx.update(jnp.asarray(g), state, params)
        params = optax.apply_updates(params, updates)
        np.testing.assert_allclose(np.asarray(params), param.detach().numpy(), rtol=1e-6, atol=1e-7)
