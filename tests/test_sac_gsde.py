"""gSDE in the SAC family: runs, resampling exactly where SB3 resamples, save/load, learning.

The models share the tiny networks and spaces of conftest's ``box`` env, so that their compiled programs come
from the session's compilation cache after the first one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast import SAC, TQC, CrossQ, DroQ
from sbx_fast.common.callbacks import BaseCallback
from sbx_fast.common.continuity import continuity_cost
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.nets import gsde
from sbx_fast.nets.policies import gsde_log_std


class RecordNoise(BaseCallback):
    """After every env step: the gSDE matrices the step's action came from, and whether that action is the
    deterministic function of (observation, matrices) that gSDE says it is."""

    def __init__(self) -> None:
        super().__init__()
        self.noise: list[np.ndarray] = []
        self.rollout_of_step: list[int] = []
        self.n_rollouts = 0
        self.max_action_error = 0.0

    def _on_rollout_start(self) -> None:
        self.n_rollouts += 1

    def _on_step(self) -> bool:
        model = self.model
        noise = np.asarray(model._sde_noise)
        self.noise.append(noise)
        self.rollout_of_step.append(self.n_rollouts)
        obs = model._last_obs
        # The rollout's own compiled call, told not to resample: the action as a function of the given matrices.
        expected, _, _ = model._driver.jit_act_sde(
            model._actor_params(), obs, model.state.key, model._sde_noise, np.bool_(False)
        )
        taken = self.locals["buffer_actions"]
        self.max_action_error = max(self.max_action_error, float(np.max(np.abs(np.asarray(expected) - taken))))
        return True


def changes(noise: list[np.ndarray]) -> list[int]:
    """The steps whose matrices differ from the previous step's."""
    return [t for t in range(1, len(noise)) if not np.array_equal(noise[t], noise[t - 1])]


# SAC in the default run; the other members (one more compiled program each, ~20 s on 2 CPU cores) with -m expensive
@pytest.mark.parametrize("algo", [SAC, *(pytest.param(a, marks=pytest.mark.expensive) for a in (TQC, CrossQ, DroQ))])
def test_family_runs_with_gsde(algo, make_env, tiny_kwargs):
    model = algo("MlpPolicy", make_env("box"), use_sde=True, sde_sample_freq=4, use_sde_at_warmup=True, seed=0, **tiny_kwargs)
    log_std0 = np.asarray(gsde_log_std(model._actor_params()))
    np.testing.assert_array_equal(log_std0, -3.0)  # SB3's log_std_init for the SAC family
    assert log_std0.shape == (32, 1)  # (last hidden layer, action_dim), full_std
    model.learn(60)
    model.learn(30, reset_num_timesteps=False)
    assert model._driver.jit_train._cache_size() == 1 and model._driver.jit_act_sde._cache_size() == 1
    log_std = np.asarray(gsde_log_std(model._actor_params()))
    assert np.all(np.isfinite(log_std)) and not np.allclose(log_std, -3.0)  # the gradient reaches log_std
    obs = np.zeros((1, 3), np.float32)  # the rollout's batch shape: no new compilation
    mean = np.asarray(model.actor(jnp.asarray(obs))[0])
    assert np.all(np.abs(mean) <= 2.0)  # clip_mean
    deterministic, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(deterministic, 2.0 * np.tanh(mean), rtol=1e-5, atol=1e-6)
    stochastic, _ = model.predict(obs, deterministic=False)
    assert stochastic.shape == (1, 1) and np.all(np.abs(stochastic) <= 2.0)


def test_one_matrix_per_rollout_not_per_episode(make_env, tiny_kwargs):
    """sde_sample_freq=-1: one matrix for each rollout of train_freq=5 steps, although episodes end every 3 steps."""
    tiny_kwargs["learning_starts"] = 0
    model = SAC("MlpPolicy", make_env("box", ep_length=3), use_sde=True, train_freq=5, seed=1, **tiny_kwargs)
    recorder = RecordNoise()
    model.learn(30, callback=recorder)
    rollouts = recorder.rollout_of_step
    assert changes(recorder.noise) == [t for t in range(1, 30) if rollouts[t] != rollouts[t - 1]] == list(range(5, 30, 5))
    assert recorder.max_action_error < 1e-5  # every action came from the recorded matrix (prefetched ones too)


def test_resample_every_n_steps_per_env(tiny_kwargs):
    """sde_sample_freq=2 with train_freq=6: new matrices at steps 0, 2 and 4 of each rollout, one per env."""
    tiny_kwargs["learning_starts"] = 0
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = SAC("MlpPolicy", env, use_sde=True, sde_sample_freq=2, train_freq=6, seed=2, **tiny_kwargs)
    recorder = RecordNoise()
    model.learn(2 * 24, callback=recorder)
    assert changes(recorder.noise) == list(range(2, 24, 2))
    assert recorder.noise[0].shape == (2, 32, 1) and not np.allclose(recorder.noise[0][0], recorder.noise[0][1])
    assert recorder.max_action_error < 1e-5


def test_same_seed_same_run(make_env, tiny_kwargs):
    runs = []
    for _ in range(2):
        model = SAC("MlpPolicy", make_env("box"), use_sde=True, sde_sample_freq=3, seed=3, **tiny_kwargs)
        recorder = RecordNoise()
        model.learn(40, callback=recorder)
        runs.append((np.stack(recorder.noise), np.asarray(gsde_log_std(model._actor_params()))))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_gsde_save_load_round_trip(make_env, tiny_kwargs, tmp_path):
    tiny_kwargs["policy_kwargs"].update(log_std_init=-2.0, full_std=False, use_expln=True, clip_mean=1.0)
    model = SAC("MlpPolicy", make_env("box"), use_sde=True, seed=4, **tiny_kwargs)
    model.learn(40)
    obs = np.random.default_rng(0).uniform(-1, 1, (6, 3)).astype(np.float32)
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "gsde")
    loaded = SAC.load(tmp_path / "gsde", env=make_env("box"))
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    assert loaded.use_sde and loaded.policy_kwargs["full_std"] is False
    log_std = np.asarray(gsde_log_std(loaded._actor_params()))
    assert log_std.shape == (32, 1)
    np.testing.assert_array_equal(log_std, np.asarray(gsde_log_std(model._actor_params())))
    mean = np.asarray(loaded.actor(jnp.asarray(obs))[0])
    assert np.all(np.abs(mean) <= 1.0)
    loaded.learn(20)  # and trains on


def test_gsde_learns_a_bandit(make_env):
    """Cheap learning check: reward -(a - 0.5)^2 on Pendulum's spaces; the deterministic action goes to 0.5."""
    model = SAC(
        "MlpPolicy",
        make_env("box"),
        use_sde=True,
        learning_rate=3e-3,
        learning_starts=50,
        batch_size=32,
        buffer_size=1000,
        policy_kwargs=dict(net_arch=[32, 32]),
        seed=0,
    )
    model.learn(600)
    actions, _ = model.predict(np.random.default_rng(1).uniform(-1, 1, (20, 3)).astype(np.float32), deterministic=True)
    assert np.all(np.abs(actions - 0.5) < 0.3), actions.ravel()


@pytest.mark.expensive
def test_sac_gsde_learns_pendulum(seeded_eval_env):
    # SB3 zoo's gSDE Pendulum setting (use_sde, lr 1e-3); the return passes -300 well before the budget's end.
    model = SAC("MlpPolicy", "Pendulum-v1", use_sde=True, learning_rate=1e-3, learning_starts=1000, seed=0)
    model.learn(total_timesteps=6000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"SAC with gSDE did not learn Pendulum-v1: mean return {mean_reward:.1f}"


def test_continuity_cost_formula():
    actions = np.array([[0.0], [1.0], [1.0], [-1.0]])
    # pairs (0,1), (1,2); the pair (2,3) crosses an episode start; range 4: 100 * mean([1/16, 0]).
    starts = np.array([True, False, False, True])
    assert continuity_cost(actions, -2.0, 2.0, starts) == pytest.approx(100 * (1 / 16 + 0) / 2)
    assert continuity_cost(actions, -2.0, 2.0) == pytest.approx(100 * (1 / 16 + 0 + 4 / 16) / 3)
    two_envs = np.stack([actions, 2 * actions], axis=1)  # (T, n_envs, action_dim)
    assert continuity_cost(two_envs, -2.0, 2.0) == pytest.approx(100 * (5 / 16 + 20 / 16) / 6)


def test_gsde_is_smoother_than_unstructured_noise(make_env, tiny_kwargs):
    """On a fixed policy and a smooth trajectory of states, one gSDE matrix for the whole rollout gives a lower
    continuity cost than fresh Gaussian noise of the same per-step std (sigma_hat) at every step."""
    model = SAC("MlpPolicy", make_env("box"), use_sde=True, seed=0, **tiny_kwargs)
    t = np.linspace(0.0, 2.0 * np.pi, 200)
    obs = np.stack([np.cos(t), np.sin(t), 0.5 * np.sin(2.0 * t)], axis=-1).astype(np.float32)
    mean, _, latent = model.actor(jnp.asarray(obs))
    log_std = jnp.full((latent.shape[-1], 1), -1.0)  # noise large enough to matter next to the mean's changes
    sigma_hat = gsde.action_std(latent, log_std)
    for seed in range(3):
        key_mat, key_step = jax.random.split(jax.random.PRNGKey(seed))
        mat = gsde.sample_exploration_matrix(key_mat, log_std, 1)
        smooth = np.tanh(mean + gsde.get_noise(latent, mat))
        rough = np.tanh(mean + sigma_hat * jax.random.normal(key_step, mean.shape))
        assert continuity_cost(smooth, -1.0, 1.0) < 0.2 * continuity_cost(rough, -1.0, 1.0)
