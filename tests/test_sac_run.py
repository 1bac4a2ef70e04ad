"""SAC runs end to end over observation spaces, env counts and the hyperparameters users change,
and each run leaves the state SB3's semantics predict (step counts, update counts, buffer contents)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import flax.linen as nn
import gymnasium as gym
import jax
import numpy as np
import pytest

from sbx_fast import SAC
from sbx_fast.common.buffers import NStepReplayBuffer
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise
from sbx_fast.common.vec_env import DummyVecEnv, SubprocVecEnv


def n_params(tree) -> int:
    return sum(int(np.prod(np.shape(leaf))) for leaf in jax.tree_util.tree_leaves(tree))


def mlp_params(sizes: list[int]) -> int:
    """Weights + biases of dense layers in_dim -> sizes[0] -> ... -> sizes[-1]."""
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=False))


def assert_valid_actions(model: SAC, obs) -> None:
    action, state = model.predict(obs, deterministic=True)
    assert state is None
    space = model.action_space
    assert action.shape == space.shape
    assert action.dtype == space.dtype
    assert np.all(action >= space.low) and np.all(action <= space.high)
    sampled, _ = model.predict(obs, deterministic=False)
    assert np.all(sampled >= space.low) and np.all(sampled <= space.high)


# -- observation spaces ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "env_name", ["box", "box_2x3", "float64", "image", "discrete", "multidiscrete", "multibinary", "dict"]
)
def test_observation_spaces(make_env, tiny_kwargs, env_name):
    env = make_env(env_name)
    policy = "MultiInputPolicy" if env_name == "dict" else "MlpPolicy"
    model = SAC(policy, env, seed=0, **tiny_kwargs)
    assert model.learn(total_timesteps=50) is model
    assert model.num_timesteps == 50
    assert model.replay_buffer.size() == 50
    assert int(model.state.n_updates) == 50 - tiny_kwargs["learning_starts"]
    obs, _ = env.reset(seed=1)
    assert_valid_actions(model, obs)
    # The stored observations are those the env produced (float64 cast once to float32).
    stored = model.replay_buffer.observations
    if env_name == "dict":
        assert set(stored) == set(env.observation_space.spaces)
        assert stored["mat"].shape == (1000, 1, 2, 3)
    else:
        assert stored.shape[2:] == env.observation_space.shape
    if env_name == "float64":
        assert stored.dtype == np.float32
    if env_name == "image":
        assert stored.dtype == np.uint8


def test_gymnasium_env_id(tiny_kwargs):
    tiny_kwargs["learning_starts"] = 1000  # only the env handling is under test here
    model = SAC("MlpPolicy", "Pendulum-v1", seed=0, **tiny_kwargs).learn(40)
    assert model.num_timesteps == 40
    assert model.get_env().num_envs == 1
    assert model.replay_buffer.size() == 40


# -- several envs ---------------------------------------------------------------------------------


# The multi-env tests use Pendulum (which a SubprocVecEnv worker can make by its id): they share one compilation.
@pytest.mark.parametrize("n_envs", [1, 2])
def test_n_envs(tiny_kwargs, n_envs):
    env = make_vec_env("Pendulum-v1", n_envs=n_envs, seed=0, vec_env_cls=DummyVecEnv)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=60)
    assert model.n_envs == n_envs
    assert model.num_timesteps == 60
    # SB3's layout: buffer_size // n_envs rows of n_envs transitions; one row per vec-env step.
    assert model.replay_buffer.observations.shape == (1000 // n_envs, n_envs, 3)
    assert model.replay_buffer.pos == 60 // n_envs
    # One gradient step per vec-env step once past learning_starts (train_freq=1, gradient_steps=1).
    expected_updates = sum(1 for t in range(n_envs, 61, n_envs) if t > tiny_kwargs["learning_starts"])
    assert int(model.state.n_updates) == expected_updates == model._n_updates
    assert_valid_actions(model, env.reset()[0])
    # predict on the VecEnv's batch gives one action per env.
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (n_envs, 1)


def test_subproc_vec_env(tiny_kwargs):
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=40)
        assert model.num_timesteps == 40
        assert model.replay_buffer.pos == 20
        # Both envs contributed transitions (different seeds: different observations).
        obs = model.replay_buffer.observations[:20]
        assert not np.allclose(obs[:, 0], obs[:, 1])
    finally:
        env.close()


def test_vec_env_multi_input(make_env, tiny_kwargs):
    tiny_kwargs["learning_starts"] = 1000
    env = DummyVecEnv([lambda: make_env("dict"), lambda: make_env("dict")])
    model = SAC("MultiInputPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=40)
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (2, 2)


# -- train_freq / gradient_steps ------------------------------------------------------------------


@pytest.mark.parametrize(
    "train_freq, gradient_steps, expected_updates",
    [
        (4, 1, 25),  # 25 rollouts of 4 steps, one update each
        (4, 2, 50),
        ((2, "step"), 2, 100),  # 50 rollouts of 2 steps, two updates each
        ((1, "episode"), 1, 5),  # 5 episodes of 20 steps
        ((1, "episode"), -1, 100),  # as many updates as steps collected
        (4, -1, 100),
        (5, 0, 0),  # no training at all
    ],
)
def test_train_freq(make_env, tiny_kwargs, train_freq, gradient_steps, expected_updates):
    tiny_kwargs["learning_starts"] = 0
    model = SAC("MlpPolicy", make_env("box"), train_freq=train_freq, gradient_steps=gradient_steps, seed=0, **tiny_kwargs)
    model.learn(total_timesteps=100)
    assert model.num_timesteps == 100
    assert int(model.state.n_updates) == expected_updates
    assert model._n_updates == expected_updates


def test_gradient_steps_minus_one_n_envs(make_env, tiny_kwargs):
    """gradient_steps=-1 with 2 envs: one update per transition (n_envs per vec-env step), as SB3."""
    tiny_kwargs["learning_starts"] = 0
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = SAC("MlpPolicy", env, gradient_steps=-1, seed=0, **tiny_kwargs).learn(total_timesteps=60)
    assert model.num_timesteps == 60
    assert int(model.state.n_updates) == 60


def test_training_changes_parameters(make_env, tiny_kwargs):
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    before = model.get_parameters()
    model.learn(total_timesteps=40)
    after = model.get_parameters()
    for part in ("actor", "critic"):
        old = jax.tree_util.tree_leaves(before[part]["params"])
        new = jax.tree_util.tree_leaves(after[part]["params"])
        assert any(not np.array_equal(a, b) for a, b in zip(old, new, strict=True)), f"{part} did not train"

    # The target critics moved by Polyak averaging (tau=0.005), much less than the critics.
    def largest_change(old, new):
        return max(
            float(np.max(np.abs(a - b)))
            for a, b in zip(jax.tree_util.tree_leaves(old), jax.tree_util.tree_leaves(new), strict=True)
        )

    target_change = largest_change(before["critic_target"], after["critic_target"])
    critic_change = largest_change(before["critic"]["params"], after["critic"]["params"])
    assert 0 < target_change < critic_change


def test_learning_starts_zero_and_warmup(make_env, tiny_kwargs):
    tiny_kwargs["learning_starts"] = 0
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=20)
    assert int(model.state.n_updates) == 20
    tiny_kwargs["learning_starts"] = 1000
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=20)
    assert int(model.state.n_updates) == 0
    # Warm-up actions are uniform in the action space: the stored ([-1, 1]-scaled) actions spread out.
    actions = model.replay_buffer.actions[:20, 0]
    assert np.all(np.abs(actions) <= 1.0)
    assert actions.std() > 0.3


# -- buffers --------------------------------------------------------------------------------------


def counter_step(obs: np.ndarray) -> np.ndarray:
    """CounterEnv's step index t of an observation [t, 2 t, 3 t] + 100."""
    return np.round(np.asarray(obs)[..., 0] - 100.0).astype(int)


def test_n_steps(make_env, tiny_kwargs):
    gamma = 0.9
    model = SAC("MlpPolicy", make_env("counter"), n_steps=3, gamma=gamma, seed=0, **tiny_kwargs)
    assert isinstance(model.replay_buffer, NStepReplayBuffer)
    assert model.replay_buffer.n_steps == 3
    model.learn(total_timesteps=49)  # 7 whole episodes of 7 steps (CounterEnv: reward t + 11 for the step from t)
    assert int(model.state.n_updates) == 39
    batch = model.replay_buffer.sample(256, key=jax.random.PRNGKey(0))
    t = counter_step(batch.observations)
    # The return sums up to 3 rewards, cut at the time-out after step t = 6, and bootstraps with gamma^k.
    k = np.minimum(3, 7 - t)
    expected = np.array([sum(gamma**i * (t_ + i + 11) for i in range(k_)) for t_, k_ in zip(t, k, strict=True)])
    np.testing.assert_allclose(np.asarray(batch.rewards), expected, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(batch.discounts), gamma**k, rtol=1e-6)
    np.testing.assert_array_equal(counter_step(batch.next_observations), t + k)
    np.testing.assert_array_equal(np.asarray(batch.dones), 0.0)  # time-outs are bootstrapped


def test_optimize_memory_usage(make_env, tiny_kwargs):
    model = SAC(
        "MlpPolicy",
        make_env("counter"),
        optimize_memory_usage=True,
        replay_buffer_kwargs=dict(handle_timeout_termination=False),
        seed=0,
        **tiny_kwargs,
    )
    assert model.replay_buffer.optimize_memory_usage
    assert model.replay_buffer.next_observations is None
    model.learn(total_timesteps=50)
    assert int(model.state.n_updates) == 40
    # Each observation is stored once, in order; the row after the newest holds its next observation.
    np.testing.assert_array_equal(counter_step(model.replay_buffer.observations[:51, 0]), np.r_[np.arange(50) % 7, 1])
    batch = model.replay_buffer.sample(256, key=jax.random.PRNGKey(0))
    t, next_t, dones = counter_step(batch.observations), counter_step(batch.next_observations), np.asarray(batch.dones)
    # Inside an episode the next observation is the next row; time-outs count as terminations here (SB3).
    np.testing.assert_array_equal(next_t[dones == 0], t[dones == 0] + 1)
    np.testing.assert_array_equal(dones, (t == 6).astype(np.float32))


def test_truncation_and_termination_are_stored_apart(make_env, tiny_kwargs):
    """Time-outs are flagged (bootstrapped), terminations are not; the terminal observation is stored as next obs."""
    tiny_kwargs["learning_starts"] = 1000  # only storage is under test
    for terminate in (False, True):
        env = make_env("counter") if not terminate else make_env("box", ep_length=7, terminate=True)
        model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=14)
        buffer = model.replay_buffer
        dones, timeouts = buffer.dones[:14, 0], buffer.timeouts[:14, 0]
        np.testing.assert_array_equal(np.nonzero(dones)[0], [6, 13])
        if terminate:
            assert not timeouts.any()
        else:
            np.testing.assert_array_equal(np.nonzero(timeouts)[0], [6, 13])
            # CounterEnv: the terminal next observation is t=7, not the reset observation t=0.
            np.testing.assert_array_equal(buffer.next_observations[6, 0], [107.0, 114.0, 121.0])
            np.testing.assert_array_equal(buffer.observations[7, 0], [100.0, 100.0, 100.0])


# -- exploration ----------------------------------------------------------------------------------


@pytest.mark.parametrize("noise_class", [NormalActionNoise, OrnsteinUhlenbeckActionNoise])
@pytest.mark.parametrize("n_envs", [1, 2])
def test_action_noise(tiny_kwargs, noise_class, n_envs):
    env = make_vec_env("Pendulum-v1", n_envs=n_envs, seed=0)
    noise = noise_class(mean=np.zeros(1), sigma=0.5 * np.ones(1))
    model = SAC("MlpPolicy", env, action_noise=noise, seed=0, **tiny_kwargs).learn(total_timesteps=40)
    if n_envs > 1:
        assert isinstance(model.action_noise, VectorizedActionNoise)
        assert model.action_noise.n_envs == n_envs
    stored = model.replay_buffer.actions[: 40 // n_envs]
    # Noise is added in [-1, 1] space and clipped there.
    assert np.all(stored >= -1.0) and np.all(stored <= 1.0)


# -- entropy coefficient, targets, schedules ------------------------------------------------------


@pytest.mark.parametrize(
    "ent_coef, learned, initial, extra",
    [
        ("auto", True, 1.0, {}),
        ("auto_0.1", True, 0.1, {}),
        # tau and target_update_interval as in test_target_update_interval: one compilation for both tests
        (0.05, False, 0.05, dict(tau=1.0, target_update_interval=2)),
    ],
)
def test_ent_coef(make_env, tiny_kwargs, ent_coef, learned, initial, extra):
    model = SAC("MlpPolicy", make_env("box"), ent_coef=ent_coef, seed=0, **tiny_kwargs, **extra)
    np.testing.assert_allclose(float(np.exp(model.state.log_ent_coef.params)), initial, rtol=1e-6)
    model.learn(total_timesteps=40)
    value = float(np.exp(model.state.log_ent_coef.params))
    if learned:
        assert value != pytest.approx(initial, rel=1e-6)
    else:
        assert value == pytest.approx(initial, rel=1e-6)


def test_target_update_interval(make_env, tiny_kwargs):
    """SB3's SAC counts target_update_interval in gradient steps of each training phase: with tau=1 the
    target is a copy of the critic after the last step where ``step % interval == 0``."""
    tiny_kwargs["learning_starts"] = 1000
    model = SAC("MlpPolicy", make_env("box"), tau=1.0, target_update_interval=2, ent_coef=0.05, seed=0, **tiny_kwargs)
    model.learn(total_timesteps=40)  # fills the buffer, no training
    model.train(gradient_steps=2, batch_size=tiny_kwargs["batch_size"])
    critic = jax.tree_util.tree_leaves(model.get_parameters()["critic"]["params"])
    target = jax.tree_util.tree_leaves(model.get_parameters()["critic_target"])
    # Copied after step 0, not after step 1: the critic has moved on since.
    assert not all(np.array_equal(a, b) for a, b in zip(critic, target, strict=True))
    # A phase of one step updates the target at its step 0.
    model.train(gradient_steps=1, batch_size=tiny_kwargs["batch_size"])
    critic = jax.tree_util.tree_leaves(model.get_parameters()["critic"]["params"])
    target = jax.tree_util.tree_leaves(model.get_parameters()["critic_target"])
    assert all(np.array_equal(a, b) for a, b in zip(critic, target, strict=True))


def test_learning_rate_schedule(make_env, tiny_kwargs):
    def schedule(progress_remaining: float) -> float:
        return 1e-3 * progress_remaining

    model = SAC("MlpPolicy", make_env("box"), learning_rate=schedule, seed=0, **tiny_kwargs)
    seen = []
    original_train = model.train

    def recording_train(gradient_steps, batch_size=256):
        original_train(gradient_steps, batch_size)
        seen.append((model._current_progress_remaining, float(model.state.actor.opt_state.hyperparams["learning_rate"])))

    model.train = recording_train
    model.learn(total_timesteps=40)
    assert len(seen) == 30
    for progress, lr in seen:
        # The optimizers use the schedule's value at the progress of that training phase.
        assert lr == pytest.approx(schedule(progress), rel=1e-5, abs=1e-9)
    assert seen[0][1] > seen[-1][1]
    for part in ("critic", "log_ent_coef"):
        assert float(getattr(model.state, part).opt_state.hyperparams["learning_rate"]) == pytest.approx(seen[-1][1], abs=1e-9)


# -- policy_kwargs --------------------------------------------------------------------------------


def test_net_arch_list_and_dict(make_env, tiny_kwargs):
    obs_dim, act_dim = 3, 1
    tiny_kwargs["policy_kwargs"] = dict(net_arch=[16, 8])
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    actor = n_params(model.get_parameters()["actor"]["params"])
    critic = n_params(model.get_parameters()["critic"]["params"])
    # actor: trunk, then a mean and a log-std head; critics: two Q-networks on (obs, action).
    assert actor == mlp_params([obs_dim, 16, 8]) + 2 * mlp_params([8, act_dim])
    assert critic == 2 * mlp_params([obs_dim + act_dim, 16, 8, 1])

    tiny_kwargs["policy_kwargs"] = dict(net_arch=dict(pi=[16], qf=[8, 4]), n_critics=3)
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)  # trained in test_bfloat16
    actor = n_params(model.get_parameters()["actor"]["params"])
    critic = n_params(model.get_parameters()["critic"]["params"])
    assert actor == mlp_params([obs_dim, 16]) + 2 * mlp_params([16, act_dim])
    assert critic == 3 * mlp_params([obs_dim + act_dim, 8, 4, 1])
    q_values = model.critic(np.zeros((5, obs_dim), np.float32), np.zeros((5, act_dim), np.float32))
    assert q_values.shape[0] == 3


def test_activation_fn_by_name_and_function(make_env, tiny_kwargs):
    obs = np.linspace(-1, 1, 3).astype(np.float32)
    actions = {}
    for name, activation in (("str", "tanh"), ("flax", nn.tanh), ("relu", nn.relu)):
        tiny_kwargs["policy_kwargs"] = dict(net_arch=[32, 32], activation_fn=activation)
        model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
        actions[name] = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(actions["str"], actions["flax"])
    assert not np.allclose(actions["str"], actions["relu"])
    model.learn(total_timesteps=20)


def test_bfloat16(make_env, tiny_kwargs):
    # Also the training run of net_arch as a dict and of an ensemble of 3 critics (one compilation for all three).
    tiny_kwargs["policy_kwargs"] = dict(net_arch=dict(pi=[32], qf=[32, 32]), n_critics=3, dtype="bfloat16")
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=40)
    assert int(model.state.n_updates) == 30
    # Parameters stay float32 (only the matmuls run in bf16); training stays finite.
    for leaf in jax.tree_util.tree_leaves(model.get_parameters()["actor"]["params"]):
        assert leaf.dtype == np.float32
        assert np.all(np.isfinite(leaf))
    action, _ = model.predict(np.zeros(3, np.float32), deterministic=True)
    assert action.dtype == np.float32 and np.all(np.isfinite(action))


# -- the SB3-facing attributes --------------------------------------------------------------------


def test_sb3_attributes(make_env, tiny_kwargs):
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs)
    assert model.policy is not None and model.actor is not None and model.critic is not None
    np.testing.assert_allclose(model.policy.unscale_action(np.array([-1.0])), [-2.0])
    np.testing.assert_allclose(model.policy.unscale_action(np.array([[0.5], [1.0]])), [[1.0], [2.0]])
    np.testing.assert_allclose(model.policy.scale_action(np.array([1.0])), [0.5])
    obs = np.zeros(3, np.float32)
    np.testing.assert_array_equal(model.policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert isinstance(model.get_env().observation_space, gym.spaces.Box)


# -- no PyTorch, no stable-baselines3 -------------------------------------------------------------

_NO_TORCH_SCRIPT = r"""
import json, sys, tempfile, traceback

FORBIDDEN = ("torch", "stable_baselines3", "sb3_contrib", "sbx")
attempts = []


class Blocker:
    # Refuses the imports, as if the packages were not installed, and remembers who asked.
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in FORBIDDEN:
            stack = [frame.filename for frame in traceback.extract_stack()[:-1]]
            if any("sbx_fast" in filename for filename in stack):
                attempts.append(name)
            raise ImportError(f"{name} is blocked by the test")
        return None


sys.meta_path.insert(0, Blocker())
import gymnasium as gym
import sbx_fast
from sbx_fast import SAC
from sbx_fast.common.evaluation import evaluate_policy

model = SAC("MlpPolicy", "Pendulum-v1", learning_starts=10, batch_size=32, buffer_size=1000,
            policy_kwargs=dict(net_arch=[32, 32]), seed=0)
model.learn(30)
with tempfile.TemporaryDirectory() as folder:
    model.save(folder + "/model.zip")
    model = SAC.load(folder + "/model.zip", env=gym.make("Pendulum-v1"))
model.predict(model.get_env().reset(), deterministic=True)
evaluate_policy(model, gym.make("Pendulum-v1"), n_eval_episodes=1)
loaded = sorted(k for k in sys.modules if k.split(".")[0] in FORBIDDEN)
print(json.dumps({"attempts": attempts, "loaded": loaded}))
"""


def test_no_torch_no_sb3_imported():
    # The same compilation cache as this session (the model above is a test_n_envs[1] twin): no new compile.
    env = dict(os.environ)
    cache_dir = jax.config.jax_compilation_cache_dir
    if cache_dir:
        env.update(
            JAX_COMPILATION_CACHE_DIR=cache_dir,
            JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
            JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
        )
    result = subprocess.run([sys.executable, "-c", _NO_TORCH_SCRIPT], capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["attempts"] == [], f"sbx_fast tried to import {report['attempts']}"
    assert report["loaded"] == [], f"modules loaded: {report['loaded']}"
