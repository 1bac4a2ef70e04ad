"""Shared tiny environments and fixtures for the SAC behaviour tests.

Every env here is cheap to step, seeds everything it draws from ``reset(seed=...)``, and ends
its episodes by truncation after ``ep_length`` steps (reported the gymnasium way, so that the
VecEnv turns it into ``info["TimeLimit.truncated"]``), unless said otherwise.

Tests get the envs through the ``make_env`` fixture (``make_env("dict")``), so that no test module
imports this file.
"""

from __future__ import annotations

import collections
import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

_CACHE_ENV = "SBX_FAST_TEST_JAX_CACHE"
_session_cache_dir: str | None = None


def pytest_configure(config: pytest.Config) -> None:
    """Share compiled XLA executables between the many small models of one test session.

    Every SAC model jit-compiles its own functions; models with the same spaces and hyperparameters
    compile the same program, and JAX's persistent cache turns the second compilation into a file read
    (about 5 s -> 0.5 s a model on 2 CPU cores). The cache lives in a temporary folder removed at the end
    of the session, unless ``SBX_FAST_TEST_JAX_CACHE`` names a folder to keep it in (or JAX already has
    a cache folder, from ``JAX_COMPILATION_CACHE_DIR``).
    """
    global _session_cache_dir
    import jax

    if jax.config.jax_compilation_cache_dir:  # the user's own cache (JAX_COMPILATION_CACHE_DIR) is kept
        return
    cache_dir = os.environ.get(_CACHE_ENV)
    if not cache_dir:
        cache_dir = _session_cache_dir = tempfile.mkdtemp(prefix="sbx_fast_jax_cache_")
        # pytest-xdist's workers start after this and inherit the variable: one cache for the whole session
        os.environ[_CACHE_ENV] = cache_dir
    jax.config.update("jax_compilation_cache_dir", cache_dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _session_cache_dir is not None:
        os.environ.pop(_CACHE_ENV, None)
        shutil.rmtree(_session_cache_dir, ignore_errors=True)


# Tiny networks and budgets: every run test must stay around a second of work plus compilation.
# Compilation dominates (about 4 s on 2 CPU cores for each new combination of spaces and static
# hyperparameters; a cache hit costs about 1 s of tracing), so the default envs share their shapes:
# "box", "float64", "varying" and "counter" have Pendulum-v1's spaces (obs (3,), action (1,)).
TINY_KWARGS: dict[str, Any] = dict(
    learning_starts=10,
    batch_size=32,
    buffer_size=1000,
    policy_kwargs=dict(net_arch=[32, 32]),
)


class SpaceEnv(gym.Env):
    """Observations drawn from ``observation_space``; reward -||action - 0.5||^2.

    :param observation_space: any space (Box of any shape, Discrete, MultiDiscrete, MultiBinary, Dict);
        Box(-1, 1, (3,)) by default.
    :param action_space: the action space; Box(-2, 2, (1,)) (Pendulum's) by default.
    :param ep_length: steps per episode (then truncated).
    :param terminate: end episodes by termination instead of truncation.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        ep_length: int = 20,
        terminate: bool = False,
    ) -> None:
        self.observation_space = observation_space if observation_space is not None else spaces.Box(-1, 1, (3,), np.float32)
        self.action_space = action_space if action_space is not None else spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.ep_length = ep_length
        self.terminate = terminate
        self.t = 0

    def _obs(self) -> Any:
        return self.observation_space.sample()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self.observation_space.seed(seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        reward = -float(np.sum((np.asarray(action, dtype=np.float64) - 0.5) ** 2))
        done = self.t >= self.ep_length
        return self._obs(), reward, done and self.terminate, done and not self.terminate, {}


class CounterEnv(gym.Env):
    """Observation ``[t, 2 t, 3 t] + offset`` (float32), reward ``t + 10``: every stored value is
    traceable to the step that produced it. Episodes are truncated after ``ep_length`` steps.

    :param ep_length: steps per episode.
    :param offset: added to every observation (large values make normalization visible).
    """

    def __init__(self, ep_length: int = 7, offset: float = 100.0) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.ep_length = ep_length
        self.offset = offset
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.t, 2 * self.t, 3 * self.t], dtype=np.float32) + np.float32(self.offset)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return self._obs(), float(self.t + 10), False, self.t >= self.ep_length, {}


class VaryingLengthEnv(SpaceEnv):
    """Episodes whose length is drawn uniformly in [min_length, max_length] at each reset (seeded)."""

    def __init__(self, min_length: int = 3, max_length: int = 15, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.min_length, self.max_length = min_length, max_length

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        obs, info = super().reset(seed=seed, options=options)
        self.ep_length = int(self.np_random.integers(self.min_length, self.max_length + 1))
        return obs, info


class WrongObsEnv(SpaceEnv):
    """Declares a Box of shape (3,) but returns observations of shape ``obs_shape`` ((4,) by default;
    (1,) and () are the sneaky ones, since numpy would broadcast them into a (3,) buffer)."""

    def __init__(self, *args: Any, obs_shape: tuple[int, ...] = (4,), **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.obs_shape = obs_shape

    def _obs(self) -> np.ndarray:
        return np.full(self.obs_shape, 0.5, dtype=np.float32)


def _dict_space() -> spaces.Dict:
    return spaces.Dict(
        {
            "vec": spaces.Box(-1.0, 1.0, (3,), np.float32),
            "mat": spaces.Box(-1.0, 1.0, (2, 3), np.float32),
            "discrete": spaces.Discrete(4),
        }
    )


def _two_actions(make: Callable[..., gym.Env]) -> Callable[..., gym.Env]:
    """The observation-space envs act in 2 dimensions (their programs are their own anyway)."""

    def factory(**kwargs: Any) -> gym.Env:
        kwargs.setdefault("action_space", spaces.Box(-2.0, 2.0, (2,), np.float32))
        return make(**kwargs)

    return factory


ENV_FACTORIES: dict[str, Callable[..., gym.Env]] = {
    "box": lambda **kw: SpaceEnv(spaces.Box(-1.0, 1.0, (3,), np.float32), **kw),
    "box_2x3": _two_actions(lambda **kw: SpaceEnv(spaces.Box(-1.0, 1.0, (2, 3), np.float32), **kw)),
    "float64": lambda **kw: SpaceEnv(spaces.Box(-1.0, 1.0, (3,), np.float64), **kw),
    "image": _two_actions(lambda **kw: SpaceEnv(spaces.Box(0, 255, (8, 8, 3), np.uint8), **kw)),
    "discrete": _two_actions(lambda **kw: SpaceEnv(spaces.Discrete(5), **kw)),
    "multidiscrete": _two_actions(lambda **kw: SpaceEnv(spaces.MultiDiscrete([3, 4]), **kw)),
    "multibinary": _two_actions(lambda **kw: SpaceEnv(spaces.MultiBinary(4), **kw)),
    "dict": _two_actions(lambda **kw: SpaceEnv(_dict_space(), **kw)),
    "varying": lambda **kw: VaryingLengthEnv(**kw),
    "counter": lambda **kw: CounterEnv(**kw),
    "wrong_obs": lambda **kw: WrongObsEnv(spaces.Box(-1.0, 1.0, (3,), np.float32), **kw),
    "discrete_action": lambda **kw: SpaceEnv(action_space=spaces.Discrete(3), **kw),
    "unbounded_action": lambda **kw: SpaceEnv(action_space=spaces.Box(-np.inf, np.inf, (2,), np.float32), **kw),
}


@pytest.fixture
def make_env() -> Callable[..., gym.Env]:
    """``make_env(name, **kwargs)`` builds one of :data:`ENV_FACTORIES` (a fresh instance per call)."""

    def _make(name: str, **kwargs: Any) -> gym.Env:
        return ENV_FACTORIES[name](**kwargs)

    return _make


@pytest.fixture
def tiny_kwargs() -> dict[str, Any]:
    """Constructor arguments for a SAC model that trains in a fraction of a second (a fresh copy per test)."""
    return {key: (dict(value) if isinstance(value, dict) else value) for key, value in TINY_KWARGS.items()}


@pytest.fixture
def seeded_eval_env() -> Callable[..., gym.Env]:
    """``seeded_eval_env(env_id, seed=0)``: a Monitor-wrapped env whose episodes start from a fixed seed, so a
    performance test's evaluation of a (deterministically trained) model gives the same return every run. Unseeded,
    ten Pendulum episodes of one model spread over about +-50 between runs, enough to fail a threshold by chance."""
    from sbx_fast.common.monitor import Monitor

    def _make(env_id: str, seed: int = 0) -> gym.Env:
        env = Monitor(gym.make(env_id))
        env.reset(seed=seed)
        env.action_space.seed(seed)
        return env

    return _make


# JAX's monitoring event for every XLA compilation request (persistent-cache hits included, so it counts what a
# cold process would compile); ``fun_name`` names the jitted function.
COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


@contextlib.contextmanager
def _count_compiles() -> Iterator[collections.Counter]:
    from sbx_fast.common.buffers import _COMPILER as background_compiler

    # The replay buffer compiles its insert on a background thread when it is made; waiting for that thread's one
    # worker first keeps a compile submitted before the block out of the count.
    background_compiler.submit(lambda: None).result()
    counter: collections.Counter = collections.Counter()

    def listener(event: str, duration: float, **kwargs: Any) -> None:
        if event == COMPILE_EVENT:
            counter[kwargs.get("fun_name", "?")] += 1

    import jax

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield counter
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@pytest.fixture
def count_compiles() -> Callable[[], contextlib.AbstractContextManager[collections.Counter]]:
    """``with count_compiles() as counter:``: a Counter of the XLA compilations requested while the block runs, by
    function name (``counter["jit(train)"]``); ``sum(counter.values()) == 0`` means nothing compiled."""
    return _count_compiles


@pytest.fixture
def assert_matches_alone() -> Callable[[Any, Any, dict], None]:
    """The check that a member of a vmapped run (``train_seeds``, ``train_population``) is its model trained alone:
    state and stored actions close (vmap batches the matrix products, so not bitwise in general), and the member's
    curve is the lone model's episodes, ending at steps 20, 20, 40, 40, 60, 60 (two envs of 20-step episodes)."""

    def check(alone: Any, member: Any, curve: dict) -> None:
        import jax

        def leaves(model: Any) -> list[np.ndarray]:
            return [np.asarray(x) for x in jax.tree_util.tree_leaves(model.state)]

        for a, b in zip(leaves(alone), leaves(member), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(alone.replay_buffer.actions, member.replay_buffer.actions, rtol=1e-4, atol=1e-5)
        assert list(curve["timesteps"]) == [20, 20, 40, 40, 60, 60]
        np.testing.assert_allclose(curve["ep_returns"], [e["r"] for e in alone.ep_info_buffer], rtol=1e-4)

    return check
