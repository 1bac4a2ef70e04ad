"""The SAC math against direct NumPy computations."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast.agents.sac.core import actor_loss_fn, critic_loss_fn, ent_coef_loss_fn, soft_td_target
from sbx_fast.agents.sac.model import parse_ent_coef
from sbx_fast.agents.state import soft_update
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.nets.distributions import (
    TANH_EPS,
    gaussian_entropy,
    gaussian_log_prob,
    squashed_gaussian_log_prob,
    squashed_gaussian_sample,
)


def np_normal_logpdf(x, mean, std):
    return -0.5 * ((x - mean) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)


def test_gaussian_log_prob_and_entropy_match_numpy():
    rng = np.random.default_rng(0)
    x, mean, log_std = rng.normal(size=(3, 5, 4))
    expected = np_normal_logpdf(x, mean, np.exp(log_std)).sum(-1)
    np.testing.assert_allclose(gaussian_log_prob(x, mean, log_std), expected, rtol=1e-5)
    np.testing.assert_allclose(gaussian_entropy(log_std), (0.5 + 0.5 * np.log(2 * np.pi) + log_std).sum(-1), rtol=1e-5)


def test_squashed_log_prob_is_the_change_of_variables():
    """log pi(a) = log N(u) - sum log(1 - tanh(u)^2 + eps), with a = tanh(u)."""
    key = jax.random.PRNGKey(3)
    mean = jnp.array([[0.3, -1.0], [2.0, 0.1]])
    log_std = jnp.array([[-0.5, 0.2], [0.0, -1.0]])
    actions, log_prob = squashed_gaussian_sample(key, mean, log_std)
    noise = jax.random.normal(key, mean.shape)
    u = np.asarray(mean + jnp.exp(log_std) * noise)
    np.testing.assert_allclose(actions, np.tanh(u), rtol=1e-6)
    expected = np_normal_logpdf(u, np.asarray(mean), np.exp(np.asarray(log_std))).sum(-1) - np.log(
        1 - np.tanh(u) ** 2 + TANH_EPS
    ).sum(-1)
    np.testing.assert_allclose(log_prob, expected, rtol=1e-5)
    # Evaluating the density at the sampled actions inverts tanh and gives the same number.
    np.testing.assert_allclose(squashed_gaussian_log_prob(actions, mean, log_std), log_prob, rtol=1e-3, atol=1e-3)


def test_squashed_density_integrates_to_one():
    """In one dimension, exp(log pi(a)) integrates to ~1 over (-1, 1) (the epsilon makes it approximate)."""
    a = np.linspace(-0.999, 0.999, 20001, dtype=np.float64)
    mean, log_std = jnp.full((a.size, 1), 0.4), jnp.full((a.size, 1), -0.3)
    density = np.exp(np.asarray(squashed_gaussian_log_prob(jnp.asarray(a[:, None], jnp.float32), mean, log_std)))
    integral = np.trapezoid(density, a) if hasattr(np, "trapezoid") else np.trapz(density, a)
    assert abs(integral - 1.0) < 1e-2


def test_soft_update():
    params = {"w": jnp.ones(3), "b": jnp.full(2, 2.0)}
    target = {"w": jnp.zeros(3), "b": jnp.zeros(2)}
    new = soft_update(params, target, 0.1)
    np.testing.assert_allclose(new["w"], 0.1 * np.ones(3), rtol=1e-6)
    np.testing.assert_allclose(new["b"], 0.2 * np.ones(2), rtol=1e-6)
    copied = soft_update(params, target, 1.0)
    np.testing.assert_allclose(copied["b"], params["b"])


def test_ent_coef_loss_and_its_gradient():
    log_prob = jnp.array([-1.0, -2.0, 0.5])
    target_entropy = -2.0
    log_alpha = jnp.asarray(0.3)
    loss = ent_coef_loss_fn(log_alpha, log_prob, target_entropy)
    np.testing.assert_allclose(loss, -np.mean(0.3 * (np.array([-1.0, -2.0, 0.5]) - 2.0)), rtol=1e-6)
    grad = jax.grad(ent_coef_loss_fn)(log_alpha, log_prob, target_entropy)
    np.testing.assert_allclose(grad, -np.mean(np.array([-1.0, -2.0, 0.5]) - 2.0), rtol=1e-6)
    # No gradient flows into the log-probabilities.
    np.testing.assert_allclose(jax.grad(ent_coef_loss_fn, argnums=1)(log_alpha, log_prob, target_entropy), 0.0)


def test_td_target_bootstraps_truncation_but_not_termination():
    rewards = jnp.array([1.0, 1.0, 1.0])
    dones = jnp.array([0.0, 1.0, 0.0])  # the buffer already turned time-outs into dones = 0
    discounts = jnp.array([0.99, 0.99, 0.99**3])
    next_q = jnp.array([[5.0, 5.0, 5.0], [4.0, 6.0, 3.0]])
    next_log_prob = jnp.array([0.5, 0.5, -1.0])
    target = soft_td_target(rewards, dones, discounts, next_q, next_log_prob, jnp.asarray(0.2))
    soft_v = np.array([4.0, 5.0, 3.0]) - 0.2 * np.array([0.5, 0.5, -1.0])
    np.testing.assert_allclose(target, [1 + 0.99 * soft_v[0], 1.0, 1 + 0.99**3 * soft_v[2]], rtol=1e-6)


def test_critic_and_actor_losses():
    q = jnp.array([[1.0, 2.0], [0.0, 4.0]])
    target = jnp.array([1.5, 3.0])
    np.testing.assert_allclose(critic_loss_fn(q, target), 0.5 * (np.mean([0.25, 1.0]) + np.mean([2.25, 1.0])), rtol=1e-6)
    log_prob = jnp.array([-1.0, 0.5])
    np.testing.assert_allclose(
        actor_loss_fn(log_prob, q, 0.1), np.mean(0.1 * np.array([-1.0, 0.5]) - np.array([0.0, 2.0])), rtol=1e-6
    )


@pytest.mark.parametrize(
    ("value", "expected"), [("auto", (True, 1.0)), ("auto_0.1", (True, 0.1)), (0.05, (False, 0.05)), ("0.3", None)]
)
def test_parse_ent_coef(value, expected):
    if expected is None:
        with pytest.raises(SbxFastInputError, match="ent_coef"):
            parse_ent_coef(value)
    else:
        assert parse_ent_coef(value) == pytest.approx(expected)


def test_target_entropy_default_is_minus_action_dim():
    from sbx_fast import SAC

    env = gym.make("Pendulum-v1")
    model = SAC("MlpPolicy", env, policy_kwargs=dict(net_arch=[8]), buffer_size=100, batch_size=8)
    assert model._fns.config.target_entropy == -1.0
