"""gSDE's pure functions against NumPy: std, noise statistics, log-probabilities, gradients, keys."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast.nets import gsde


def np_normal_logpdf(x, mean, std):
    return -0.5 * ((x - mean) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)


def np_sigma_hat(latent, std, epsilon=1e-6):
    return np.sqrt((latent**2) @ (std**2) + epsilon)


@pytest.mark.parametrize("full_std", [True, False])
@pytest.mark.parametrize("use_expln", [False, True])
def test_get_std_matches_sb3_formula(full_std, use_expln):
    rng = np.random.default_rng(0)
    log_std = rng.normal(scale=2.0, size=(6, 3 if full_std else 1)).astype(np.float32)
    if use_expln:
        expected = np.where(log_std <= 0, np.exp(log_std), np.log1p(np.maximum(log_std, 0) + 1e-6) + 1.0)
    else:
        expected = np.exp(log_std)
    expected = np.broadcast_to(expected, (6, 3))
    std = gsde.get_std(jnp.asarray(log_std), 3, full_std=full_std, use_expln=use_expln)
    assert std.shape == (6, 3)
    np.testing.assert_allclose(std, expected, rtol=1e-5)


def test_get_std_rejects_wrong_shape():
    with pytest.raises(ValueError, match="full_std=True"):
        gsde.get_std(jnp.zeros((4, 1)), 3, full_std=True)
    with pytest.raises(ValueError, match="full_std=False"):
        gsde.get_std(jnp.zeros((4, 3)), 3, full_std=False)


def test_init_log_std_shapes():
    assert gsde.init_log_std(8, 2, -3.0).shape == (8, 2)
    assert gsde.init_log_std(8, 2, -3.0, full_std=False).shape == (8, 1)
    np.testing.assert_array_equal(gsde.init_log_std(8, 2, -3.0), -3.0)


@pytest.mark.parametrize("full_std", [True, False])
def test_noise_variance_over_matrices_is_sigma_hat_squared(full_std):
    """For a fixed z(s), the noise z @ theta over many matrix draws has variance sigma_hat^2 and mean 0."""
    n_samples = 20_000
    rng = np.random.default_rng(1)
    latent = rng.normal(size=(2, 5)).astype(np.float32)
    log_std = rng.normal(scale=0.5, size=(5, 3 if full_std else 1)).astype(np.float32)
    mats = gsde.sample_exploration_matrices(jax.random.PRNGKey(0), jnp.asarray(log_std), 3, n_samples, full_std=full_std)
    noise = np.asarray(jnp.einsum("bi,nij->nbj", latent, mats))  # (n_samples, 2, 3)
    std = np.broadcast_to(np.exp(log_std), (5, 3))
    var = (latent**2) @ (std**2)
    # The sample variance of n Gaussians has relative standard error sqrt(2 / n) (1% here): allow 5 of them.
    np.testing.assert_allclose(noise.var(axis=0), var, rtol=5 * np.sqrt(2 / n_samples))
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=5 * np.sqrt(var.max() / n_samples))
    sigma_hat = gsde.action_std(jnp.asarray(latent), jnp.asarray(log_std), 3, full_std=full_std)
    np.testing.assert_allclose(sigma_hat, np.sqrt(var + 1e-6), rtol=1e-5)


@pytest.mark.parametrize("squash", [False, True])
def test_log_prob_is_gaussian_with_sigma_hat(squash):
    rng = np.random.default_rng(2)
    latent = rng.normal(size=(4, 5)).astype(np.float32)
    log_std = rng.normal(scale=0.5, size=(5, 2)).astype(np.float32)
    mean = rng.normal(scale=0.5, size=(4, 2)).astype(np.float32)
    key = jax.random.PRNGKey(7)
    actions, log_p = gsde.sample(key, jnp.asarray(mean), jnp.asarray(latent), jnp.asarray(log_std), squash_output=squash)
    mat = np.asarray(gsde.sample_exploration_matrix(key, jnp.asarray(log_std), 2))
    u = mean + latent @ mat
    sigma_hat = np_sigma_hat(latent, np.exp(log_std))
    expected = np_normal_logpdf(u, mean, sigma_hat).sum(-1)
    if squash:
        expected -= np.log(1 - np.tanh(u) ** 2 + 1e-6).sum(-1)
        np.testing.assert_allclose(actions, np.tanh(u), rtol=1e-5, atol=1e-6)
    else:
        np.testing.assert_allclose(actions, u, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(log_p, expected, rtol=1e-4, atol=1e-4)
    # The log-probability of given actions (inverting tanh, as SB3) agrees away from the bounds.
    given = gsde.log_prob(actions, jnp.asarray(mean), jnp.asarray(sigma_hat), squash_output=squash)
    np.testing.assert_allclose(given, expected, rtol=1e-3, atol=1e-3)


def test_entropy_of_unsquashed_gaussian():
    sigma_hat = np.array([[0.5, 2.0], [1.0, 0.1]], np.float32)
    expected = (0.5 + 0.5 * np.log(2 * np.pi) + np.log(sigma_hat)).sum(-1)
    np.testing.assert_allclose(gsde.entropy(jnp.asarray(sigma_hat)), expected, rtol=1e-5)
    np.testing.assert_allclose(gsde.entropy_estimate(jnp.array([1.0, 3.0])), -2.0)


@pytest.mark.parametrize("use_expln", [False, True])
def test_gradients_through_log_std_are_finite_and_nonzero(use_expln):
    rng = np.random.default_rng(3)
    latent = jnp.asarray(rng.normal(size=(8, 4)), jnp.float32)
    mean = jnp.asarray(rng.normal(scale=0.3, size=(8, 2)), jnp.float32)
    log_std = jnp.asarray(rng.normal(scale=1.5, size=(4, 2)), jnp.float32)  # both sides of expln's 0

    def loss(log_std, latent):
        actions, log_p = gsde.sample(
            jax.random.PRNGKey(0), mean, latent, log_std, squash_output=True, use_expln=use_expln, learn_features=True
        )
        return jnp.sum(actions**2) + jnp.mean(log_p)

    g_std, g_latent = jax.grad(loss, argnums=(0, 1))(log_std, latent)
    assert np.all(np.isfinite(g_std)) and np.any(g_std != 0)
    assert np.all(np.isfinite(g_latent)) and np.any(g_latent != 0)


def test_learn_features_false_detaches_latent():
    latent = jnp.ones((3, 4))
    log_std = jnp.zeros((4, 2))

    def loss(latent, learn_features):
        actions, log_p = gsde.sample(jax.random.PRNGKey(0), jnp.zeros((3, 2)), latent, log_std, learn_features=learn_features)
        return jnp.sum(actions) + jnp.sum(log_p)

    np.testing.assert_array_equal(jax.grad(loss)(latent, False), 0.0)
    assert np.any(jax.grad(loss)(latent, True) != 0)


def test_per_env_matrices_and_keys():
    log_std = jnp.zeros((4, 2))
    key = jax.random.PRNGKey(5)
    mats = gsde.sample_exploration_matrices(key, log_std, 2, n_envs=3)
    assert mats.shape == (3, 4, 2)
    assert not np.allclose(mats[0], mats[1]) and not np.allclose(mats[1], mats[2])
    np.testing.assert_array_equal(mats, gsde.sample_exploration_matrices(key, log_std, 2, n_envs=3))
    other = gsde.sample_exploration_matrices(jax.random.PRNGKey(6), log_std, 2, n_envs=3)
    assert not np.allclose(mats, other)
    # Per-env noise is a batched matmul; one matrix is shared by the batch.
    latent = jnp.asarray(np.random.default_rng(0).normal(size=(3, 4)), jnp.float32)
    noise = gsde.get_noise(latent, mats)
    np.testing.assert_allclose(noise, np.stack([np.asarray(latent[i] @ mats[i]) for i in range(3)]), rtol=1e-5)
    np.testing.assert_allclose(gsde.get_noise(latent, mats[0]), np.asarray(latent) @ np.asarray(mats[0]), rtol=1e-5)
    with pytest.raises(ValueError, match="exploration matrices"):
        gsde.get_noise(latent[:2], mats)


def test_noise_is_smooth_in_the_features():
    """The point of gSDE: under one matrix, nearby states get nearby noise (step-wise Gaussian noise does not)."""
    mat = gsde.sample_exploration_matrix(jax.random.PRNGKey(0), jnp.zeros((4, 2)), 2)
    z = jnp.ones((1, 4))
    np.testing.assert_allclose(gsde.get_noise(z * 1.01, mat), 1.01 * gsde.get_noise(z, mat), rtol=1e-5)


def test_mode_and_jit():
    mean = jnp.array([[0.5, -3.0]])
    np.testing.assert_allclose(gsde.mode(mean, True), np.tanh(np.asarray(mean)))
    np.testing.assert_allclose(gsde.mode(mean), mean)
    fn = jax.jit(lambda k, m, z, s: gsde.sample(k, m, z, s, squash_output=True))
    actions, log_p = fn(jax.random.PRNGKey(0), mean, jnp.ones((1, 3)), jnp.full((3, 2), -1.0))
    assert actions.shape == (1, 2) and log_p.shape == (1,)
    assert np.all(np.abs(actions) < 1.0) and np.all(np.isfinite(log_p))
