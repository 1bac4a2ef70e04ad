"""BatchRenorm against a direct NumPy computation (sb3-contrib's formulas): training and evaluation mode, the
running statistics' update, the renormalization regime after a short warm-up, and finite gradients."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast.nets.batch_renorm import BatchRenorm, BRNOptions, BRNQEnsemble, batch_renorm_statistics, renorm_train

EPS, MOMENTUM = 1e-3, 0.99  # decay 0.99 = sb3-contrib's momentum 0.01


class NumpyBatchRenorm:
    """sb3-contrib's BatchRenorm.forward written out in NumPy (float64)."""

    def __init__(self, features: int, warmup_steps: int, r_max: float = 3.0, d_max: float = 5.0) -> None:
        self.mean, self.var, self.steps = np.zeros(features), np.ones(features), 0
        self.scale, self.bias = np.ones(features), np.zeros(features)
        self.warmup_steps, self.r_max, self.d_max = warmup_steps, r_max, d_max

    def __call__(self, x: np.ndarray, training: bool) -> np.ndarray:
        if training:
            batch_mean, batch_var = x.mean(0), x.var(0, ddof=1)
            if self.steps > self.warmup_steps:
                running_std = np.sqrt(self.var + EPS)
                r = np.clip(np.sqrt(batch_var + EPS) / running_std, 1 / self.r_max, self.r_max)
                d = np.clip((batch_mean - self.mean) / running_std, -self.d_max, self.d_max)
                mean, var = batch_mean - d * np.sqrt(batch_var) / r, batch_var / r**2
            else:
                mean, var = batch_mean, batch_var
            self.mean = self.mean + (1 - MOMENTUM) * (batch_mean - self.mean)
            self.var = self.var + (1 - MOMENTUM) * (batch_var - self.var)
            self.steps += 1
        else:
            mean, var = self.mean, self.var
        return (x - mean) / np.sqrt(var + EPS) * self.scale + self.bias


def _batches(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    # Shifted and scaled away from (0, 1), and changing from batch to batch, so that r and d are far from (1, 0).
    return [rng.normal(rng.uniform(-3, 3, 4), rng.uniform(0.2, 4.0, 4), (16, 4)).astype(np.float32) for _ in range(n)]


def _module(warmup_steps: int) -> tuple[BatchRenorm, dict]:
    module = BatchRenorm(momentum=MOMENTUM, epsilon=EPS, warmup_steps=warmup_steps)
    variables = module.init(jax.random.PRNGKey(0), jnp.zeros((16, 4)), use_running_average=False)
    params = {"scale": jnp.asarray([1.0, 0.5, 2.0, 1.5]), "bias": jnp.asarray([0.0, 0.3, -1.0, 0.1])}
    return module, {"params": params, "batch_stats": variables["batch_stats"]}


@pytest.mark.parametrize("warmup_steps", [100_000, 2])
def test_train_and_eval_mode_match_numpy(warmup_steps):
    """Warm-up 100 000: every training forward is BatchNorm. Warm-up 2: forwards 4.. are in the renorm regime
    (the counter, read before it is incremented, must exceed the warm-up)."""
    module, variables = _module(warmup_steps)
    ref = NumpyBatchRenorm(4, warmup_steps)
    ref.scale, ref.bias = np.asarray(variables["params"]["scale"]), np.asarray(variables["params"]["bias"])
    for i, x in enumerate(_batches(6)):
        y, updates = module.apply(variables, x, use_running_average=False, mutable=["batch_stats"])
        expected = ref(x.astype(np.float64), training=True)
        np.testing.assert_allclose(y, expected, rtol=2e-5, atol=2e-5, err_msg=f"training forward {i}")
        variables = {"params": variables["params"], "batch_stats": updates["batch_stats"]}
        stats = variables["batch_stats"]
        np.testing.assert_allclose(stats["mean"], ref.mean, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(stats["var"], ref.var, rtol=1e-5, atol=1e-6)
        assert int(stats["steps"]) == ref.steps == i + 1
        # Evaluation mode: the running statistics, and nothing changes.
        x_eval = x[::-1] * 0.5
        y_eval, unchanged = module.apply(variables, x_eval, use_running_average=True, mutable=["batch_stats"])
        np.testing.assert_allclose(y_eval, ref(x_eval.astype(np.float64), training=False), rtol=2e-5, atol=2e-5)
        jax.tree_util.tree_map(np.testing.assert_array_equal, unchanged["batch_stats"], stats)


def test_renorm_regime_differs_from_batch_norm_and_clips():
    """After the warm-up the output is ((x - mu_B) / sigma_B) * r + d with r, d clipped: not the BatchNorm output."""
    module, variables = _module(warmup_steps=0)
    x0, x1 = _batches(2, seed=3)
    _, updates = module.apply(variables, x0, use_running_average=False, mutable=["batch_stats"])
    variables = {"params": variables["params"], "batch_stats": updates["batch_stats"]}
    y, _ = module.apply(variables, x1 * 10.0 + 50.0, use_running_average=False, mutable=["batch_stats"])
    x = (x1 * 10.0 + 50.0).astype(np.float64)
    mu, sigma = x.mean(0), np.sqrt(x.var(0, ddof=1) + EPS)
    stats = variables["batch_stats"]
    running_std = np.sqrt(np.asarray(stats["var"], np.float64) + EPS)
    r = np.clip(sigma / running_std, 1 / 3, 3)
    d = np.clip((mu - np.asarray(stats["mean"])) / running_std, -5, 5)
    assert np.all(r == 3.0) and np.all(np.abs(d) == 5.0), "the test batch should hit both clips"
    sigma_no_eps = np.sqrt(x.var(0, ddof=1))
    mean, var = mu - d * sigma_no_eps / r, sigma_no_eps**2 / r**2
    scale, bias = np.asarray(variables["params"]["scale"]), np.asarray(variables["params"]["bias"])
    expected = (x - mean) / np.sqrt(var + EPS) * scale + bias
    np.testing.assert_allclose(y, expected, rtol=1e-4, atol=1e-4)
    batch_norm = (x - mu) / sigma * scale + bias
    assert np.max(np.abs(np.asarray(y) - batch_norm)) > 1.0


def test_init_does_not_update_statistics():
    variables = BatchRenorm().init(jax.random.PRNGKey(0), jnp.ones((8, 3)) * 7.0, use_running_average=False)
    np.testing.assert_array_equal(variables["batch_stats"]["mean"], np.zeros(3))
    np.testing.assert_array_equal(variables["batch_stats"]["var"], np.ones(3))
    assert int(variables["batch_stats"]["steps"]) == 0


@pytest.mark.parametrize("warmup_steps", [100_000, 0])
def test_gradients_flow_through_batch_statistics_and_stay_finite(warmup_steps):
    """In training mode the output is invariant to a per-feature shift of the batch (the batch mean absorbs
    it), so input gradients sum to zero over the batch. A constant feature (a dead ReLU unit, variance 0)
    must not make them NaN, in either regime."""
    module, variables = _module(warmup_steps)
    x = _batches(1, seed=5)[0]
    x[:, 2] = 0.0
    if warmup_steps == 0:  # one forward to leave the warm-up
        _, updates = module.apply(variables, x, use_running_average=False, mutable=["batch_stats"])
        variables = {"params": variables["params"], "batch_stats": updates["batch_stats"]}
    weights = jnp.asarray(np.random.default_rng(0).normal(size=x.shape), jnp.float32)

    def loss(inputs: jax.Array) -> jax.Array:
        y, _ = module.apply(variables, inputs, use_running_average=False, mutable=["batch_stats"])
        return jnp.sum(y * weights)

    grad = np.asarray(jax.grad(loss)(jnp.asarray(x)))
    assert np.all(np.isfinite(grad))
    if warmup_steps > 0:
        np.testing.assert_allclose(grad.sum(0), 0.0, atol=1e-3)
    param_grads = jax.grad(
        lambda p: jnp.sum(module.apply({**variables, "params": p}, x, use_running_average=False, mutable=["batch_stats"])[0])
    )(variables["params"])
    assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(param_grads))


@pytest.mark.parametrize("warmed_up", [False, True])
def test_hand_written_backward_equals_autodiff(warmed_up):
    """renorm_train's backward pass (two batch sums, one elementwise pass) against automatic differentiation of the
    plain formula through batch_renorm_statistics, for the input, scale and bias, in both regimes, with a constant
    feature (variance 0) and under vmap (the critic ensemble's layout)."""
    rng = np.random.default_rng(3)
    x = np.stack([_batches(1, seed=s)[0] for s in (7, 8)])  # (2 members, 16 rows, 4 features)
    x[:, :, 2] = 1.5
    scale = jnp.asarray(rng.uniform(0.5, 2.0, (2, 4)), jnp.float32)
    bias = jnp.asarray(rng.normal(size=(2, 4)), jnp.float32)
    running_mean = jnp.asarray(rng.normal(size=(2, 4)), jnp.float32)
    running_var = jnp.asarray(rng.uniform(0.3, 3.0, (2, 4)), jnp.float32)
    weights = jnp.asarray(rng.normal(size=x.shape), jnp.float32)
    steps = jnp.int32(5 if warmed_up else 0)

    def reference(x, scale, bias, running_mean, running_var):
        mean, var, _, _ = batch_renorm_statistics(x, running_mean, running_var, steps, MOMENTUM, EPS, 2)
        return (x - mean) / jnp.sqrt(var + EPS) * scale + bias

    def hand_written(x, scale, bias, running_mean, running_var):
        return renorm_train(x, scale, bias, running_mean, running_var, steps > 2, EPS, 3.0, 5.0)[0]

    grads = {}
    for name, fn in (("reference", reference), ("hand_written", hand_written)):
        batched = jax.vmap(fn)

        def loss(x, scale, bias, batched=batched):
            return jnp.sum(jnp.tanh(batched(x, scale, bias, running_mean, running_var)) * weights)

        grads[name] = jax.grad(loss, argnums=(0, 1, 2))(jnp.asarray(x), scale, bias)
        np.testing.assert_allclose(batched(jnp.asarray(x), scale, bias, running_mean, running_var),
                                   jax.vmap(reference)(jnp.asarray(x), scale, bias, running_mean, running_var),
                                   rtol=1e-5, atol=1e-5)  # fmt: skip
    for got, want in zip(grads["hand_written"], grads["reference"], strict=True):
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_ensemble_members_keep_their_own_statistics():
    critic = BRNQEnsemble([8], n_critics=3, brn=BRNOptions(warmup_steps=0))
    obs, act = jnp.ones((4, 3)), jnp.zeros((4, 1))
    variables = critic.init(jax.random.PRNGKey(0), obs, act)
    rng = np.random.default_rng(0)
    obs, act = rng.normal(size=(16, 3)), rng.normal(size=(16, 1))
    q, updates = critic.apply(variables, obs, act, train=True, mutable=["batch_stats"])
    assert q.shape == (3, 16)
    stats = updates["batch_stats"]["VmapBRNQNetwork_0"]
    # The first layer sees the same input in every member; the hidden layers' statistics differ between members.
    first, hidden = np.asarray(stats["BatchRenorm_0"]["mean"]), np.asarray(stats["BatchRenorm_1"]["mean"])
    np.testing.assert_allclose(first[0], first[1])
    assert not np.allclose(hidden[0], hidden[1])
    np.testing.assert_array_equal(stats["BatchRenorm_1"]["steps"], [1, 1, 1])
