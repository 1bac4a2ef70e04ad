"""Same seed, same result: parameters, actions and replay buffers of two seeded runs are identical on CPU."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from sbx_fast import SAC
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.noise import NormalActionNoise


def assert_same_tree(a, b) -> None:
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def run(make_env, tiny_kwargs, seed, n_envs=1, **kwargs):
    env = make_vec_env(lambda: make_env("box"), n_envs=n_envs, seed=seed) if n_envs > 1 else make_env("box")
    model = SAC("MlpPolicy", env, seed=seed, **tiny_kwargs, **kwargs).learn(total_timesteps=60)
    obs = np.stack([np.linspace(-1, 1, 3), np.zeros(3), np.ones(3)]).astype(np.float32)
    deterministic = model.predict(obs, deterministic=True)[0]
    stochastic = [model.predict(obs, deterministic=False)[0] for _ in range(2)]
    return model, deterministic, stochastic


@pytest.mark.parametrize(
    "n_envs, kwargs",
    [
        (1, {}),
        (2, dict(action_noise=NormalActionNoise(np.zeros(1), 0.3 * np.ones(1)))),
    ],
    ids=["plain", "two_envs_noise"],
)
def test_same_seed_same_result(make_env, tiny_kwargs, n_envs, kwargs):
    model_a, det_a, sto_a = run(make_env, tiny_kwargs, 0, n_envs, **kwargs)
    model_b, det_b, sto_b = run(make_env, tiny_kwargs, 0, n_envs, **kwargs)
    assert_same_tree(model_a.get_parameters(), model_b.get_parameters())
    np.testing.assert_array_equal(det_a, det_b)
    for a, b in zip(sto_a, sto_b, strict=True):
        np.testing.assert_array_equal(a, b)
    # The same transitions were collected (warm-up actions, env seeds, noise, policy samples).
    np.testing.assert_array_equal(model_a.replay_buffer.observations, model_b.replay_buffer.observations)
    np.testing.assert_array_equal(model_a.replay_buffer.actions, model_b.replay_buffer.actions)
    np.testing.assert_array_equal(model_a.replay_buffer.rewards, model_b.replay_buffer.rewards)


def test_different_seed_different_result(make_env, tiny_kwargs):
    model_a, det_a, _ = run(make_env, tiny_kwargs, 0)
    model_b, det_b, _ = run(make_env, tiny_kwargs, 1)
    assert not np.array_equal(det_a, det_b)
    assert not np.array_equal(model_a.replay_buffer.actions, model_b.replay_buffer.actions)


def test_seed_fixes_initial_parameters(make_env, tiny_kwargs):
    a = SAC("MlpPolicy", make_env("box"), seed=3, **tiny_kwargs).get_parameters()
    b = SAC("MlpPolicy", make_env("box"), seed=3, **tiny_kwargs).get_parameters()
    assert_same_tree(a, b)
    c = SAC("MlpPolicy", make_env("box"), seed=4, **tiny_kwargs).get_parameters()
    leaves_a, leaves_c = jax.tree_util.tree_leaves(a["actor"]["params"]), jax.tree_util.tree_leaves(c["actor"]["params"])
    assert not all(np.array_equal(x, y) for x, y in zip(leaves_a, leaves_c, strict=True))


def test_determinism_survives_other_models(make_env, tiny_kwargs):
    """A model's randomness is its own: training another model in between changes nothing."""
    _, det_a, sto_a = run(make_env, tiny_kwargs, 0)
    SAC("MlpPolicy", make_env("box"), seed=7, **tiny_kwargs).learn(total_timesteps=20)
    _, det_b, sto_b = run(make_env, tiny_kwargs, 0)
    np.testing.assert_array_equal(det_a, det_b)
    np.testing.assert_array_equal(sto_a[0], sto_b[0])
