"""The device driver (sbx_fast/agents/device.py): whole training runs compiled, one seed or many at once.

The toy env below exists twice, as a JAX env and as a gymnasium env, with float32 arithmetic that is exact
(a multiplication by 0.25, one addition, a clip), so that both drivers see bitwise the same transitions.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import tempfile

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast import SAC
from sbx_fast.common.callbacks import BaseCallback, StopTrainingOnMaxEpisodes
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.logger import configure
from sbx_fast.envs.batched import BatchedJaxEnv
from sbx_fast.envs.jax_env import JaxEnv, State
from sbx_fast.envs.pendulum import Pendulum

EP_LENGTH = 10
SMALL = dict(policy_kwargs=dict(net_arch=[16, 16]), batch_size=8, buffer_size=200)


class ToyJax(JaxEnv):
    """x' = clip(x + a / 4, -1, 1), reward -x'^2, x0 = 0.5, episodes of EP_LENGTH steps (truncated)."""

    traces = 0

    def reset(self, rng: jax.Array) -> State:
        zero = jnp.zeros((), jnp.float32)
        info = {"steps": jnp.zeros((), jnp.int32), "truncation": zero, "rng": rng}
        obs = jnp.full((1,), 0.5, jnp.float32)
        return State(pipeline_state=obs, obs=obs, reward=zero, done=zero, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        type(self).traces += 1
        x = jnp.clip(state.obs + 0.25 * action, -1.0, 1.0)
        steps = state.info["steps"] + 1
        truncation = (steps >= EP_LENGTH).astype(jnp.float32)
        info = {**state.info, "steps": steps, "truncation": truncation}
        return state.replace(pipeline_state=x, obs=x, reward=-(x[0] * x[0]), done=truncation, info=info)

    @property
    def observation_size(self) -> int:
        return 1

    @property
    def action_size(self) -> int:
        return 1

    @property
    def observation_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (1,), np.float32)


class ToyGym(gym.Env):
    """The same env for the host driver."""

    observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = np.full((1,), 0.5, np.float32), 0
        return self.x.copy(), {}

    def step(self, action):
        self.x = np.clip(self.x + np.float32(0.25) * np.asarray(action, np.float32), -1.0, 1.0).astype(np.float32)
        self.t += 1
        return self.x.copy(), float(-(self.x[0] * self.x[0])), False, self.t >= EP_LENGTH, {}


def leaves(model):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(model.state)]


def test_device_and_host_drivers_apply_the_same_updates():
    kwargs = dict(learning_starts=0, seed=3, **SMALL)
    host = SAC("MlpPolicy", ToyGym(), **kwargs).learn(60)
    device = SAC("MlpPolicy", ToyJax(), **kwargs)
    device.device_chunk_steps = 25  # three chunks, the last one partly idle
    device.learn(60)
    assert host.num_timesteps == device.num_timesteps == 60
    buffer_h, buffer_d = host.replay_buffer, device.replay_buffer
    assert buffer_h.pos == buffer_d.pos == 60
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        np.testing.assert_allclose(getattr(buffer_d, name), getattr(buffer_h, name), rtol=1e-6, atol=1e-7, err_msg=name)
    for a, b in zip(leaves(host), leaves(device), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert host._n_updates == device._n_updates == 60
    assert [e["r"] for e in host.ep_info_buffer] == pytest.approx([e["r"] for e in device.ep_info_buffer], rel=1e-5)


# One configuration for most tests, so that they share one compiled chunk (JAX's cache, set up in conftest.py).
CFG = dict(n_envs=2, learning_starts=10, **SMALL)
CHUNK = 8


def short_pendulum() -> Pendulum:
    return Pendulum(max_episode_steps=10)


def make_model(seed: int = 0) -> SAC:
    model = SAC("MlpPolicy", short_pendulum(), seed=seed, **CFG)
    model.device_chunk_steps = CHUNK
    return model


def test_callbacks_logger_and_compile_once_per_learn(tmp_path):
    seen = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen.append((self.num_timesteps, int(np.sum(self.locals["dones"]))))
            return True

    model = make_model()
    traces = {"n": 0}
    step = model.env.env.env.step

    def counting_step(state, action):
        traces["n"] += 1
        return step(state, action)

    model.env.env.env.step = counting_step
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(40, callback=Record(), log_interval=1)
    assert traces["n"] == 1
    assert model._jit_device.chunk._cache_size() == 1
    assert [t for t, _ in seen] == list(range(2, 42, 2))  # one on_step per vec-env step, as SB3 counts
    assert sum(d for _, d in seen) == 2 * 2  # two worlds, episodes of 10 steps
    assert len(model.ep_info_buffer) == 4 and all(e["l"] == 10 for e in model.ep_info_buffer)
    assert model._episode_num == 4 and model._n_updates == 15  # updates after steps 6..20 (num_timesteps > 10)
    model.logger.close()
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4  # log_interval=1: a dump per episode
    # As in SB3, the second of two episodes ending at one step dumps without the train/ keys the first took.
    for key in ("rollout/ep_rew_mean", "time/fps", "train/critic_loss", "train/actor_loss", "train/ent_coef"):
        assert rows[2].get(key, "") != "", key
    assert rows[2]["train/n_updates"] == "15" and rows[2]["time/total_timesteps"] == "40"
    model.set_logger(configure(None, []))

    model.learn(48, reset_num_timesteps=False)  # three more chunks: no new trace, no new compile
    assert traces["n"] == 1 and model._jit_device.chunk._cache_size() == 1
    assert model.num_timesteps == 88

    # A stop callback stops at the end of its chunk: the first episodes end at vec-env step 10, in the second.
    model.learn(400, callback=StopTrainingOnMaxEpisodes(max_episodes=1))
    assert model.num_timesteps == 32
    assert traces["n"] == 1 and model._jit_device.chunk._cache_size() == 1


def test_errors():
    with pytest.raises(SbxFastInputError, match="only valid with a JAX env"):
        SAC("MlpPolicy", "Pendulum-v1", n_envs=4)
    model = SAC("MlpPolicy", ToyJax(), train_freq=(1, "episode"), **SMALL)
    with pytest.raises(SbxFastInputError, match="train_freq in steps"):
        model.learn(10)


def test_save_load_round_trip_onto_gymnasium(tmp_path):
    model = make_model(seed=1).learn(48)
    model.save(tmp_path / "sac.zip")
    obs = np.stack([gym.make("Pendulum-v1").reset(seed=s)[0] for s in range(5)])
    expected, _ = model.predict(obs, deterministic=True)
    loaded = SAC.load(tmp_path / "sac.zip", env=gym.make("Pendulum-v1"))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
    for a, b in zip(leaves(model), leaves(loaded), strict=True):
        np.testing.assert_array_equal(a, b)
    # Back onto the JAX env, with the saved number of worlds, and training goes on.
    again = SAC.load(tmp_path / "sac.zip", env=short_pendulum())
    assert isinstance(again.env, BatchedJaxEnv) and again.env.num_envs == 2
    again.device_chunk_steps = CHUNK
    again.learn(16)
    assert again.num_timesteps == 16


def test_device_sac_learns_pendulum(seeded_eval_env):
    # SB3 zoo's Pendulum learning rate; on this seed the deterministic return is about -170 after 5000 steps.
    model = SAC(
        "MlpPolicy",
        Pendulum(),
        n_envs=1,
        learning_rate=1e-3,
        learning_starts=1000,
        seed=0,
        policy_kwargs=dict(net_arch=[64, 64]),
    )
    model.learn(5000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -400, f"device-driver SAC did not learn Pendulum: mean return {mean_reward:.1f}"


SEEDS = [5, 7]
SEEDS_STEPS = 64


@pytest.fixture(scope="module")
def seeds_result():
    from sbx_fast import train_seeds

    result = train_seeds(SAC, short_pendulum(), seeds=SEEDS, total_timesteps=SEEDS_STEPS, chunk_steps=CHUNK, **CFG)
    result.snapshot = flat_params(result.models)  # before a test trains a model further
    return result


def flat_params(models) -> np.ndarray:
    return np.stack([np.concatenate([x.ravel() for x in leaves(m)]) for m in models])


def test_many_seeds_match_each_seed_alone(seeds_result, assert_matches_alone):
    result = seeds_result
    assert [m.seed for m in result.models] == SEEDS
    alone = make_model(seed=7).learn(SEEDS_STEPS)
    together = result.models[1]
    # vmap batches the matrix products; XLA may round them differently, so this is not bitwise in general.
    curve = result.curves[1]
    assert_matches_alone(alone, together, curve)
    assert not np.allclose(result.curves[0]["ep_returns"], curve["ep_returns"])  # the seeds differ
    together.learn(16, reset_num_timesteps=False)  # each model goes on alone
    assert together.num_timesteps == SEEDS_STEPS + 16


def write_seed_params(out: str) -> None:
    """Train SEEDS as the seeds_result fixture does and save their parameters (run in a subprocess)."""
    from sbx_fast import train_seeds

    result = train_seeds(SAC, short_pendulum(), seeds=SEEDS, total_timesteps=SEEDS_STEPS, chunk_steps=CHUNK, **CFG)
    np.save(out, flat_params(result.models))


@pytest.mark.expensive  # ~40 s: a second process with two host devices compiles the seeds' program again
def test_sharded_seeds_run_on_two_devices(seeds_result):
    script = "import jax, sys; assert jax.device_count() == 2; import tests.test_device_driver as t; "
    script += "t.write_seed_params(sys.argv[1])"
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "params.npy")
        env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        command = [sys.executable, "-c", script, out]
        proc = subprocess.run(command, env=env, cwd=root, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        sharded = np.load(out)
    np.testing.assert_allclose(sharded, seeds_result.snapshot, rtol=1e-4, atol=1e-5)


@pytest.mark.expensive
@pytest.mark.parametrize("name", ["TQC", "DroQ", "CrossQ"])
def test_family_runs_on_the_device_driver(name):
    import sbx_fast

    algo = getattr(sbx_fast, name)
    kwargs = dict(SMALL)
    if name == "CrossQ":
        kwargs["policy_kwargs"] = dict(net_arch=[16, 16], renorm_warmup_steps=10)
    model = algo("MlpPolicy", ToyJax(), n_envs=2, learning_starts=10, seed=0, **kwargs).learn(60)
    assert model.num_timesteps == 60 and model._n_updates > 0
    assert all(np.all(np.isfinite(x)) for x in leaves(model))


PPO_KWARGS = dict(n_steps=16, batch_size=8, n_epochs=2, policy_kwargs=dict(net_arch=[16, 16]))


def test_device_and_host_ppo_apply_the_same_updates():
    from sbx_fast import PPO

    host = PPO("MlpPolicy", ToyGym(), seed=2, **PPO_KWARGS).learn(48)
    device = PPO("MlpPolicy", ToyJax(), seed=2, **PPO_KWARGS).learn(48)
    assert host.num_timesteps == device.num_timesteps == 48
    assert host._n_updates == device._n_updates == 6
    for a, b in zip(leaves(host), leaves(device), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert [e["r"] for e in host.ep_info_buffer] == pytest.approx([e["r"] for e in device.ep_info_buffer], rel=1e-5)


def _halve_policy_and_freeze(model) -> None:
    params = model.get_parameters()
    params["policy"] = jax.tree_util.tree_map(lambda x: x * 0.5, params["policy"])
    model.set_parameters(params)
    model.lr_schedule = lambda _: 0.0


class _HalveAfterFirstIteration(BaseCallback):
    """At the end of the first iteration: halve the policy's parameters and train on with a learning rate
    of zero, which the PPO device driver's iteration launched ahead must not miss."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.model.num_timesteps == PPO_KWARGS["n_steps"]:
            _halve_policy_and_freeze(self.model)


class _StopAfter(BaseCallback):
    def __init__(self, steps: int):
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.steps


def test_device_ppo_launched_ahead_iteration_obeys_callbacks():
    """The device driver launches iteration k + 1 before the callbacks of iteration k run; the result must be
    that of running them one after the other (its on_rollout_end comes after the iteration's update)."""
    from sbx_fast import PPO

    n = PPO_KWARGS["n_steps"]
    changed = PPO("MlpPolicy", ToyJax(), seed=3, **PPO_KWARGS).learn(3 * n, callback=_HalveAfterFirstIteration())
    by_hand = PPO("MlpPolicy", ToyJax(), seed=3, **PPO_KWARGS).learn(n)
    _halve_policy_and_freeze(by_hand)
    by_hand.learn(2 * n, reset_num_timesteps=False)
    assert changed.num_timesteps == by_hand.num_timesteps == 3 * n
    for a, b in zip(leaves(changed), leaves(by_hand), strict=True):
        np.testing.assert_array_equal(a, b)

    # Stopped in the first iteration: the model is the one-iteration model, and training goes on from it.
    stopped = PPO("MlpPolicy", ToyJax(), seed=4, **PPO_KWARGS).learn(4 * n, callback=_StopAfter(n))
    one = PPO("MlpPolicy", ToyJax(), seed=4, **PPO_KWARGS).learn(n)
    assert stopped.num_timesteps == one.num_timesteps == n
    for a, b in zip(leaves(stopped), leaves(one), strict=True):
        np.testing.assert_array_equal(a, b)
    stopped.learn(n, reset_num_timesteps=False)
    one.learn(n, reset_num_timesteps=False)
    for a, b in zip(leaves(stopped), leaves(one), strict=True):
        np.testing.assert_array_equal(a, b)


class _SetTargetKlAfterFirstIteration(BaseCallback):
    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.model.num_timesteps == PPO_KWARGS["n_steps"]:
            self.model.target_kl = 1e-6


def test_device_ppo_obeys_a_target_kl_set_by_a_callback():
    """Setting target_kl rebuilds PPO's update with the early stop (target_kl None compiles none); the iteration
    the device driver launched ahead with the old program must run again with the new one."""
    from sbx_fast import PPO

    n = PPO_KWARGS["n_steps"]
    kwargs = dict(PPO_KWARGS, n_epochs=5, learning_rate=0.05)
    changed = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs).learn(3 * n, callback=_SetTargetKlAfterFirstIteration())
    by_hand = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs).learn(n)
    by_hand.target_kl = 1e-6
    by_hand.learn(2 * n, reset_num_timesteps=False)
    assert changed._n_updates == by_hand._n_updates < 3 * 5, "the early stop did not apply after the callback set it"
    for a, b in zip(leaves(changed), leaves(by_hand), strict=True):
        np.testing.assert_array_equal(a, b)


def test_device_ppo_chunk_of_iterations_equals_one_at_a_time():
    """device_chunk_iterations = 3 compiles three iterations into one call (each with the hyperparameters of its
    own progress: a linear learning-rate schedule here); the parameters after six iterations equal those of six
    calls of one iteration, and the callbacks still see every step, every rollout and every iteration's log."""
    from sbx_fast import PPO

    n = PPO_KWARGS["n_steps"]
    kwargs = dict(PPO_KWARGS, learning_rate=lambda progress: 1e-3 * progress)
    one = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs).learn(6 * n)
    chunked = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs)
    chunked.device_chunk_iterations = 3
    counter = _CountCalls()
    chunked.learn(6 * n, callback=counter)
    assert chunked.num_timesteps == one.num_timesteps == 6 * n
    assert (counter.steps, counter.rollouts) == (6 * n, 6)
    assert chunked._n_updates == one._n_updates == 6 * PPO_KWARGS["n_epochs"]
    for a, b in zip(leaves(chunked), leaves(one), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    # A stop inside a chunk stops training at the chunk's end: the model is the chunk's (three iterations, as
    # one-at-a-time training stopped in its third), the step count the stop's.
    stopped = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs)
    stopped.device_chunk_iterations = 3
    stopped.learn(6 * n, callback=_StopAfter(n))
    three = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs).learn(6 * n, callback=_StopAfter(3 * n))
    assert (stopped.num_timesteps, three.num_timesteps) == (n, 3 * n)
    for a, b in zip(leaves(stopped), leaves(three), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    with pytest.raises(SbxFastInputError, match="device_chunk_iterations"):
        bad = PPO("MlpPolicy", ToyJax(), seed=5, **kwargs)
        bad.device_chunk_iterations = 0
        bad.learn(n)


class _CountCalls(BaseCallback):
    def __init__(self):
        super().__init__()
        self.steps = self.rollouts = 0

    def _on_step(self) -> bool:
        self.steps += 1
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1
