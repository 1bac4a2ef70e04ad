"""No recompilation in steady state: predict() compiles once per input batch shape, and neither a
learning-rate schedule, nor a varying number of gradient steps, nor changing VecNormalize statistics
ever recompiles the training call.

Compilations are counted two ways: the size of a jitted function's cache (``_cache_size()``), and
JAX's monitoring event for every XLA compilation request (which fires for persistent-cache hits too,
so it counts what a cold process would compile).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from sbx_fast import SAC
from sbx_fast.common.env_util import make_vec_env
from sbx_fast.common.vec_env import VecNormalize


def cache_size(fn) -> int:
    size = getattr(fn, "_cache_size", None)
    if size is None:
        pytest.skip("this JAX version's jitted functions have no _cache_size()")
    return size()


def test_counter_sees_compilations(count_compiles):
    """The event listener works on this JAX version (otherwise the zero counts below would prove nothing)."""
    with count_compiles() as counter:
        jax.jit(lambda x: x * 3.0 + 1.0)(np.arange(7.0))
    assert sum(counter.values()) >= 1


@pytest.mark.parametrize("deterministic", [True, False])
def test_predict_compiles_once_per_shape(make_env, tiny_kwargs, deterministic, count_compiles):
    env = make_env("float64")  # float64 observations: cast once on the host, never a new compile
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs)
    act = model._driver.jit_act_deterministic if deterministic else model._driver.jit_act_stochastic
    rng = np.random.default_rng(0)

    with count_compiles() as first:
        model.predict(rng.uniform(-1, 1, 3), deterministic=deterministic)
    assert cache_size(act) == 1
    assert sum(first.values()) >= 1
    with count_compiles() as single:
        for _ in range(5):
            model.predict(rng.uniform(-1, 1, 3), deterministic=deterministic)  # float64
            model.predict(rng.uniform(-1, 1, 3).astype(np.float32), deterministic=deterministic)
            model.predict(list(rng.uniform(-1, 1, 3)), deterministic=deterministic)
    assert sum(single.values()) == 0, f"predict() on one observation recompiled: {dict(single)}"
    assert cache_size(act) == 1

    model.predict(rng.uniform(-1, 1, (4, 3)), deterministic=deterministic)
    assert cache_size(act) == 2
    with count_compiles() as batch:
        for _ in range(5):
            model.predict(rng.uniform(-1, 1, (4, 3)), deterministic=deterministic)
            model.predict(rng.uniform(-1, 1, (4, 3)).astype(np.float32), deterministic=deterministic)
    assert sum(batch.values()) == 0, f"predict() on a batch recompiled: {dict(batch)}"
    assert cache_size(act) == 2


def test_predict_multi_input_compiles_once(make_env, tiny_kwargs, count_compiles):
    env = make_env("dict")
    model = SAC("MultiInputPolicy", env, seed=0, **tiny_kwargs)
    model.predict(env.observation_space.sample(), deterministic=True)
    with count_compiles() as counter:
        for _ in range(5):
            model.predict(env.observation_space.sample(), deterministic=True)
    assert sum(counter.values()) == 0, dict(counter)
    assert cache_size(model._driver.jit_act_deterministic) == 1


def test_schedule_and_varying_gradient_steps_do_not_recompile(make_env, tiny_kwargs, count_compiles):
    """gradient_steps=-1 with episodic training on episodes of random length (3..15 steps): every training
    phase has another number of steps and another learning rate, and the training call compiles once."""
    tiny_kwargs["learning_starts"] = 0
    model = SAC(
        "MlpPolicy",
        make_env("varying"),
        learning_rate=lambda progress: 1e-3 * progress + 1e-5,
        train_freq=(1, "episode"),
        gradient_steps=-1,
        seed=0,
        **tiny_kwargs,
    )
    phases = []
    original_train = model.train

    def recording_train(gradient_steps, batch_size=256):
        phases.append((gradient_steps, float(model.lr_schedule(model._current_progress_remaining))))
        original_train(gradient_steps, batch_size)

    model.train = recording_train
    model.learn(total_timesteps=60)  # warm-up: compiles everything once
    assert cache_size(model._driver.jit_train) == 1

    with count_compiles() as counter:
        model.learn(total_timesteps=120, reset_num_timesteps=False)
    assert sum(counter.values()) == 0, f"steady-state learn() compiled: {dict(counter)}"
    assert cache_size(model._driver.jit_train) == 1
    # The test exercised what it claims: several step counts and learning rates.
    assert len({steps for steps, _ in phases}) >= 3
    assert len({lr for _, lr in phases}) >= 5


def test_manual_train_calls_do_not_recompile(make_env, tiny_kwargs, count_compiles):
    model = SAC("MlpPolicy", make_env("box"), seed=0, **tiny_kwargs).learn(total_timesteps=40)
    size = cache_size(model._driver.jit_train)
    with count_compiles() as counter:
        for steps in (1, 3, 7, 20, 2):
            model.train(gradient_steps=steps, batch_size=tiny_kwargs["batch_size"])
    assert sum(counter.values()) == 0, dict(counter)
    assert cache_size(model._driver.jit_train) == size == 1


def test_vec_normalize_statistics_do_not_recompile(make_env, tiny_kwargs, count_compiles):
    env = VecNormalize(make_vec_env(lambda: make_env("counter"), n_envs=1), gamma=0.99)
    model = SAC("MlpPolicy", env, seed=0, **tiny_kwargs).learn(total_timesteps=30)
    with count_compiles() as counter:
        model.learn(total_timesteps=30, reset_num_timesteps=False)
    assert sum(counter.values()) == 0, dict(counter)
    assert cache_size(model._driver.jit_train) == 1


def test_n_envs_and_step_train_freq_steady_state(tiny_kwargs, count_compiles):
    """Several envs, train_freq in steps, gradient_steps=-1: the steady state compiles nothing."""
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = SAC("MlpPolicy", env, gradient_steps=-1, seed=0, **tiny_kwargs).learn(total_timesteps=40)
    with count_compiles() as counter:
        model.learn(total_timesteps=40, reset_num_timesteps=False)
    assert sum(counter.values()) == 0, dict(counter)


def test_replay_buffer_compiles_its_insert_ahead(count_compiles):
    """The chunk insert is compiled on a background thread when the buffer is made, so the first flush of the
    warm-up (random actions, no training call yet) does not stall an env step on a compile."""
    import gymnasium as gym

    from sbx_fast.common.buffers import ReplayBuffer

    env = gym.make("Pendulum-v1")
    buffer = ReplayBuffer(1000, env.observation_space, env.action_space, chunk_size=7)
    buffer._insert_ready.result(timeout=60)  # the background compile is done
    obs = np.zeros((1, 3), np.float32)
    with count_compiles() as compiles:
        for _ in range(7):
            buffer.add(obs, obs + 1.0, np.zeros((1, 1), np.float32), np.ones(1), np.zeros(1), [{}])
        buffer.flush()
        assert buffer.size() == 7
    assert not [name for name in compiles if "_insert_jit" in name], dict(compiles)  # named "jit(_insert_jit)"
    np.testing.assert_array_equal(buffer.next_observations[:7, 0], np.ones((7, 3), np.float32))


def test_static_loop_length_is_the_phase_count_on_accelerators(make_env, tiny_kwargs, monkeypatch):
    """On a GPU the driver compiles the usual number of gradient steps per phase as a constant loop length; on the
    CPU it keeps the traced loop alone; episodic training has no usual count."""
    import sbx_fast.drivers.host_off_policy as off_policy

    assert SAC("MlpPolicy", make_env("box"), gradient_steps=4, seed=0, **tiny_kwargs)._driver.static_steps is None
    monkeypatch.setattr(off_policy, "compute_platform", lambda: "gpu")
    assert SAC("MlpPolicy", make_env("box"), gradient_steps=4, seed=0, **tiny_kwargs)._driver.static_steps == 4
    env = make_vec_env("Pendulum-v1", n_envs=2, seed=0)
    model = SAC("MlpPolicy", env, gradient_steps=-1, train_freq=3, seed=0, **tiny_kwargs)
    assert model._driver.static_steps == 6
    model = SAC("MlpPolicy", make_env("box"), gradient_steps=-1, train_freq=(1, "episode"), seed=0, **tiny_kwargs)
    assert model._driver.static_steps is None


def test_static_loop_length_gives_the_same_updates(make_env, tiny_kwargs):
    """The constant-length loop (forced here on the CPU) and the traced loop give the same parameters; a phase
    with another count takes the traced loop, so there are two programs and no more."""

    def run(static: bool) -> SAC:
        model = SAC("MlpPolicy", make_env("box"), gradient_steps=3, seed=0, **tiny_kwargs)
        if static:
            model._driver.static_steps = 3
        model.learn(total_timesteps=40)
        for steps in (2, 3, 5):
            model.train(gradient_steps=steps, batch_size=tiny_kwargs["batch_size"])
        return model

    traced, static = run(False), run(True)
    assert cache_size(traced._driver.jit_train) == 1 and cache_size(static._driver.jit_train) == 2
    for a, b in zip(jax.tree_util.tree_leaves(traced.state), jax.tree_util.tree_leaves(static.state), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
