"""DroQ: dropout masks (hashed and threefry) against their specification, dropout on in training and off in
evaluation, the actor loss's ensemble reduction, reproducible keys, run and save/load, and learning Pendulum-v1
at UTD 20."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast import DroQ
from sbx_fast.agents.sac.core import actor_loss_fn
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.nets.mlp import MLP, Dropout, hashed_keep_mask


def test_hashed_mask_rate_and_independence():
    rate, shape = 0.01, (64, 4096)
    masks = [np.asarray(hashed_keep_mask(jax.random.PRNGKey(k), shape, rate)) for k in range(4)]
    n = masks[0].size
    for mask in masks:
        dropped = n - mask.sum()
        assert abs(dropped - rate * n) < 5 * np.sqrt(rate * (1 - rate) * n)  # 5 sigma of a binomial
    # Different keys give unrelated masks: the overlap of dropped units is what independence predicts.
    both = np.sum(~masks[0] & ~masks[1])
    assert abs(both - rate * rate * n) < 5 * np.sqrt(rate * rate * n) + 3
    # Same key, same mask; no structure along either axis.
    np.testing.assert_array_equal(masks[0], np.asarray(hashed_keep_mask(jax.random.PRNGKey(0), shape, rate)))
    per_column = (~masks[0]).sum(0)
    assert per_column.max() < 10, "dropped units cluster in columns"
    assert abs(float(hashed_keep_mask(jax.random.PRNGKey(9), (100_000,), 0.5).mean()) - 0.5) < 5 * np.sqrt(0.25 / 100_000)


@pytest.mark.parametrize("rng_impl", ["hash", "threefry"])
def test_dropout_scales_kept_units_and_is_off_when_deterministic(rng_impl):
    x = jnp.ones((128, 512))
    module = Dropout(0.2, rng_impl)
    y = np.asarray(module.apply({}, x, deterministic=False, rngs={"dropout": jax.random.PRNGKey(0)}))
    kept = y != 0
    np.testing.assert_allclose(y[kept], 1 / 0.8, rtol=1e-6)
    assert abs(kept.mean() - 0.8) < 0.01
    np.testing.assert_array_equal(module.apply({}, x, deterministic=True), x)


def test_mlp_layer_order_is_dense_dropout_layernorm_activation():
    """DroQ's critic layer: Dense -> Dropout -> LayerNorm -> ReLU (as in the paper and SBX)."""
    mlp = MLP([16], use_layer_norm=True, dropout_rate=0.3)
    x = jax.random.normal(jax.random.PRNGKey(0), (8, 3))
    variables = mlp.init(jax.random.PRNGKey(1), x)
    y, state = mlp.apply(
        variables,
        x,
        deterministic=False,
        rngs={"dropout": jax.random.PRNGKey(2)},
        capture_intermediates=True,
        mutable=["intermediates"],
    )
    seen = state["intermediates"]
    dense, dropped, normed = (np.asarray(seen[name]["__call__"][0]) for name in ("Linear_0", "Dropout_0", "LayerNorm_0"))
    kept = dropped != 0
    assert 0 < (~kept).sum() < kept.size
    np.testing.assert_allclose(dropped[kept], dense[kept] / 0.7, rtol=1e-5)
    ln = variables["params"]["LayerNorm_0"]
    mean, var = dropped.mean(-1, keepdims=True), dropped.var(-1, keepdims=True)
    np.testing.assert_allclose(normed, (dropped - mean) / np.sqrt(var + 1e-6) * ln["scale"] + ln["bias"], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(y, np.maximum(normed, 0.0), rtol=1e-6)


def test_actor_loss_reductions():
    q = jnp.array([[1.0, 5.0], [3.0, 2.0]])
    log_prob = jnp.array([-1.0, 0.5])
    np.testing.assert_allclose(actor_loss_fn(log_prob, q, 0.1, "mean"), np.mean(0.1 * np.array([-1.0, 0.5]) - [2.0, 3.5]))
    np.testing.assert_allclose(actor_loss_fn(log_prob, q, 0.1, "min"), np.mean(0.1 * np.array([-1.0, 0.5]) - [1.0, 2.0]))


def test_defaults(make_env):
    model = DroQ("MlpPolicy", make_env("box"), buffer_size=100, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    assert model.gradient_steps == 20 and model.policy_delay == 20 and model.actor_q_reduction == "mean"
    critic = model._fns.critic
    assert critic.dropout_rate == 0.01 and critic.use_layer_norm and critic.dropout_rng == "hash"
    assert model._fns.config.policy_delay == 20
    with pytest.raises(SbxFastInputError, match="actor_q_reduction"):
        DroQ("MlpPolicy", make_env("box"), buffer_size=100, batch_size=8, actor_q_reduction="max")
    with pytest.raises(SbxFastInputError, match="dropout_rate"):
        DroQ("MlpPolicy", make_env("box"), buffer_size=100, batch_size=8, policy_kwargs=dict(dropout_rate=1.5))
    with pytest.raises(SbxFastInputError, match="dropout_rng"):
        DroQ("MlpPolicy", make_env("box"), buffer_size=100, batch_size=8, policy_kwargs=dict(dropout_rng="rbg"))


def test_dropout_on_in_training_off_in_evaluation(make_env):
    """Training-mode critic values (target, loss and actor passes) depend on the dropout key; the evaluation
    view ``model.critic`` is deterministic and equals the network without dropout."""
    policy_kwargs = dict(net_arch=[64, 64], dropout_rate=0.1)
    model = DroQ("MlpPolicy", make_env("box"), seed=0, buffer_size=100, batch_size=32, policy_kwargs=policy_kwargs)
    fns, params = model._fns, model.state.critic.params
    rng = np.random.default_rng(0)
    n_actions = model.action_space.shape[0]
    obs = jnp.asarray(rng.uniform(-1, 1, (32, 3)), jnp.float32)
    act = jnp.asarray(rng.uniform(-1, 1, (32, n_actions)), jnp.float32)
    q_a = fns.critic_values(params, obs, act, jax.random.PRNGKey(1))
    q_b = fns.critic_values(params, obs, act, jax.random.PRNGKey(2))
    assert q_a.shape == (2, 32)
    assert not np.allclose(q_a, q_b)
    np.testing.assert_array_equal(q_a, fns.critic_values(params, obs, act, jax.random.PRNGKey(1)))
    q_eval = np.asarray(model.critic(obs, act))
    np.testing.assert_array_equal(q_eval, np.asarray(model.critic(obs, act)))
    no_dropout = fns.critic.clone(dropout_rate=0.0)
    q_without = no_dropout.apply(params, obs, act, deterministic=False, rngs={"dropout": jax.random.PRNGKey(3)})
    np.testing.assert_allclose(q_eval, q_without, rtol=1e-6)


def test_policy_delay_in_the_sac_update(make_env, tiny_kwargs):
    """With policy_delay 3 the critics and their targets move every step, the actor and alpha on steps 3 and 6;
    a training phase without a policy step logs no actor or entropy loss (as SB3's delayed algorithms)."""
    model = DroQ("MlpPolicy", make_env("box"), seed=0, gradient_steps=1, policy_delay=3, **tiny_kwargs)
    model.learn(total_timesteps=tiny_kwargs["learning_starts"])  # fills the buffer, no update yet
    leaves = jax.tree_util.tree_leaves
    for k in range(1, 7):
        before = jax.tree_util.tree_map(np.array, model.state)  # a host copy: the training call donates the state
        model.logger.name_to_value.clear()
        model.train(gradient_steps=1, batch_size=model.batch_size)
        moved = [
            not all(np.array_equal(a, b) for a, b in zip(leaves(x), leaves(y), strict=True))
            for x, y in (
                (before.critic.params, model.state.critic.params),
                (before.critic_target, model.state.critic_target),
                (before.actor.params, model.state.actor.params),
                (before.log_ent_coef.params, model.state.log_ent_coef.params),
            )
        ]
        policy_step = k % 3 == 0
        assert moved == [True, True, policy_step, policy_step], k
        logged = model.logger.name_to_value
        assert "train/critic_loss" in logged and ("train/actor_loss" in logged) == policy_step
        assert ("train/ent_coef_loss" in logged) == policy_step


def test_same_seed_same_training(make_env, tiny_kwargs):
    """All randomness (dropout masks included) comes from the seed: two runs give identical parameters."""
    runs = [
        DroQ("MlpPolicy", make_env("box"), seed=3, gradient_steps=4, policy_delay=2, **tiny_kwargs).learn(total_timesteps=30)
        for _ in range(2)
    ]
    for a, b in zip(jax.tree_util.tree_leaves(runs[0].state), jax.tree_util.tree_leaves(runs[1].state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_run_and_save_load(make_env, tiny_kwargs, tmp_path):
    kwargs = dict(tiny_kwargs, policy_kwargs=dict(net_arch=[32, 32], dropout_rng="threefry"))
    model = DroQ("MlpPolicy", make_env("box"), seed=0, gradient_steps=3, actor_q_reduction="min", **kwargs)
    model.learn(total_timesteps=40)
    assert model._n_updates == 3 * 30
    obs = np.random.default_rng(0).uniform(-1, 1, (7, 3)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "droq.zip")
    loaded = DroQ.load(tmp_path / "droq.zip", env=make_env("box"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert loaded.actor_q_reduction == "min" and loaded._fns.critic.dropout_rng == "threefry"
    assert loaded.gradient_steps == 3 and loaded.policy_delay == 20
    loaded.learn(total_timesteps=10, reset_num_timesteps=False)


# ~70 s on 2 CPU cores (30k gradient steps): expensive. The default run checks DroQ's update and dropout directly.
@pytest.mark.expensive
def test_droq_learns_pendulum_at_utd_20(seeded_eval_env):
    # UTD 20 (gradient_steps=20, policy_delay=20, the defaults); a small critic so that ~30k gradient steps stay
    # short on a CPU. On this seed the return passes -200 after ~1000 env steps.
    model = DroQ("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[64, 64]), seed=0)
    model.learn(total_timesteps=1500)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"DroQ did not learn Pendulum-v1 in 1500 steps at UTD 20: mean return {mean_reward:.1f}"
