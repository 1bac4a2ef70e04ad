"""DQN: the math against NumPy, runs over the observation spaces, several envs and n-step returns, SB3's exploration
schedule, target-update clock and epsilon-greedy ``predict``, save/load, clear errors, learning CartPole, and (bench)
one update and one target update against Stable-Baselines3's DQN."""

from __future__ import annotations

import inspect

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import DQN
from sbx_fast.agents.dqn.core import clip_grad_norm, greedy_actions, huber_loss, q_td_target, select_q_values
from sbx_fast.common.buffers import Transitions
from sbx_fast.common.callbacks import BaseCallback, EvalCallback, StopTrainingOnRewardThreshold
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.errors import SbxFastInputError, UnsupportedSpaceError
from sbx_fast.common.utils import LinearSchedule
from sbx_fast.common.vec_env import DummyVecEnv

ACTIONS = spaces.Discrete(3)
TINY = dict(learning_starts=10, batch_size=16, buffer_size=1000, train_freq=4, policy_kwargs=dict(net_arch=[32, 32]))


def tiny(**overrides):
    kwargs = {key: (dict(value) if isinstance(value, dict) else value) for key, value in TINY.items()}
    kwargs.update(overrides)
    return kwargs


def cartpole(n_envs: int, **kwargs) -> DQN:
    """The run tests' CartPole model: n_envs envs, 3-step returns (one compiled program per n_envs)."""
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0, vec_env_cls=DummyVecEnv)
    return DQN("MlpPolicy", env, n_steps=3, seed=0, **tiny(**kwargs))


def leaves(tree) -> list[np.ndarray]:
    return [np.asarray(leaf) for leaf in jax.tree_util.tree_leaves(tree)]


def assert_same_tree(a, b) -> None:
    for x, y in zip(leaves(a), leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)


# -- the math against NumPy ------------------------------------------------------------------------


def test_q_td_target():
    rng = np.random.default_rng(0)
    rewards, next_q = rng.normal(size=8).astype(np.float32), rng.normal(size=(8, 3)).astype(np.float32)
    dones = np.array([0, 1, 0, 0, 1, 0, 0, 0], np.float32)
    discounts = np.array([0.99] * 4 + [0.99**3] * 4, np.float32)
    expected = rewards + (1 - dones) * discounts * next_q.max(axis=1)
    np.testing.assert_allclose(q_td_target(rewards, dones, discounts, next_q), expected, rtol=1e-6)


def test_select_q_values_and_greedy_actions():
    q = np.array([[1.0, 3.0, 2.0], [5.0, 5.0, 0.0], [-1.0, -2.0, -0.5]], np.float32)
    np.testing.assert_array_equal(select_q_values(q, jnp.array([2, 0, 1])), [2.0, 5.0, -2.0])
    actions = greedy_actions(q)
    np.testing.assert_array_equal(actions, [1, 0, 2])  # a tie gives the first maximum, as torch.argmax
    assert actions.dtype == jnp.int32


def test_huber_loss():
    pred = np.array([0.0, 0.5, -0.99, 1.0, 3.0, -4.0], np.float32)
    target = np.zeros(6, np.float32)
    error = np.abs(pred - target)
    expected = np.mean(np.where(error < 1, 0.5 * error**2, error - 0.5))
    np.testing.assert_allclose(huber_loss(pred, target), expected, rtol=1e-6)
    # The gradient is the clipped error (smooth L1), divided by the batch size.
    grad = jax.grad(lambda p: huber_loss(p, target))(pred)
    np.testing.assert_allclose(grad, np.clip(pred, -1, 1) / 6, rtol=1e-6)


@pytest.mark.parametrize("max_norm", [0.1, 1e3])
def test_clip_grad_norm(max_norm):
    rng = np.random.default_rng(1)
    grads = {"a": rng.normal(size=(3, 4)).astype(np.float32), "b": rng.normal(size=5).astype(np.float32)}
    norm = np.sqrt(sum(np.sum(g.astype(np.float64) ** 2) for g in grads.values()))
    scale = min(1.0, max_norm / (norm + 1e-6))  # torch.nn.utils.clip_grad_norm_
    clipped, total = clip_grad_norm(grads, max_norm)
    np.testing.assert_allclose(total, norm, rtol=1e-6)
    for name in grads:
        np.testing.assert_allclose(clipped[name], grads[name] * scale, rtol=1e-6)


def test_update_is_the_huber_step(make_env):
    """One update against the same step written with the pure functions and optax (the loss, the clipped gradient)."""
    model = DQN("MlpPolicy", make_env("box", action_space=ACTIONS), seed=0, **tiny(learning_rate=1e-3, max_grad_norm=0.05))
    fns, state = model._fns, model.state
    rng = np.random.default_rng(2)
    batch = Transitions(
        observations=rng.uniform(-1, 1, (16, 3)).astype(np.float32),
        actions=rng.integers(0, 3, (16, 1)).astype(np.float32),
        next_observations=rng.uniform(-1, 1, (16, 3)).astype(np.float32),
        rewards=rng.normal(size=16).astype(np.float32),
        dones=(rng.uniform(size=16) < 0.3).astype(np.float32),
        discounts=np.full(16, 0.99, np.float32),
    )
    # Compiled, not run op by op (each primitive would compile on its own).
    new, metrics = jax.jit(lambda s, b: fns.update(s, b, jax.random.PRNGKey(0), jnp.float32(1e-3), 0))(state, batch)
    next_q = np.asarray(model.q_net_target(batch.next_observations))
    target = batch.rewards + (1 - batch.dones) * 0.99 * next_q.max(axis=1)

    def loss(params):
        q = fns.q_net.apply(params, batch.observations)
        return huber_loss(jnp.take_along_axis(q, batch.actions.astype(np.int32), axis=1)[:, 0], target)

    value, grads = jax.jit(jax.value_and_grad(loss))(state.q_net.params)
    np.testing.assert_allclose(metrics["loss"], value, rtol=1e-6)
    norm = np.sqrt(sum(np.sum(g**2) for g in leaves(grads)))
    assert norm > 0.05  # the clipping is exercised
    grads = jax.tree_util.tree_map(lambda g: g * (0.05 / (norm + 1e-6)), grads)
    updates, _ = jax.jit(fns.tx.update)(grads, state.q_net.opt_state, state.q_net.params)
    expected = jax.tree_util.tree_map(jnp.add, state.q_net.params, updates)
    for x, y in zip(leaves(new.q_net.params), leaves(expected), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-7)
    assert_same_tree(new.q_net_target, state.q_net_target)  # the update leaves the target alone
    assert int(new.n_updates) == 1


# -- runs ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_name", ["box", "discrete", "multidiscrete", "image", "dict"])
def test_observation_spaces(make_env, env_name):
    env = make_env(env_name, action_space=ACTIONS)
    model = DQN("MultiInputPolicy" if env_name == "dict" else "MlpPolicy", env, seed=0, **tiny())
    assert model.learn(total_timesteps=48) is model
    assert model.num_timesteps == 48
    assert model._n_updates == int(model.state.n_updates) == 10  # after the rollouts of 4 ending at 12, 16, ..., 48
    # Discrete actions are stored as they are (SB3's shape (n_envs, 1)), no scaling.
    stored = model.replay_buffer.actions[:48]
    assert stored.shape == (48, 1, 1)
    assert set(np.unique(stored)) <= {0.0, 1.0, 2.0}
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == () and ACTIONS.contains(action)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_n_envs_and_n_steps(n_envs):
    model = cartpole(n_envs).learn(total_timesteps=60)
    env = model.get_env()
    assert model.num_timesteps == 60
    assert model.replay_buffer.n_steps == 3 and model.replay_buffer.actions.shape[1:] == (n_envs, 1)
    assert model._n_updates > 0
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (n_envs,) and actions.dtype == np.int64
    sampled, _ = model.predict(env.reset(), deterministic=False)
    assert sampled.shape == (n_envs,) and all(env.action_space.contains(a) for a in sampled)


def test_discrete_space_with_start(make_env):
    space = spaces.Discrete(3, start=-1)
    model = DQN("MlpPolicy", make_env("box", action_space=space), seed=0, **tiny()).learn(60)
    stored = np.unique(model.replay_buffer.actions[:60])
    assert set(stored) <= {-1.0, 0.0, 1.0}
    obs = np.random.default_rng(0).uniform(-1, 1, (32, 3)).astype(np.float32)
    q = np.asarray(model.q_net(obs))
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], q.argmax(axis=1) - 1)


# -- SB3's exploration schedule and target-update clock ------------------------------------------------


class _Record(BaseCallback):
    """The exploration rate after each vec-env step (read at the next one: _on_step runs after on_step)."""

    def __init__(self) -> None:
        super().__init__()
        self.rates: list[float] = []

    def _on_step(self) -> bool:
        self.rates.append(self.model.exploration_rate)
        return True


def test_exploration_schedule(make_env):
    model = DQN("MlpPolicy", make_env("box", action_space=ACTIONS), exploration_fraction=0.3, exploration_final_eps=0.1,
                seed=0, **tiny())  # fmt: skip
    record = _Record()
    model.learn(total_timesteps=100, callback=record)
    schedule = LinearSchedule(1.0, 0.1, 0.3)  # SB3's get_linear_fn(initial, final, fraction)
    expected = [0.0] + [schedule(1.0 - t / 100) for t in range(1, 100)]
    np.testing.assert_allclose(record.rates, expected, rtol=1e-12)
    assert model.exploration_rate == pytest.approx(0.1)
    assert model.logger.name_to_value["rollout/exploration_rate"] == pytest.approx(0.1)


@pytest.mark.parametrize("n_envs, interval", [(1, 5), (3, 7), (3, 2)])
def test_target_update_clock(n_envs, interval):
    if n_envs > interval:
        with pytest.warns(UserWarning, match="greater than the target network update interval"):
            model = cartpole(n_envs, target_update_interval=interval)
    else:
        model = cartpole(n_envs, target_update_interval=interval)
    calls = []
    update = model._update_target
    model._update_target = lambda: (calls.append(model._n_calls), update())[1]
    model.learn(total_timesteps=120)
    every = max(interval // n_envs, 1)  # SB3: self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0
    assert model._n_calls == model.num_timesteps // n_envs
    assert calls == [k for k in range(1, model._n_calls + 1) if k % every == 0]


def test_target_update_is_polyak(make_env):
    model = DQN("MlpPolicy", make_env("box", action_space=ACTIONS), tau=0.3, seed=0, **tiny()).learn(40)
    before, q = model.state.q_net_target, model.state.q_net.params
    assert not all(np.array_equal(x, y) for x, y in zip(leaves(before), leaves(q), strict=True))
    model._update_target()
    for new, old, online in zip(leaves(model.state.q_net_target), leaves(before), leaves(q), strict=True):
        np.testing.assert_allclose(new, 0.3 * online + 0.7 * old, rtol=1e-6, atol=1e-7)
    # tau = 1: a copy.
    model.tau = 1.0
    model._update_target()
    assert_same_tree(model.state.q_net_target, model.state.q_net.params)


def test_skipped_copies_change_nothing():
    """With tau=1 a copy onto a target that already equals the Q-network is skipped: the run is the same, bit for
    bit, as one that makes every copy."""

    def run(skip: bool) -> DQN:
        model = cartpole(3, target_update_interval=4)  # a copy after every vec-env step, training every 4
        if not skip:
            update = model._update_target
            model._update_target = lambda: (setattr(model, "_target_synced", None), update())[1]
        return model.learn(total_timesteps=120)

    assert_same_tree(run(True).state, run(False).state)


# -- epsilon-greedy predict ------------------------------------------------------------------------


def test_epsilon_greedy_predict():
    model = cartpole(3)
    obs = model.get_env().reset()
    greedy, _ = model.predict(obs, deterministic=True)
    model.exploration_rate = 0.0
    np.testing.assert_array_equal(model.predict(obs)[0], greedy)
    model.exploration_rate = 1.0
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], greedy)
    np.testing.assert_array_equal(model.policy.predict(obs)[0], greedy)  # SB3's policy.predict never explores
    # SB3's DQN.predict: one np.random.rand() per call for the whole batch, then n_batch samples of the action
    # space (a vectorized observation) or one (a single observation).
    model.exploration_rate = 0.5
    np.random.seed(3)
    model.action_space.seed(4)
    got = [model.predict(obs)[0] for _ in range(20)] + [model.predict(obs[0])[0] for _ in range(10)]
    np.random.seed(3)
    space = spaces.Discrete(2)
    space.seed(4)
    expected = []
    for i in range(30):
        n = 3 if i < 20 else None
        if np.random.rand() < 0.5:
            expected.append(np.array([space.sample() for _ in range(n)]) if n else np.array(space.sample()))
        else:
            expected.append(greedy if n else greedy[0])
    for a, b in zip(got, expected, strict=True):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b)


# -- save / load -----------------------------------------------------------------------------------


def test_save_load_round_trip(make_env, tmp_path):
    model = DQN("MlpPolicy", make_env("box", action_space=ACTIONS), target_update_interval=20, seed=0, **tiny())
    model.learn(total_timesteps=60)
    obs = np.random.default_rng(5).uniform(-1, 1, (16, 3)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "dqn.zip")
    loaded = DQN.load(tmp_path / "dqn.zip", env=make_env("box", action_space=ACTIONS))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert_same_tree(loaded.get_parameters(), model.get_parameters())
    for name in ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps", "target_update_interval",
                 "max_grad_norm", "tau", "exploration_rate", "_n_calls", "num_timesteps", "policy_kwargs"):  # fmt: skip
        assert getattr(loaded, name) == getattr(model, name), name
    assert "q_net=" in repr(loaded.policy)
    loaded.learn(total_timesteps=20, reset_num_timesteps=False)
    assert loaded.num_timesteps == 80


# -- errors ----------------------------------------------------------------------------------------


def test_box_actions_are_refused(make_env):
    with pytest.raises(UnsupportedSpaceError, match=r"The algorithm only supports Discrete as action spaces but Box"):
        DQN("MlpPolicy", make_env("box"))
    with pytest.raises(AssertionError, match="only supports Discrete"):  # what SB3 users catch
        DQN("MlpPolicy", make_env("box", action_space=spaces.MultiDiscrete([2, 3])))


def test_jax_env_is_refused():
    from sbx_fast.envs.pendulum import Pendulum

    with pytest.raises(SbxFastInputError, match="not on a JAX env"):
        DQN("MlpPolicy", Pendulum())
    model = cartpole(1)
    with pytest.raises(SbxFastInputError, match="not on a JAX env"):
        model.set_env(Pendulum())
    # No device driver, so no n_envs (nor the base classes' gSDE and action-noise arguments, which SB3's DQN lacks).
    assert not {"n_envs", "action_noise", "use_sde"} & set(inspect.signature(DQN).parameters)
    with pytest.raises(TypeError, match="n_envs"):
        DQN("MlpPolicy", "CartPole-v1", n_envs=2)


@pytest.mark.parametrize(
    "policy_kwargs, match",
    [
        (dict(n_critics=2), "n_critics"),
        (dict(net_arch=dict(pi=[8], qf=[8])), "list of layer sizes"),
        (dict(net_arch=[0]), "positive"),
    ],
)
def test_bad_policy_kwargs(policy_kwargs, match):
    with pytest.raises(SbxFastInputError, match=match):
        DQN("MlpPolicy", "CartPole-v1", policy_kwargs=policy_kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(target_update_interval=0), "target_update_interval"),
        (dict(exploration_final_eps=1.5), "exploration_final_eps"),
        (dict(max_grad_norm=0), "max_grad_norm"),
    ],
)
def test_bad_hyperparameters(kwargs, match):
    with pytest.raises(SbxFastInputError, match=match):
        DQN("MlpPolicy", "CartPole-v1", **kwargs)


# -- learning --------------------------------------------------------------------------------------

# RL Zoo's DQN CartPole-v1 hyperparameters (rl-zoo3 hyperparams/dqn.yml), n_timesteps 5e4.
ZOO_CARTPOLE = dict(
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
    policy_kwargs=dict(net_arch=[256, 256]),
)


def test_learns_cartpole():
    """A mean return of 400 or more (10 deterministic episodes) within RL Zoo's budget of 5e4 steps: evaluated every
    2500 steps, training stops at the first evaluation that reaches it (DQN's return swings from one evaluation to the
    next on CartPole, in SB3 too: the final return of a 5e4-step run is a lottery). On this session's 2-core CPU the
    evaluations reached 400 after 37.5k (seed 0), 10k (seed 1) and 35k (seed 2) steps."""
    evaluation = EvalCallback(
        make_vec_env("CartPole-v1", n_envs=1, seed=100),
        callback_on_new_best=StopTrainingOnRewardThreshold(400),
        n_eval_episodes=10,
        eval_freq=2500,
        deterministic=True,
        verbose=0,
    )
    model = DQN("MlpPolicy", "CartPole-v1", seed=1, **ZOO_CARTPOLE).learn(total_timesteps=50_000, callback=evaluation)
    assert evaluation.best_mean_reward >= 400, (evaluation.best_mean_reward, model.num_timesteps)
    assert model.num_timesteps <= 50_000


# -- against Stable-Baselines3 (bench: needs torch) --------------------------------------------------


def _flax_from_torch(state_dict) -> dict:
    """SB3's QNetwork (Linear, ReLU, Linear, ReLU, Linear) in sbx_fast's DiscreteQNetwork layout."""

    def linear(i: int) -> dict:
        return {
            "kernel": jnp.asarray(state_dict[f"q_net.{i}.weight"].numpy().T),
            "bias": jnp.asarray(state_dict[f"q_net.{i}.bias"].numpy()),
        }

    return {"params": {"MLP_0": {"Linear_0": linear(0), "Linear_1": linear(2)}, "Linear_0": linear(4)}}


@pytest.mark.bench
@pytest.mark.parametrize("max_grad_norm", [10.0, 0.05])
def test_one_update_and_target_update_as_sb3(max_grad_norm):
    import torch as th
    from stable_baselines3 import DQN as SB3DQN
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    kwargs = dict(learning_rate=1e-3, batch_size=32, learning_starts=0, tau=0.3, target_update_interval=1,
                  max_grad_norm=max_grad_norm, policy_kwargs=dict(net_arch=[64, 64]))  # fmt: skip
    sb3 = SB3DQN("MlpPolicy", "CartPole-v1", device="cpu", seed=0, **kwargs)
    sb3.set_logger(configure(None, []))
    ours = DQN("MlpPolicy", "CartPole-v1", seed=0, **kwargs)
    params, target = _flax_from_torch(sb3.q_net.state_dict()), _flax_from_torch(sb3.q_net_target.state_dict())
    q_net = ours.state.q_net.replace(params=params, opt_state=ours._fns.tx.init(params))
    ours.state = ours.state.replace(q_net=q_net, q_net_target=target)

    rng = np.random.default_rng(0)
    n = 32
    batch = dict(
        observations=rng.normal(size=(n, 4)).astype(np.float32),
        actions=rng.integers(0, 2, (n, 1)),
        next_observations=rng.normal(size=(n, 4)).astype(np.float32),
        dones=(rng.uniform(size=(n, 1)) < 0.2).astype(np.float32),
        rewards=(5 * rng.normal(size=(n, 1))).astype(np.float32),
    )
    discounts = np.where(rng.uniform(size=(n, 1)) < 0.5, 0.99, 0.99**3).astype(np.float32)  # n-step discounts too
    samples = ReplayBufferSamples(**{k: th.as_tensor(v) for k, v in batch.items()}, discounts=th.as_tensor(discounts))
    sb3.replay_buffer.sample = lambda *args, **kw: samples
    sb3.train(gradient_steps=1, batch_size=n)
    transitions = Transitions(
        observations=batch["observations"],
        actions=batch["actions"].astype(np.float32),
        next_observations=batch["next_observations"],
        rewards=batch["rewards"][:, 0],
        dones=batch["dones"][:, 0],
        discounts=discounts[:, 0],
    )
    new, metrics = ours._fns.update(ours.state, transitions, jax.random.PRNGKey(0), jnp.float32(1e-3), 0)
    ours.state = new
    assert float(metrics["loss"]) == pytest.approx(sb3.logger.name_to_value["train/loss"], rel=1e-5)
    theirs = _flax_from_torch(sb3.q_net.state_dict())
    for x, y, x0 in zip(leaves(new.q_net.params), leaves(theirs), leaves(params), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-5)
        np.testing.assert_allclose(x - x0, y - x0, atol=1e-5)  # the change, about lr per parameter after one Adam step

    # The target update of _on_step (interval 1: at every call), Polyak with tau 0.3.
    sb3._on_step()
    ours._on_step()
    for x, y in zip(leaves(ours.state.q_net_target), leaves(_flax_from_torch(sb3.q_net_target.state_dict())), strict=True):
        np.testing.assert_allclose(x, y, atol=1e-6)
