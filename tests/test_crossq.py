"""CrossQ: sb3-contrib's defaults, the joint forward pass, which network runs in which mode and when, the
running statistics in predict / save / load, one compilation for every policy-delay phase, and learning
Pendulum-v1 at UTD 1."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast import CrossQ
from sbx_fast.common.buffers import Transitions
from sbx_fast.common.evaluation import evaluate_policy

SMALL = dict(learning_starts=10, batch_size=32, buffer_size=1000)


def small_model(env, **kwargs) -> CrossQ:
    policy_kwargs = dict(net_arch=[32, 32], **kwargs.pop("policy_kwargs", {}))
    return CrossQ("MlpPolicy", env, seed=0, policy_kwargs=policy_kwargs, **{**SMALL, **kwargs})


def random_batch(model: CrossQ, size: int, seed: int = 0) -> Transitions:
    rng = np.random.default_rng(seed)
    n_obs, n_act = model.observation_space.shape[0], model.action_space.shape[0]
    return Transitions(
        observations=jnp.asarray(rng.normal(2.0, 3.0, (size, n_obs)), jnp.float32),
        actions=jnp.asarray(rng.uniform(-1, 1, (size, n_act)), jnp.float32),
        next_observations=jnp.asarray(rng.normal(-1.0, 0.5, (size, n_obs)), jnp.float32),
        rewards=jnp.asarray(rng.normal(size=size), jnp.float32),
        dones=jnp.zeros(size, jnp.float32),
        discounts=jnp.full(size, 0.99, jnp.float32),
    )


def test_sb3_contrib_defaults(make_env):
    model = CrossQ("MlpPolicy", make_env("box"), buffer_size=300)
    assert model.learning_rate == 1e-3 and model.policy_delay == 3 and model.tau == 1.0
    assert model.learning_starts == 100 and model.batch_size == 256 and model.gradient_steps == 1
    assert not hasattr(model.state, "critic_target")
    fns = model._fns
    assert tuple(fns.actor.net_arch) == (256, 256) and tuple(fns.critic.net_arch) == (1024, 1024)
    brn = fns.critic.brn
    assert brn is not None and fns.actor.brn == brn
    assert brn.momentum == pytest.approx(0.99) and brn.epsilon == 1e-3 and brn.warmup_steps == 100_000
    # Adam with beta1 = 0.5 for actor and critic (sb3-contrib), plain Adam for the entropy coefficient.
    for trainable in (model.state.actor, model.state.critic):
        assert float(trainable.opt_state.hyperparams["b1"]) == 0.5
    assert float(model.state.log_ent_coef.opt_state.hyperparams["b1"]) == pytest.approx(0.9)
    # Explicit optimizer_kwargs replace the default betas, as in sb3-contrib.
    plain = CrossQ("MlpPolicy", make_env("box"), buffer_size=300, policy_kwargs=dict(net_arch=[8], optimizer_kwargs={}))
    assert float(plain.state.critic.opt_state.hyperparams["b1"]) == pytest.approx(0.9)


def test_momentum_in_flax_convention_warns(make_env):
    with pytest.warns(UserWarning, match="batch_norm_momentum"):
        small_model(make_env("box"), policy_kwargs=dict(batch_norm_momentum=0.99))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        small_model(make_env("box"), policy_kwargs=dict(batch_norm_momentum=0.01))


def test_joint_forward_pass_statistics(make_env):
    """The critic's first BatchRenorm layer sees [obs, actions] and [next_obs, next_actions] in one batch: after
    one update its running statistics of the observation columns are those of obs and next_obs together."""
    model = small_model(make_env("box"))
    batch = random_batch(model, 32)
    state, _ = jax.jit(model._fns.update)(model.state, batch, jax.random.PRNGKey(0), jnp.float32(1e-3), jnp.int32(0))
    stats = state.critic_batch_stats["VmapBRNQNetwork_0"]["BatchRenorm_0"]
    joint = np.concatenate([batch.observations, batch.next_observations]).astype(np.float64)
    n_obs = joint.shape[1]
    for member in range(2):
        np.testing.assert_allclose(stats["mean"][member, :n_obs], 0.01 * joint.mean(0), rtol=1e-4)
        np.testing.assert_allclose(stats["var"][member, :n_obs], 0.99 + 0.01 * joint.var(0, ddof=1), rtol=1e-4)
    assert np.all(np.asarray(stats["steps"]) == 1)


def test_policy_delay_and_modes(make_env):
    """Critic statistics move every update (training-mode joint pass); the actor's, its parameters and alpha only on
    policy steps (updates 3 and 6 of 6); the next-action pass and the actor loss's critic pass change no statistics."""
    model = small_model(make_env("box"))
    update = jax.jit(model._fns.update)
    state = model.state
    flags = []
    for k in range(1, 7):
        previous = state
        batch, key = random_batch(model, 32, seed=k), jax.random.PRNGKey(k)
        state, metrics = update(state, batch, key, jnp.float32(1e-3), jnp.int32(k))
        flags.append(int(metrics["policy_update"]))
        critic_steps = np.asarray(state.critic_batch_stats["VmapBRNQNetwork_0"]["BatchRenorm_1"]["steps"])
        actor_steps = int(state.actor_batch_stats["BatchRenorm_1"]["steps"])
        assert np.all(critic_steps == k), "the critic's statistics move once per update"
        assert actor_steps == k // 3, "the actor's statistics move on policy steps only"
        before, after = jax.tree_util.tree_leaves(previous.actor.params), jax.tree_util.tree_leaves(state.actor.params)
        actor_same = all(np.array_equal(a, b) for a, b in zip(before, after, strict=True))
        assert actor_same == (k % 3 != 0)
        assert (float(previous.log_ent_coef.params) == float(state.log_ent_coef.params)) == (k % 3 != 0)
    assert flags == [0, 0, 1, 0, 0, 1]
    assert update._cache_size() == 1


def test_predict_uses_running_statistics(make_env, tmp_path):
    """predict() runs the actor in evaluation mode: an observation's action does not depend on the rest of the batch,
    predict changes no statistics, and save/load keeps the statistics (same actions after the round trip)."""
    env = make_env("box")
    model = small_model(env, policy_kwargs=dict(renorm_warmup_steps=20)).learn(total_timesteps=80)
    stats_before = jax.tree_util.tree_map(np.asarray, (model.state.actor_batch_stats, model.state.critic_batch_stats))
    assert int(model.state.actor_batch_stats["BatchRenorm_0"]["steps"]) == 70 // 3
    obs = np.random.default_rng(1).uniform(-1, 1, (8, 3)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    single, _ = model.predict(obs[3], deterministic=True)
    np.testing.assert_allclose(single, actions[3], rtol=1e-5, atol=1e-6)
    mean, _ = model.actor(obs)  # the bound actor is in evaluation mode too
    np.testing.assert_allclose(actions, model.policy.unscale_action(np.tanh(np.asarray(mean))), rtol=1e-5, atol=1e-6)
    stats_after = jax.tree_util.tree_map(np.asarray, (model.state.actor_batch_stats, model.state.critic_batch_stats))
    jax.tree_util.tree_map(np.testing.assert_array_equal, stats_before, stats_after)
    assert not np.allclose(stats_after[0]["BatchRenorm_0"]["mean"], 0.0)

    model.save(tmp_path / "crossq.zip")
    loaded = CrossQ.load(tmp_path / "crossq.zip", env=make_env("box"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    jax.tree_util.tree_map(
        np.testing.assert_array_equal,
        stats_after,
        jax.tree_util.tree_map(np.asarray, (loaded.state.actor_batch_stats, loaded.state.critic_batch_stats)),
    )
    assert "batch_stats" in loaded.critic.params and loaded.policy_delay == 3
    loaded.learn(total_timesteps=20, reset_num_timesteps=False)  # past the warm-up: the renorm regime
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree_util.tree_leaves(loaded.state))


@pytest.mark.parametrize(
    "policy_kwargs",
    # the actor-only switch compiles one more program (~20 s on 2 CPU cores): expensive
    [pytest.param(dict(actor_batch_norm=False), marks=pytest.mark.expensive), dict(batch_norm=False)],
)
def test_without_batch_renorm(make_env, policy_kwargs):
    model = small_model(make_env("box"), policy_kwargs=policy_kwargs).learn(total_timesteps=30)
    assert model.state.actor_batch_stats == {}
    assert (model.state.critic_batch_stats == {}) == (not policy_kwargs.get("batch_norm", True))


def test_compiles_once_for_every_policy_delay_phase(make_env, count_compiles):
    """Training phases that start at every phase of the delay (and have any length) run one compiled program."""
    model = small_model(make_env("box")).learn(total_timesteps=12)  # 2 updates: the first compilation
    with count_compiles() as counter:
        for gradient_steps in (1, 2, 5, 3, 4, 1):  # 16 updates: phases start at every offset of the delay of 3
            model.train(gradient_steps=gradient_steps, batch_size=model.batch_size)
        model.learn(total_timesteps=3, reset_num_timesteps=False)  # and through learn()
        model.predict(np.zeros(3, np.float32), deterministic=True)
    assert model._driver.jit_train._cache_size() == 1
    assert sum(counter.values()) >= 1, "the listener saw no compilation (predict's first call compiles)"
    train_compiles = {name: n for name, n in counter.items() if "train" in name}
    assert not train_compiles, f"the training call recompiled: {dict(counter)}"


def test_crossq_learns_pendulum_at_utd_1(seeded_eval_env):
    # net_arch [64, 64] for actor and critic (the default critic is [1024, 1024]: too slow for a test on a CPU);
    # everything else at sb3-contrib's defaults. On seed 0 the seeded evaluation gives about -202 after 3000 env steps.
    model = CrossQ("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[64, 64]), seed=0)
    model.learn(total_timesteps=3000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"CrossQ did not learn Pendulum-v1 in 3000 steps: mean return {mean_reward:.1f}"
