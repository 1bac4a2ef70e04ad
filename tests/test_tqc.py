"""TQC: its losses against NumPy, sb3-contrib's defaults, run and save/load, and learning Pendulum-v1."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast import TQC
from sbx_fast.agents.tqc.core import quantile_huber_loss, tqc_actor_loss, truncated_quantile_target
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.evaluation import evaluate_policy


def test_quantile_huber_loss_matches_numpy():
    rng = np.random.default_rng(0)
    n_critics, batch, n_quantiles, n_target = 2, 3, 4, 5
    quantiles = rng.normal(0, 2, (n_critics, batch, n_quantiles)).astype(np.float32)  # |delta| on both sides of 1
    target = rng.normal(0, 2, (batch, n_target)).astype(np.float32)
    total = 0.0
    for i in range(n_critics):
        for b in range(batch):
            for j in range(n_quantiles):
                tau = (j + 0.5) / n_quantiles
                for k in range(n_target):
                    u = target[b, k] - quantiles[i, b, j]
                    huber = abs(u) - 0.5 if abs(u) > 1 else 0.5 * u * u
                    total += abs(tau - (u < 0)) * huber
    expected = total / (n_critics * batch * n_quantiles * n_target)
    np.testing.assert_allclose(quantile_huber_loss(jnp.asarray(quantiles), jnp.asarray(target)), expected, rtol=1e-5)


def _autodiff_reference(quantiles, target, keep):
    """The loss written plainly, differentiated by JAX (the custom VJP must give the same gradients)."""
    n_quantiles = quantiles.shape[-1]
    tau = (jnp.arange(n_quantiles) + 0.5) / n_quantiles
    delta = target[None, :, None, :] - quantiles[..., None]
    huber = jnp.where(jnp.abs(delta) > 1, jnp.abs(delta) - 0.5, 0.5 * delta**2)
    weight = jnp.abs(tau[None, None, :, None] - jax.lax.stop_gradient((delta < 0).astype(jnp.float32)))
    weight = weight * keep[None, :, None, :]
    return jnp.sum(weight * huber) / (quantiles.shape[0] * n_quantiles * jnp.sum(keep))


def test_quantile_huber_loss_gradients_and_mask():
    rng = np.random.default_rng(4)
    quantiles = jnp.asarray(rng.normal(0, 2, (2, 6, 5)), jnp.float32)
    target = jnp.asarray(rng.normal(0, 2, (6, 8)), jnp.float32)
    keep = jnp.asarray(rng.uniform(size=(6, 8)) < 0.7, jnp.float32).at[:, 0].set(1.0)
    for k in (None, keep):
        ref_keep = jnp.ones_like(target) if k is None else k
        loss = quantile_huber_loss(quantiles, target, k)
        np.testing.assert_allclose(loss, _autodiff_reference(quantiles, target, ref_keep), rtol=1e-6)
        grads = jax.grad(quantile_huber_loss, argnums=(0, 1))(quantiles, target, k)
        expected = jax.grad(_autodiff_reference, argnums=(0, 1))(quantiles, target, ref_keep)
        for g, e in zip(grads, expected, strict=True):
            np.testing.assert_allclose(g, e, rtol=1e-5, atol=1e-8)
    # Masked atoms count as if they were not there (each row keeping the same number, as the truncation does).
    mask = jnp.zeros((6, 8)).at[:, :5].set(1.0)
    compact = quantile_huber_loss(quantiles, target[:, :5])
    np.testing.assert_allclose(quantile_huber_loss(quantiles, target, mask), compact, rtol=1e-6)


def test_quantile_huber_loss_gradient_pushes_each_quantile_to_its_level():
    """With one atom above every quantile (in the Huber loss's linear part), the gradient of quantile j is
    -tau_j / n_quantiles: quantiles below the target rise, by more for higher levels."""
    quantiles = jnp.full((1, 1, 4), -5.0)
    target = jnp.zeros((1, 1))
    grad = np.asarray(jax.grad(quantile_huber_loss)(quantiles, target))[0, 0]
    taus = (np.arange(4) + 0.5) / 4
    np.testing.assert_allclose(grad, -taus / 4, rtol=1e-6)


def test_truncated_target_pools_and_drops_the_largest():
    rng = np.random.default_rng(1)
    n_critics, batch, n_quantiles, drop = 3, 4, 5, 2
    next_quantiles = rng.normal(size=(n_critics, batch, n_quantiles)).astype(np.float32)
    next_quantiles[0, 2, :] = next_quantiles[1, 2, 0]  # ties in one sample
    rewards, dones = rng.normal(size=batch).astype(np.float32), np.array([0, 1, 0, 0], np.float32)
    discounts = np.array([0.99, 0.99, 0.9, 0.99], np.float32)
    next_log_prob = rng.normal(size=batch).astype(np.float32)
    n_target = (n_quantiles - drop) * n_critics
    atoms, keep = truncated_quantile_target(
        jnp.asarray(rewards),
        jnp.asarray(dones),
        jnp.asarray(discounts),
        jnp.asarray(next_quantiles),
        jnp.asarray(next_log_prob),
        jnp.asarray(0.3),
        n_target,
    )
    assert atoms.shape == keep.shape == (batch, n_critics * n_quantiles)
    np.testing.assert_array_equal(np.asarray(keep).sum(1), n_target)
    # sb3-contrib: sort the pooled quantiles, keep the n_target smallest.
    pooled = np.sort(next_quantiles.transpose(1, 0, 2).reshape(batch, -1), axis=1)[:, :n_target]
    expected = rewards[:, None] + ((1 - dones) * discounts)[:, None] * (pooled - 0.3 * next_log_prob[:, None])
    for b in range(batch):
        kept = np.sort(np.asarray(atoms)[b][np.asarray(keep)[b] > 0])
        np.testing.assert_allclose(kept, np.sort(expected[b]), rtol=1e-6, atol=1e-6)
    # The terminal transition's atoms are the reward alone.
    np.testing.assert_allclose(atoms[1], np.full(n_critics * n_quantiles, rewards[1]), rtol=1e-6)


def test_actor_loss_is_the_mean_over_all_quantiles_of_all_critics():
    rng = np.random.default_rng(2)
    quantiles = rng.normal(size=(2, 6, 5)).astype(np.float32)
    log_prob = rng.normal(size=6).astype(np.float32)
    expected = np.mean(0.2 * log_prob - quantiles.mean(axis=(0, 2)))
    np.testing.assert_allclose(tqc_actor_loss(jnp.asarray(log_prob), jnp.asarray(quantiles), 0.2), expected, rtol=1e-5)


def test_defaults_and_shapes(make_env):
    model = TQC("MlpPolicy", make_env("box"), buffer_size=100, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    assert model.top_quantiles_to_drop_per_net == 2 and model.policy_delay == 1
    assert model._fns.critic.n_outputs == 25 and model._fns.critic.n_critics == 2
    assert model._fns.n_target_quantiles == 46
    obs = np.zeros((5, 3), np.float32)
    assert model.critic(obs, np.zeros((5, model.action_space.shape[0]), np.float32)).shape == (2, 5, 25)
    small = TQC(
        "MlpPolicy",
        make_env("box"),
        top_quantiles_to_drop_per_net=1,
        buffer_size=100,
        batch_size=8,
        policy_kwargs=dict(net_arch=[8], n_quantiles=5, n_critics=3),
    )
    assert small._fns.n_target_quantiles == 12


@pytest.mark.parametrize("kwargs", [dict(top_quantiles_to_drop_per_net=25), dict(policy_kwargs=dict(n_quantiles=0))])
def test_invalid_quantile_settings(make_env, kwargs):
    with pytest.raises(SbxFastInputError, match="quantile"):
        TQC("MlpPolicy", make_env("box"), buffer_size=100, batch_size=8, **kwargs)


def test_run_and_save_load(make_env, tiny_kwargs, tmp_path):
    model = TQC("MlpPolicy", make_env("box"), seed=0, policy_delay=2, **tiny_kwargs).learn(total_timesteps=60)
    assert model._n_updates == 50 and int(model.state.n_updates) == 50
    obs = np.random.default_rng(0).uniform(-1, 1, (7, 3)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "tqc.zip")
    loaded = TQC.load(tmp_path / "tqc.zip", env=make_env("box"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert loaded.top_quantiles_to_drop_per_net == 2 and loaded.policy_delay == 2
    loaded.learn(total_timesteps=20, reset_num_timesteps=False)


# ~70 s on 2 CPU cores: expensive. TQC shares SAC's loop and losses but its quantile critic; its update is checked
# against NumPy in the default run (test_quantile_huber_loss_*), its learning here.
@pytest.mark.expensive
def test_tqc_learns_pendulum(seeded_eval_env):
    # RL Zoo's Pendulum learning rate (1e-3), a small net and 4 gradient steps per env step so that the test stays
    # short: at UTD 1 Pendulum needs ~10k steps and swings a lot on the way. On seed 0 the seeded evaluation gives about -167.
    model = TQC(
        "MlpPolicy", "Pendulum-v1", learning_rate=1e-3, gradient_steps=4, policy_kwargs=dict(net_arch=[64, 64]), seed=0
    )
    model.learn(total_timesteps=2000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"TQC did not learn Pendulum-v1: mean return {mean_reward:.1f}"
