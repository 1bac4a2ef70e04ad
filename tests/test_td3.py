"""TD3 and DDPG: the math against NumPy, SB3's defaults and counting of the policy delay, runs over observation
spaces / action noise / several envs / n-step returns, save and load, the device driver, learning Pendulum-v1,
and (``-m bench``) one update against Stable-Baselines3's TD3 and DDPG from the same weights and batch."""

from __future__ import annotations

import csv
import inspect

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from gymnasium import spaces

from sbx_fast import DDPG, TD3
from sbx_fast.agents.td3.core import (
    TD3Config,
    TD3Functions,
    clipped_double_q_target,
    deterministic_actor_loss_fn,
    first_critic,
    smoothed_target_actions,
    td3_critic_loss_fn,
)
from sbx_fast.common.buffers import NStepReplayBuffer, Transitions
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.errors import SbxFastInputError, UnsupportedSpaceError
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.logger import configure
from sbx_fast.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise
from sbx_fast.common.vec_env import DummyVecEnv
from sbx_fast.envs.pendulum import Pendulum
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import DeterministicActor, make_optimizer

ALGOS = {"TD3": TD3, "DDPG": DDPG}


def snapshot(tree):
    """A copy in host memory: the drivers donate the state's buffers to their next call."""
    return jax.tree_util.tree_map(np.array, tree)


def leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def assert_trees_equal(a, b) -> None:
    for x, y in zip(leaves(a), leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


def trees_differ(a, b) -> bool:
    return any(not np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))


# -- the math against NumPy -----------------------------------------------------------------------


def test_smoothed_target_actions_match_numpy():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, 3)).astype(np.float32)
    noise = (0.2 * 3 * rng.standard_normal((64, 3))).astype(np.float32)  # often past the clip of 0.5
    expected = np.clip(actions + np.clip(noise, -0.5, 0.5), -1.0, 1.0)
    out = np.asarray(smoothed_target_actions(jnp.asarray(actions), jnp.asarray(noise), 0.5))
    np.testing.assert_allclose(out, expected, rtol=1e-6, atol=1e-7)
    assert np.any(np.abs(noise) > 0.5) and np.any(np.abs(actions + noise) > 1.0)  # both clips were exercised
    assert out.min() >= -1.0 and out.max() <= 1.0
    # A clip of 0 (DDPG) leaves the target actor's actions as they are.
    np.testing.assert_array_equal(np.asarray(smoothed_target_actions(jnp.asarray(actions), jnp.asarray(noise), 0.0)), actions)


def test_clipped_double_q_target_matches_numpy():
    rng = np.random.default_rng(1)
    rewards = rng.normal(size=16).astype(np.float32)
    dones = (rng.uniform(size=16) < 0.3).astype(np.float32)
    discounts = np.full(16, 0.98, np.float32)
    discounts[:4] = 0.98**3  # n-step rows
    next_q = rng.normal(size=(2, 16)).astype(np.float32)
    expected = rewards + (1 - dones) * discounts * np.minimum(next_q[0], next_q[1])
    out = clipped_double_q_target(*(jnp.asarray(x) for x in (rewards, dones, discounts, next_q)))
    np.testing.assert_allclose(np.asarray(out), expected, rtol=1e-6)
    # One critic (DDPG): its own value.
    one = clipped_double_q_target(*(jnp.asarray(x) for x in (rewards, dones, discounts, next_q[:1])))
    np.testing.assert_allclose(np.asarray(one), rewards + (1 - dones) * discounts * next_q[0], rtol=1e-6)


def test_losses_match_numpy():
    rng = np.random.default_rng(2)
    q_values = rng.normal(size=(2, 32)).astype(np.float32)
    target = rng.normal(size=32).astype(np.float32)
    # SB3: sum(F.mse_loss(q_i, y) for each critic), no factor 0.5.
    expected = sum(np.mean((q_values[i] - target) ** 2) for i in range(2))
    np.testing.assert_allclose(float(td3_critic_loss_fn(jnp.asarray(q_values), jnp.asarray(target))), expected, rtol=1e-6)
    np.testing.assert_allclose(float(deterministic_actor_loss_fn(jnp.asarray(q_values[0]))), -np.mean(q_values[0]), rtol=1e-6)


def test_q1_is_the_first_critic_of_the_ensemble():
    critic = QEnsemble((8, 8), n_critics=3)
    obs, actions = jnp.ones((5, 3)), jnp.linspace(-1, 1, 10).reshape(5, 2)
    params = critic.init(jax.random.PRNGKey(0), obs, actions)
    fns = TD3Functions(None, True, DeterministicActor((8,), 2), critic, None, None, TD3Config(tau=0.005))
    assert all(leaf.shape[0] == 1 for leaf in jax.tree_util.tree_leaves(first_critic(params)))
    np.testing.assert_allclose(np.asarray(fns.q1(params, obs, actions)), np.asarray(critic.apply(params, obs, actions)[0]))


def _functions(policy_delay: int = 2, noise: float = 0.2, clip: float = 0.5, n_critics: int = 2, tau: float = 0.1):
    """TD3's functions on (3,) observations and 2 action dimensions, outside any model."""
    space = spaces.Box(-1, 1, (3,), np.float32)
    tx = make_optimizer(optax.adam, {}, 1e-3)
    config = TD3Config(tau, policy_delay, noise, clip)
    return TD3Functions(space, True, DeterministicActor((16, 16), 2), QEnsemble((16, 16), n_critics=n_critics), tx, tx, config)


def _batch(seed: int = 0, batch: int = 32) -> Transitions:
    rng = np.random.default_rng(seed)
    return Transitions(
        observations=jnp.asarray(rng.uniform(-1, 1, (batch, 3)), jnp.float32),
        actions=jnp.asarray(rng.uniform(-1, 1, (batch, 2)), jnp.float32),
        next_observations=jnp.asarray(rng.uniform(-1, 1, (batch, 3)), jnp.float32),
        rewards=jnp.asarray(rng.normal(size=batch), jnp.float32),
        dones=jnp.asarray(rng.uniform(size=batch) < 0.2, jnp.float32),
        discounts=jnp.full((batch,), 0.99, jnp.float32),
    )


def test_update_follows_the_equations():
    """One policy step of the pure update, every quantity recomputed with NumPy from the networks' outputs."""
    fns = _functions(policy_delay=1)
    state = fns.init(jax.random.PRNGKey(0), np.zeros((1, 3), np.float32), 2)
    batch, key, lr = _batch(), jax.random.PRNGKey(7), jnp.float32(1e-3)
    new, metrics = jax.jit(fns.update)(state, batch, key, lr, jnp.int32(0))

    cfg = fns.config
    noise = cfg.target_policy_noise * np.asarray(jax.random.normal(key, batch.actions.shape))
    target_pi = np.asarray(fns.actor.apply(state.actor_target, batch.next_observations))
    next_actions = np.clip(target_pi + np.clip(noise, -cfg.target_noise_clip, cfg.target_noise_clip), -1, 1)
    next_q = np.asarray(fns.critic.apply(state.critic_target, batch.next_observations, jnp.asarray(next_actions)))
    y = np.asarray(batch.rewards) + (1 - np.asarray(batch.dones)) * 0.99 * next_q.min(axis=0)
    q = np.asarray(fns.critic.apply(state.critic.params, batch.observations, batch.actions))
    np.testing.assert_allclose(float(metrics["critic_loss"]), np.sum(np.mean((q - y) ** 2, axis=1)), rtol=1e-5)
    # The actor's loss reads the critic after its step, through the first critic only.
    pi = fns.actor.apply(state.actor.params, batch.observations)
    q1 = np.asarray(fns.critic.apply(new.critic.params, batch.observations, pi)[0])
    np.testing.assert_allclose(float(metrics["actor_loss"]), -np.mean(q1), rtol=1e-5)
    # Both targets moved by Polyak averaging towards the updated networks.
    for online, old, updated in ((new.critic.params, state.critic_target, new.critic_target),
                                 (new.actor.params, state.actor_target, new.actor_target)):  # fmt: skip
        for p, t, u in zip(leaves(online), leaves(old), leaves(updated), strict=True):
            np.testing.assert_allclose(u, cfg.tau * p + (1 - cfg.tau) * t, rtol=1e-6, atol=1e-7)
    assert float(metrics["policy_update"]) == 1.0 and int(new.n_updates) == 1


def test_policy_delay_counts_as_sb3():
    """SB3: ``_n_updates += 1`` then a policy step when ``_n_updates % policy_delay == 0``: updates 2, 4, ... of 2."""
    fns = _functions(policy_delay=2)
    state = fns.init(jax.random.PRNGKey(0), np.zeros((1, 3), np.float32), 2)
    update = jax.jit(fns.update)
    flags = []
    for i in range(4):
        new, metrics = update(state, _batch(i), jax.random.PRNGKey(i), jnp.float32(1e-3), jnp.int32(i))
        flags.append(float(metrics["policy_update"]))
        assert trees_differ(new.critic.params, state.critic.params)  # the critics learn at every update
        moved = trees_differ(new.actor.params, state.actor.params)
        assert moved == trees_differ(new.actor_target, state.actor_target)
        assert moved == trees_differ(new.critic_target, state.critic_target)
        assert moved == (flags[-1] == 1.0)
        if not moved:
            assert float(metrics["actor_loss"]) == 0.0
        state = new
    assert flags == [0.0, 1.0, 0.0, 1.0]


def test_no_smoothing_draws_no_noise():
    """DDPG's config (clip 0) and a standard deviation of 0 both give the target actor's own actions."""
    obs = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (8, 3)), jnp.float32)
    for noise, clip in ((0.1, 0.0), (0.0, 0.5)):
        fns = _functions(noise=noise, clip=clip)
        assert not fns.config.smoothing
        params = fns.actor.init(jax.random.PRNGKey(0), obs)
        np.testing.assert_array_equal(np.asarray(fns.target_actions(params, obs, jax.random.PRNGKey(1))),
                                      np.asarray(fns.actor.apply(params, obs)))  # fmt: skip


# -- SB3's defaults and the constructor -----------------------------------------------------------


def test_defaults_are_sb3s():
    """SB3's arguments and defaults (plus n_envs); tests/test_signatures.py compares them with SB3's own under -m bench."""
    expected = dict(
        learning_rate=1e-3, buffer_size=1_000_000, learning_starts=100, batch_size=256, tau=0.005, gamma=0.99,
        train_freq=1, gradient_steps=1, action_noise=None, replay_buffer_class=None, replay_buffer_kwargs=None,
        optimize_memory_usage=False, n_steps=1, policy_delay=2, target_policy_noise=0.2, target_noise_clip=0.5,
        stats_window_size=100, tensorboard_log=None, policy_kwargs=None, verbose=0, seed=None, device="auto",
        n_envs=None, _init_setup_model=True,
    )  # fmt: skip
    td3 = inspect.signature(TD3).parameters
    assert list(td3)[:2] == ["policy", "env"] and list(td3)[-1] == "_init_setup_model"
    assert {name: p.default for name, p in td3.items() if name not in ("policy", "env")} == expected
    # SB3's DDPG fixes TD3's three tricks and has no stats_window_size.
    not_ddpg = ("policy_delay", "target_policy_noise", "target_noise_clip", "stats_window_size")
    ddpg = {name: p.default for name, p in inspect.signature(DDPG).parameters.items() if name not in ("policy", "env")}
    assert ddpg == {name: value for name, value in expected.items() if name not in not_ddpg}


@pytest.mark.parametrize(
    "algo, argument", [("TD3", "use_sde"), ("TD3", "sde_sample_freq"), ("TD3", "monitor_wrapper"), ("DDPG", "policy_delay")]
)
def test_arguments_sb3_does_not_take_are_refused(make_env, algo, argument):
    with pytest.raises(TypeError, match=argument):
        ALGOS[algo]("MlpPolicy", make_env("box"), **{argument: 1})


def test_model_defaults_and_networks(make_env):
    env = make_env("box")
    td3 = TD3("MlpPolicy", env, seed=0)
    assert (td3.policy_delay, td3.target_policy_noise, td3.target_noise_clip) == (2, 0.2, 0.5)
    # SB3's TD3Policy default: net_arch [400, 300] for the actor and each of the two critics.
    kernels = [x.shape for x in jax.tree_util.tree_leaves(td3.state.actor.params) if x.ndim == 2]
    assert sorted(kernels) == sorted([(3, 400), (400, 300), (300, 1)])
    critic_kernels = [x.shape for x in jax.tree_util.tree_leaves(td3.state.critic.params) if x.ndim == 3]
    assert sorted(critic_kernels) == sorted([(2, 4, 400), (2, 400, 300), (2, 300, 1)])
    assert_trees_equal(td3.state.actor_target, td3.state.actor.params)  # targets start as copies
    assert_trees_equal(td3.state.critic_target, td3.state.critic.params)
    assert td3.policy_kwargs == {}  # the default is not written into the user's kwargs

    ddpg = DDPG("MlpPolicy", env, seed=0, policy_kwargs=dict(net_arch=[8]))
    assert (ddpg.policy_delay, ddpg.target_policy_noise, ddpg.target_noise_clip) == (1, 0.1, 0.0)
    assert ddpg.policy_kwargs["n_critics"] == 1
    assert all(x.shape[0] == 1 for x in jax.tree_util.tree_leaves(ddpg.state.critic.params))
    two = DDPG("MlpPolicy", env, policy_kwargs=dict(net_arch=[8], n_critics=2), _init_setup_model=False)
    assert two._parse_policy_kwargs().n_critics == 2  # a given n_critics is kept
    # SB3's names of the networks.
    obs, actions = np.zeros((4, 3), np.float32), np.zeros((4, 1), np.float32)
    np.testing.assert_allclose(np.asarray(ddpg.actor_target(obs)), np.asarray(ddpg.actor(obs)))
    assert np.asarray(ddpg.critic_target(obs, actions)).shape == (1, 4)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(policy_delay=0), "policy_delay"),
        (dict(policy_delay=1.5), "policy_delay"),
        (dict(target_policy_noise=-0.1), "target_policy_noise"),
        (dict(target_noise_clip=float("nan")), "target_noise_clip"),
        (dict(policy_kwargs=dict(log_std_init=-2.0)), "gSDE"),
        (dict(policy_kwargs=dict(unknown=1)), "unknown"),
        (dict(policy_kwargs=dict(n_critics=0)), "n_critics"),
    ],
)
def test_invalid_arguments(make_env, kwargs, match):
    with pytest.raises(SbxFastInputError, match=match):
        TD3("MlpPolicy", make_env("box"), **kwargs)


def test_unsupported_spaces(make_env):
    with pytest.raises(UnsupportedSpaceError, match="Box"):
        TD3("MlpPolicy", make_env("discrete_action"))
    with pytest.raises(SbxFastInputError, match="Policy"):
        DDPG("CnnPolicy", make_env("box"))


# -- runs -----------------------------------------------------------------------------------------


def assert_valid_actions(model, obs) -> None:
    action, state = model.predict(obs, deterministic=True)
    assert state is None
    space = model.action_space
    assert action.shape == space.shape and action.dtype == space.dtype
    assert np.all(action >= space.low) and np.all(action <= space.high)
    # TD3's policy is deterministic: predict(deterministic=False) gives the same action (SB3 ignores the flag).
    np.testing.assert_array_equal(model.predict(obs, deterministic=False)[0], action)


@pytest.mark.parametrize(
    "algo, env_name",
    # dict and image observations go through the same preprocessing as SAC's (tests/test_sac_run.py): expensive here
    [("TD3", "box"), *(pytest.param("TD3", e, marks=pytest.mark.expensive) for e in ("dict", "image")), ("DDPG", "box")],
)
def test_observation_spaces(make_env, tiny_kwargs, algo, env_name):
    env = make_env(env_name)
    policy = "MultiInputPolicy" if env_name == "dict" else "MlpPolicy"
    noise = NormalActionNoise(np.zeros(env.action_space.shape), 0.1 * np.ones(env.action_space.shape))
    model = ALGOS[algo](policy, env, action_noise=noise, seed=0, **tiny_kwargs)
    before = snapshot(model.state)
    assert model.learn(total_timesteps=50) is model
    assert model.num_timesteps == 50 and model.replay_buffer.size() == 50
    n_updates = 50 - tiny_kwargs["learning_starts"]
    assert int(model.state.n_updates) == n_updates == model._n_updates
    for name in ("actor", "critic"):
        assert trees_differ(getattr(model.state, name).params, getattr(before, name).params), name
    assert trees_differ(model.state.actor_target, before.actor_target)
    # SB3's log keys; the last phase (update 40) was a policy step for both.
    logged = model.logger.name_to_value
    assert {"train/actor_loss", "train/critic_loss", "train/n_updates"} <= set(logged)
    assert "train/ent_coef" not in logged
    obs, _ = env.reset(seed=1)
    assert_valid_actions(model, obs)


@pytest.mark.parametrize("noise_class", [NormalActionNoise, OrnsteinUhlenbeckActionNoise])
@pytest.mark.parametrize("n_envs", [1, 2])
def test_action_noise_and_n_envs(tiny_kwargs, noise_class, n_envs):
    env = make_vec_env("Pendulum-v1", n_envs=n_envs, seed=0, vec_env_cls=DummyVecEnv)
    noise = noise_class(mean=np.zeros(1), sigma=0.5 * np.ones(1))
    tiny_kwargs["learning_starts"] = 20
    model = TD3("MlpPolicy", env, action_noise=noise, seed=0, **tiny_kwargs).learn(total_timesteps=60)
    if n_envs > 1:
        assert isinstance(model.action_noise, VectorizedActionNoise) and model.action_noise.n_envs == n_envs
    expected_updates = sum(1 for t in range(n_envs, 61, n_envs) if t > 20)
    assert model._n_updates == int(model.state.n_updates) == expected_updates
    # After the warm-up the stored actions are the deterministic action plus the noise, clipped to [-1, 1].
    steps = 60 // n_envs
    stored = model.replay_buffer.actions[:steps].reshape(steps, n_envs)
    assert np.all(stored >= -1.0) and np.all(stored <= 1.0)
    assert len(np.unique(np.round(stored[20 // n_envs :], 6))) > 1


def test_n_steps_and_multi_env_ddpg(tiny_kwargs):
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0, vec_env_cls=DummyVecEnv)
    noise = OrnsteinUhlenbeckActionNoise(np.zeros(1), 0.2 * np.ones(1))
    for algo in (TD3, DDPG):
        model = algo("MlpPolicy", env, n_steps=3, action_noise=noise, seed=0, **tiny_kwargs).learn(60)
        assert isinstance(model.replay_buffer, NStepReplayBuffer) and model.replay_buffer.n_steps == 3
        assert model._n_updates == 25  # vec-env steps 6..30 (num_timesteps 12..60 > 10)
        assert all(np.all(np.isfinite(x)) for x in leaves(model.state))


def test_train_freq_episode_and_gradient_steps(make_env, tiny_kwargs):
    model = TD3("MlpPolicy", make_env("box"), train_freq=(1, "episode"), gradient_steps=-1, seed=0, **tiny_kwargs)
    model.learn(60)  # episodes of 20 steps: phases after steps 20, 40, 60, each of 20 updates
    assert model._n_updates == 60


def test_manual_train_obeys_the_delay(make_env, tiny_kwargs):
    """Phases of one update: the first (update 1) leaves the actor and both targets, the second (update 2) moves
    them; a phase without a policy step logs no actor loss, as SB3's TD3."""
    tiny_kwargs["learning_starts"] = 0
    model = TD3("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    model.learn(40)  # 40 updates (one after each step): the next is update 41
    model.set_logger(configure(None, []))
    before = snapshot(model.state)
    model.train(gradient_steps=1, batch_size=model.batch_size)  # update 41: critic only
    after_one = snapshot(model.state)
    assert trees_differ(after_one.critic.params, before.critic.params)
    assert_trees_equal(after_one.actor.params, before.actor.params)
    assert_trees_equal(after_one.actor_target, before.actor_target)
    assert_trees_equal(after_one.critic_target, before.critic_target)
    assert "train/actor_loss" not in model.logger.name_to_value
    model.logger.dump()
    model.train(gradient_steps=1, batch_size=model.batch_size)  # update 42: policy step
    assert trees_differ(model.state.actor.params, after_one.actor.params)
    assert trees_differ(model.state.actor_target, after_one.actor_target)
    assert trees_differ(model.state.critic_target, after_one.critic_target)
    assert "train/actor_loss" in model.logger.name_to_value
    assert model._n_updates == int(model.state.n_updates) == 42


# -- save / load ----------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["TD3", "DDPG"])
def test_save_load_round_trip(make_env, tiny_kwargs, tmp_path, algo):
    cls = ALGOS[algo]
    env = make_env("box")
    model = cls("MlpPolicy", env, seed=0, **tiny_kwargs).learn(40)
    env.observation_space.seed(3)
    obs = np.stack([env.observation_space.sample() for _ in range(8)])
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    loaded = cls.load(tmp_path / "model.zip", env=make_env("box"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    np.testing.assert_array_equal(loaded.predict(obs[0], deterministic=True)[0], actions[0])
    assert_trees_equal(loaded.state, model.state)
    saved = ("policy_delay", "target_policy_noise", "target_noise_clip", "policy_kwargs", "learning_rate", "num_timesteps")
    for name in saved:
        assert getattr(loaded, name) == getattr(model, name), name
    assert type(loaded) is cls
    loaded.learn(20, reset_num_timesteps=False)  # training goes on, the update count with it
    assert int(loaded.state.n_updates) == loaded._n_updates == 50
    other = DDPG if cls is TD3 else TD3
    with pytest.raises(Exception, match=f"{algo} model"):
        other.load(tmp_path / "model.zip")


# -- the device driver ----------------------------------------------------------------------------


DEVICE_KW = dict(learning_starts=40, batch_size=32, buffer_size=1000, policy_kwargs=dict(net_arch=[16, 16]))


@pytest.mark.parametrize("algo", ["TD3", "DDPG"])
def test_device_driver_short_run(algo, tmp_path):
    model = ALGOS[algo]("MlpPolicy", Pendulum(max_episode_steps=20), n_envs=4, gradient_steps=2, seed=0, **DEVICE_KW)
    before = snapshot(model.state)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(200, log_interval=1)
    model.logger.close()
    assert model.num_timesteps == 200 and model._driver.on_device
    # 50 vec-env steps of 4 worlds, a phase of 2 updates after each one past learning_starts (num_timesteps > 40).
    assert model._n_updates == int(model.state.n_updates) == 2 * 40
    assert all(np.all(np.isfinite(x)) for x in leaves(model.state))
    assert trees_differ(model.state.actor.params, before.actor.params)
    assert trees_differ(model.state.actor_target, before.actor_target)
    assert len(model.ep_info_buffer) == 4 * 2  # episodes of 20 steps: two per world
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert any(row.get("train/actor_loss") and row.get("train/critic_loss") for row in rows)  # SB3's keys


def test_device_driver_refuses_action_noise():
    noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    model = TD3("MlpPolicy", Pendulum(), n_envs=4, action_noise=noise, **DEVICE_KW)
    with pytest.raises(SbxFastInputError, match="action_noise is not supported"):
        model.learn(100)


@pytest.mark.expensive
def test_device_td3_learns_pendulum(seeded_eval_env):
    # No action noise on the device driver: TD3 explores through the warm-up's random actions and the moving
    # deterministic policy, as SB3's TD3 with action_noise=None; it still learns Pendulum (-173 on this seed).
    model = TD3(
        "MlpPolicy", Pendulum(), n_envs=4, gradient_steps=4, learning_starts=1000, gamma=0.98, seed=0,
        policy_kwargs=dict(net_arch=[64, 64]),
    )  # fmt: skip
    model.learn(8000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"device-driver TD3 did not learn Pendulum: mean return {mean_reward:.1f}"


# -- learning -------------------------------------------------------------------------------------


def test_td3_learns_pendulum(seeded_eval_env):
    # RL Zoo's TD3 Pendulum-v1 hyperparameters (gamma 0.98, buffer 200k, normal noise 0.1, lr 1e-3, UTD 1), with a
    # smaller budget and net so that it runs in about a minute on 2 CPU cores: 6000 steps of which 1000 warm-up
    # (the zoo: 20000 of which 10000), net_arch [64, 64] (the zoo: [400, 300]).
    model = TD3(
        "MlpPolicy",
        "Pendulum-v1",
        gamma=0.98,
        buffer_size=200_000,
        learning_starts=1000,
        action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)),
        gradient_steps=1,
        train_freq=1,
        learning_rate=1e-3,
        policy_kwargs=dict(net_arch=[64, 64]),
        seed=0,
    )
    model.learn(total_timesteps=6000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"TD3 did not learn Pendulum-v1: mean return {mean_reward:.1f}"


# -- one update against Stable-Baselines3 (needs torch and SB3: -m bench) -----------------------------------


SB3_BATCH = 64
SB3_ARCH = [32, 24]


def _sb3_layout(n_critics: int) -> dict[str, tuple[str, tuple, int | None]]:
    """SB3 state-dict name -> (sbx_fast state field, path inside its flax variables, ensemble member or None)."""
    layout = {}
    layers = {"0": ("MLP_0", "Linear_0"), "2": ("MLP_0", "Linear_1"), "4": ("Linear_0",)}
    for net, field in (("actor", "actor"), ("actor_target", "actor_target")):
        for idx, path in layers.items():
            for kind in ("weight", "bias"):
                layout[f"{net}.mu.{idx}.{kind}"] = (field, ("params", *path, "kernel" if kind == "weight" else "bias"), None)
    for net, field in (("critic", "critic"), ("critic_target", "critic_target")):
        for i in range(n_critics):
            for idx, path in layers.items():
                for kind in ("weight", "bias"):
                    leaf = ("params", "VmapQNetwork_0", *path, "kernel" if kind == "weight" else "bias")
                    layout[f"{net}.qf{i}.{idx}.{kind}"] = (field, leaf, i)
    return layout


def _field_params(state, field):
    value = getattr(state, field)
    return value.params if field in ("actor", "critic") else value


def _sb3_flat(model) -> dict[str, np.ndarray]:
    return {
        f"{net}.{name}": t.detach().numpy().copy()
        for net in ("actor", "actor_target", "critic", "critic_target")
        for name, t in getattr(model, net).state_dict().items()
    }


def _ours_flat(model, layout) -> dict[str, np.ndarray]:
    out = {}
    for name, (field, path, member) in layout.items():
        value = _field_params(model.state, field)
        for key in path:
            value = value[key]
        value = np.asarray(value if member is None else value[member])
        out[name] = value.T.copy() if name.endswith("weight") else value.copy()
    return out


def _load_sb3_weights(model, flat, layout) -> None:
    import copy

    trees = {field: copy.deepcopy(jax.tree_util.tree_map(np.array, _field_params(model.state, field)))
             for field in ("actor", "actor_target", "critic", "critic_target")}  # fmt: skip
    for name, (field, path, member) in layout.items():
        holder = trees[field]
        for key in path[:-1]:
            holder = holder[key]
        value = flat[name].T if name.endswith("weight") else flat[name]
        if member is None:
            holder[path[-1]] = np.asarray(value, np.float32).reshape(holder[path[-1]].shape)
        else:
            holder[path[-1]][member] = value
    state = model.state
    model.state = state.replace(
        actor=state.actor.replace(params=jax.tree_util.tree_map(jnp.asarray, trees["actor"])),
        critic=state.critic.replace(params=jax.tree_util.tree_map(jnp.asarray, trees["critic"])),
        actor_target=jax.tree_util.tree_map(jnp.asarray, trees["actor_target"]),
        critic_target=jax.tree_util.tree_map(jnp.asarray, trees["critic_target"]),
    )


def _sb3_batches(n: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)

    def obs():
        theta = rng.uniform(-np.pi, np.pi, SB3_BATCH)
        return np.stack([np.cos(theta), np.sin(theta), rng.uniform(-8, 8, SB3_BATCH)], 1).astype(np.float32)

    return [
        dict(
            observations=obs(),
            actions=rng.uniform(-1, 1, (SB3_BATCH, 1)).astype(np.float32),
            next_observations=obs(),
            rewards=rng.uniform(-16, 0, (SB3_BATCH, 1)).astype(np.float32),
            dones=(rng.uniform(size=(SB3_BATCH, 1)) < 0.1).astype(np.float32),
            # Standard normal draws, scaled by target_policy_noise on both sides; 2x so the clip at 0.5 is exercised.
            eps=(2.0 * rng.standard_normal((SB3_BATCH, 1))).astype(np.float32),
        )
        for _ in range(n)
    ]


def _sb3_update(model, batch) -> dict[str, float]:
    import torch as th
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    samples = ReplayBufferSamples(**{k: th.as_tensor(v) for k, v in batch.items() if k != "eps"})
    original_sample, original_normal = model.replay_buffer.sample, th.Tensor.normal_
    calls = []

    def normal_(self, mean=0.0, std=1.0, **kwargs):  # SB3 draws the smoothing noise with Tensor.normal_ once a step
        calls.append(std)
        return self.copy_(th.as_tensor(batch["eps"]) * std + mean)

    model.replay_buffer.sample = lambda *args, **kwargs: samples
    th.Tensor.normal_ = normal_
    try:
        model.train(gradient_steps=1, batch_size=SB3_BATCH)
    finally:
        model.replay_buffer.sample, th.Tensor.normal_ = original_sample, original_normal
    assert len(calls) == 1
    logged = model.logger.name_to_value
    return {k: float(logged[f"train/{k}"]) for k in ("critic_loss", "actor_loss") if f"train/{k}" in logged}


def _ours_update(model, batch, monkeypatch) -> dict[str, float]:
    eps = jnp.asarray(batch["eps"])
    monkeypatch.setattr(jax.random, "normal", lambda key, shape, dtype=jnp.float32: eps.reshape(shape).astype(dtype))
    transitions = Transitions(
        observations=jnp.asarray(batch["observations"]),
        actions=jnp.asarray(batch["actions"]),
        next_observations=jnp.asarray(batch["next_observations"]),
        rewards=jnp.asarray(batch["rewards"][:, 0]),
        dones=jnp.asarray(batch["dones"][:, 0]),
        discounts=jnp.full((SB3_BATCH,), model.gamma, jnp.float32),
    )
    lr = jnp.asarray(model.lr_schedule(1.0), jnp.float32)
    try:
        model.state, metrics = model._fns.update(model.state, transitions, model.state.key, lr, jnp.int32(0))
    finally:
        monkeypatch.undo()
    out = {"critic_loss": float(metrics["critic_loss"])}
    if float(metrics["policy_update"]):
        out["actor_loss"] = float(metrics["actor_loss"])
    return out


def _compare(ours, sb3, ours_before, sb3_before, names, what):
    """Each parameter to 1e-5 relative (norm of the difference over the norm), each element to 1e-5 absolute (1% of
    one Adam step at lr 1e-3: Adam's first step lr * g / (|g| + 1e-8) amplifies round-off where a gradient is ~1e-8),
    and each parameter's change in this update to 1e-2 relative."""
    for name in names:
        x, y = ours[name].astype(np.float64), sb3[name].astype(np.float64)
        x0, y0 = ours_before[name].astype(np.float64), sb3_before[name].astype(np.float64)
        rel = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        assert rel < 1e-5, f"{what}: {name} differs by {rel:.2e} (relative)"
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-5, err_msg=f"{what}: {name}")
        change = y - y0
        floor = max(1e-4 * np.linalg.norm(y), 1e-30)  # a target moves by ~tau * lr: measure against the weights too
        rel = np.linalg.norm((x - x0) - change) / max(np.linalg.norm(change), floor)
        assert rel < 1e-2, f"{what}: the change of {name} differs by {rel:.2e} (relative)"


@pytest.mark.bench
@pytest.mark.parametrize("algo", ["TD3", "DDPG"])
def test_one_update_matches_sb3(algo, monkeypatch):
    import stable_baselines3 as sb3
    import torch as th
    from stable_baselines3.common.logger import configure

    th.set_num_threads(1)
    kwargs = dict(batch_size=SB3_BATCH, learning_starts=0, policy_kwargs=dict(net_arch=SB3_ARCH), seed=0)
    theirs = getattr(sb3, algo)("MlpPolicy", "Pendulum-v1", device="cpu", **kwargs)
    theirs.set_logger(configure(None, []))
    ours = ALGOS[algo]("MlpPolicy", "Pendulum-v1", **kwargs)
    n_critics = 2 if algo == "TD3" else 1
    layout = _sb3_layout(n_critics)
    init = _sb3_flat(theirs)
    assert set(init) == set(layout), sorted(set(init) ^ set(layout))
    _load_sb3_weights(ours, init, layout)
    np.testing.assert_array_equal(_ours_flat(ours, layout)["actor.mu.0.weight"], init["actor.mu.0.weight"])

    # TD3: update 1 is critic-only, update 2 a policy step (actor, both targets); DDPG: both are policy steps.
    for step, batch in enumerate(_sb3_batches(3)):
        before, ours_before = _sb3_flat(theirs), _ours_flat(ours, layout)
        sb3_losses = _sb3_update(theirs, batch)
        our_losses = _ours_update(ours, batch, monkeypatch)
        after_sb3, after_ours = _sb3_flat(theirs), _ours_flat(ours, layout)
        _compare(after_ours, after_sb3, ours_before, before, list(layout), f"{algo} update {step + 1}")
        policy_step = algo == "DDPG" or (step + 1) % 2 == 0
        assert set(our_losses) == ({"critic_loss", "actor_loss"} if policy_step else {"critic_loss"})
        for name, value in our_losses.items():
            # SB3's logger keeps the last value of actor_loss across a phase without one: compare on policy steps.
            assert value == pytest.approx(sb3_losses[name], rel=1e-5, abs=1e-6), f"{algo} update {step + 1} {name}"
        moved = any(not np.array_equal(before[n], after_sb3[n]) for n in layout if n.startswith("actor."))
        assert moved == policy_step
