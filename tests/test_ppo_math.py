"""PPO's pure functions against direct NumPy computations: GAE (with episode ends and time-outs), the
clipped surrogate and value losses, advantage normalization, the action distributions, and the
target_kl early stop of the fused epoch loop against a step-by-step loop."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.agents.ppo.core import PPOBatch, PPOConfig, PPOFunctions, PPOHyperparams
from sbx_fast.agents.ppo.losses import (
    bootstrap_timeouts,
    clipped_surrogate_loss,
    compute_gae,
    explained_variance,
    make_ppo_optimizer,
    normalize_advantages,
    value_loss_fn,
)
from sbx_fast.nets.actor_critic import ActorCritic, make_action_distribution


def numpy_gae(rewards, values, episode_starts, last_values, last_dones, gamma, lam):
    """SB3's RolloutBuffer.compute_returns_and_advantage, transcribed."""
    n_steps = rewards.shape[0]
    advantages = np.zeros_like(rewards)
    last_gae = 0.0
    for step in reversed(range(n_steps)):
        if step == n_steps - 1:
            non_terminal, next_values = 1.0 - last_dones, last_values
        else:
            non_terminal, next_values = 1.0 - episode_starts[step + 1], values[step + 1]
        delta = rewards[step] + gamma * next_values * non_terminal - values[step]
        last_gae = delta + gamma * lam * non_terminal * last_gae
        advantages[step] = last_gae
    return advantages, advantages + values


def test_gae_matches_numpy_with_dones_and_timeouts():
    rng = np.random.default_rng(0)
    n_steps, n_envs, gamma, lam = 17, 3, 0.97, 0.9
    rewards = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    starts = (rng.uniform(size=(n_steps, n_envs)) < 0.2).astype(np.float32)
    starts[0] = 1.0
    last_values = rng.normal(size=n_envs).astype(np.float32)
    last_dones = np.array([0.0, 1.0, 0.0], np.float32)
    # Truncated steps: those followed by an episode start, in env 0 only.
    timeouts = np.zeros_like(rewards)
    timeouts[:-1, 0] = starts[1:, 0]
    timeout_values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)

    boot = np.asarray(bootstrap_timeouts(jnp.asarray(rewards), jnp.asarray(timeouts), jnp.asarray(timeout_values), gamma))
    expected_rewards = rewards + gamma * timeout_values * timeouts
    np.testing.assert_allclose(boot, expected_rewards, rtol=1e-6)

    adv, ret = compute_gae(boot, values, starts, last_values, last_dones, gamma, lam)
    ref_adv, ref_ret = numpy_gae(expected_rewards, values, starts, last_values, last_dones, gamma, lam)
    np.testing.assert_allclose(np.asarray(adv), ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(ret), ref_ret, rtol=1e-5, atol=1e-5)


def test_gae_lambda_one_is_discounted_return():
    rewards = np.ones((4, 1), np.float32)
    values = np.zeros((4, 1), np.float32)
    starts = np.zeros((4, 1), np.float32)
    adv, _ = compute_gae(rewards, values, starts, np.zeros(1, np.float32), np.ones(1, np.float32), 0.5, 1.0)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.875, 1.75, 1.5, 1.0])


def test_clipped_surrogate_by_hand():
    ratio = jnp.array([0.5, 0.9, 1.0, 1.3, 1.1, 0.7])
    adv = jnp.array([1.0, -2.0, 3.0, 2.0, -1.0, -1.0])
    mask = jnp.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])  # the last row is padding
    loss, clip_frac = clipped_surrogate_loss(ratio, adv, 0.2, mask)
    # min(A r, A clip(r)): 0.5 (r=.5 unclipped is lower), -1.8, 3, 2.4 (clipped to 1.2), -1.1
    expected = -np.mean([0.5, -1.8, 3.0, 2.4, -1.1])
    np.testing.assert_allclose(float(loss), expected, rtol=1e-6)
    np.testing.assert_allclose(float(clip_frac), 2 / 5, rtol=1e-6)


def test_value_loss_by_hand():
    values = jnp.array([1.0, 2.0, -1.0])
    old = jnp.array([0.5, 2.5, 0.0])
    returns = jnp.array([2.0, 2.0, 1.0])
    mask = jnp.ones(3)
    np.testing.assert_allclose(float(value_loss_fn(values, old, returns, None, mask)), np.mean([1.0, 0.0, 4.0]), rtol=1e-6)
    # clipped to old +- 0.2: 0.7, 2.3, -0.2
    expected = np.mean([(2 - 0.7) ** 2, (2 - 2.3) ** 2, (1 + 0.2) ** 2])
    np.testing.assert_allclose(float(value_loss_fn(values, old, returns, 0.2, mask)), expected, rtol=1e-6)


def test_advantage_normalization_uses_unbiased_std_over_valid_rows():
    adv = np.array([1.0, 2.0, 4.0, 100.0], np.float32)
    mask = np.array([1.0, 1.0, 1.0, 0.0], np.float32)
    out = np.asarray(normalize_advantages(jnp.asarray(adv), jnp.asarray(mask)))
    valid = adv[:3]
    np.testing.assert_allclose(out[:3], (valid - valid.mean()) / (valid.std(ddof=1) + 1e-8), rtol=1e-5)
    single = np.asarray(normalize_advantages(jnp.asarray(adv), jnp.array([0.0, 1.0, 0.0, 0.0])))
    np.testing.assert_allclose(single, adv)  # one valid row: unchanged, as SB3


def test_explained_variance():
    y = jnp.array([1.0, 2.0, 3.0, 4.0])
    assert float(explained_variance(y, y)) == pytest.approx(1.0)
    assert float(explained_variance(jnp.zeros(4), y)) == pytest.approx(0.0)
    assert np.isnan(float(explained_variance(y, jnp.ones(4))))


def _log_softmax(x):
    x = x - x.max(-1, keepdims=True)
    return x - np.log(np.exp(x).sum(-1, keepdims=True))


@pytest.mark.parametrize("space", [spaces.Discrete(4), spaces.MultiDiscrete([2, 3]), spaces.MultiBinary(3)])
def test_discrete_distributions_match_numpy(space):
    dist = make_action_distribution(space)
    rng = np.random.default_rng(1)
    logits = rng.normal(size=(5, dist.n_outputs)).astype(np.float32)
    actions = np.stack([space.sample() for _ in range(5)]).astype(np.int32)
    log_prob = np.asarray(dist.log_prob(jnp.asarray(logits), None, jnp.asarray(actions)))
    entropy = np.asarray(dist.entropy(jnp.asarray(logits), None))
    if isinstance(space, spaces.MultiBinary):
        p = 1 / (1 + np.exp(-logits))
        ref_lp = np.sum(actions * np.log(p) + (1 - actions) * np.log(1 - p), -1)
        ref_ent = -np.sum(p * np.log(p) + (1 - p) * np.log(1 - p), -1)
        mode = (p > 0.5).astype(np.int32)
    else:
        nvec = [space.n] if isinstance(space, spaces.Discrete) else list(space.nvec)
        parts = np.split(logits, np.cumsum(nvec)[:-1], axis=-1)
        acts = actions.reshape(5, -1)
        ref_lp = sum(_log_softmax(lg)[np.arange(5), acts[:, i]] for i, lg in enumerate(parts))
        ref_ent = sum(-np.sum(np.exp(_log_softmax(lg)) * _log_softmax(lg), -1) for lg in parts)
        mode = np.stack([lg.argmax(-1) for lg in parts], -1).reshape(actions.shape)
    np.testing.assert_allclose(log_prob, ref_lp, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(entropy, ref_ent, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(dist.mode(jnp.asarray(logits))), mode)
    samples = np.asarray(dist.sample(jax.random.PRNGKey(0), jnp.asarray(logits), None))
    assert samples.shape == actions.shape and all(space.contains(s.astype(space.dtype)) for s in samples)


def _tiny_functions(
    action_space: gym.Space,
    n_epochs: int = 3,
    batch_size: int = 8,
    branch_early_stop: bool = True,
    early_stop: bool = True,
) -> PPOFunctions:
    obs_space = spaces.Box(-1, 1, (3,), np.float32)
    dist = make_action_distribution(action_space)
    network = ActorCritic((8,), (8,), dist.n_outputs, log_std_shape=(dist.n_outputs,) if dist.kind == "gaussian" else ())
    import optax

    tx = make_ppo_optimizer(optax.adam, {"eps": 1e-5}, 3e-3, 0.5)
    config = PPOConfig(n_epochs=n_epochs, batch_size=batch_size, early_stop=early_stop, branch_early_stop=branch_early_stop)
    return PPOFunctions(obs_space, True, network, dist, tx, config)


def _random_batch(fns: PPOFunctions, state, n: int, seed: int = 0) -> PPOBatch:
    """Random samples whose old log-probabilities are the initial policy's (the first ratio is 1)."""
    rng = np.random.default_rng(seed)
    obs = jnp.asarray(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
    actions = jnp.asarray(rng.normal(size=(n, 1)).astype(np.float32))
    values, log_prob, _ = fns.evaluate_actions(state.policy.params, obs, actions)
    return PPOBatch(
        observations=obs,
        actions=actions,
        old_values=values,
        old_log_prob=log_prob,
        advantages=jnp.asarray(rng.normal(size=n).astype(np.float32)),
        returns=jnp.asarray(rng.normal(size=n).astype(np.float32)),
    )


def _hp(target_kl: float) -> PPOHyperparams:
    return PPOHyperparams(*(jnp.float32(v) for v in (3e-3, 0.2, 0.0, 0.01, 0.5, target_kl)))


TARGET_KL = 1e-3  # stops in the 4th epoch, after 13 of 16 steps


def _manual_epochs(fns: PPOFunctions, state, batch: PPOBatch, hp: PPOHyperparams):
    """SB3's Python loop over epochs and minibatches with ``break`` on the KL limit (the truncated minibatch
    is a shorter slice here, not a padded one)."""
    n = batch.advantages.shape[0]
    bs = fns.config.batch_size
    _, *epoch_keys = jax.random.split(state.key, fns.config.n_epochs + 1)
    update = jax.jit(fns.update)
    policy, epochs, steps = state.policy, 0, 0
    for key in epoch_keys:
        epochs += 1
        perm = np.asarray(jax.random.permutation(key, n))
        stopped = False
        for start in range(0, n, bs):
            idx = perm[start : start + bs]
            mb = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], batch)
            stepped, metrics, _ = update(policy, mb, jnp.ones(len(idx)), hp)
            # metrics are computed before the step: SB3's check, then its break (the step is discarded)
            if float(metrics["approx_kl"]) > 1.5 * float(hp.target_kl):
                stopped = True
                break
            policy = stepped
            steps += 1
        if stopped:
            break
    return policy, epochs, steps


@pytest.mark.parametrize("branch_early_stop", [True, False], ids=["cond", "select"])
@pytest.mark.parametrize("target_kl", [np.inf, TARGET_KL])
def test_fused_epochs_equal_sb3_loop_with_early_stop(target_kl, branch_early_stop):
    """Both forms of the early stop (a branch on the CPU, a select on accelerators) give SB3's loop's result."""
    fns = _tiny_functions(spaces.Box(-1, 1, (1,), np.float32), n_epochs=4, batch_size=8, branch_early_stop=branch_early_stop)
    state = fns.init(jax.random.PRNGKey(0), np.zeros((1, 3), np.float32))
    batch = _random_batch(fns, state, 30)  # 3 full minibatches and one of 6
    hp = _hp(target_kl)
    new_state, metrics = jax.jit(fns.train_epochs)(state, batch, hp)
    policy, epochs, steps = _manual_epochs(fns, state, batch, hp)
    assert int(metrics["n_epochs_run"]) == epochs
    if np.isfinite(target_kl):
        assert 0 < steps < 4 * 4, f"the KL limit should stop this run after some steps, stopped after {steps}"
    for a, b in zip(jax.tree_util.tree_leaves(new_state.policy.params), jax.tree_util.tree_leaves(policy.params), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-5, atol=1e-6)


@pytest.mark.parametrize("branch_early_stop", [True, False], ids=["cond", "select"])
def test_program_without_early_stop_equals_one_with_no_limit(branch_early_stop):
    """target_kl None compiles no early stop at all: the same state and metrics as the early stop with an
    infinite limit (to float rounding: XLA fuses the two programs differently)."""
    space = spaces.Box(-1, 1, (1,), np.float32)
    results = []
    for early_stop in (True, False):
        fns = _tiny_functions(space, n_epochs=4, batch_size=8, branch_early_stop=branch_early_stop, early_stop=early_stop)
        state = fns.init(jax.random.PRNGKey(0), np.zeros((1, 3), np.float32))
        results.append(jax.jit(fns.train_epochs)(state, _random_batch(fns, state, 30), _hp(np.inf)))
    (with_stop, with_metrics), (without, without_metrics) = results
    assert int(without_metrics["n_epochs_run"]) == 4
    for a, b in zip(jax.tree_util.tree_leaves(with_stop), jax.tree_util.tree_leaves(without), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
    assert with_metrics.keys() == without_metrics.keys()
    for name in with_metrics:
        np.testing.assert_allclose(np.asarray(with_metrics[name]), np.asarray(without_metrics[name]), rtol=1e-5, err_msg=name)
