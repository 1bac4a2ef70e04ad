"""Replay buffers whose storage lives on the accelerator.

The SB3 interface (``add``, ``sample``, ``size``, ``pos``, ``full``, ``save_replay_buffer``) is kept,
but the arrays are JAX arrays so that the training step samples its minibatches inside the same
compiled call as the gradient updates: no host-side gather, no per-step transfer of a batch, and a
varying number of gradient steps costs no recompilation.

Transitions added on the host are staged in a small numpy chunk and written to the device in one
scatter (``insert_chunk``), either by the training call itself or, when the chunk fills up before
training (warm-up), by a separate compiled insert. Arrays have SB3's layout
(buffer_size // n_envs, n_envs, ...).
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from sbx_fast.common._compat import missing_names
from sbx_fast.common.errors import SbxFastInputError, check
from sbx_fast.common.interrupts import critical_section
from sbx_fast.common.memory import check_buffer_memory, tree_nbytes
from sbx_fast.common.preprocessing import action_dim, batch_observation, obs_storage_spec
from sbx_fast.common.replay_data import (  # the device-side data and functions, importable from here as in SB3
    DrawnBatches,
    NormStats,
    ReplayData,
    Transitions,
    _device_zeros,
    _shape_struct,
    _zeros,
    drawn_transitions,
    insert_chunk,
    normalize_obs,
    normalize_reward,
    sample_transitions,
)

# SB3 has the rollout buffers here too; sbx_fast keeps them (host numpy storage) in their own module
from sbx_fast.common.rollout_buffer import DictRolloutBuffer, RolloutBuffer

__all__ = [
    "DictReplayBuffer",
    "DictRolloutBuffer",
    "DrawnBatches",
    "NStepReplayBuffer",
    "NormStats",
    "ReplayBuffer",
    "ReplayData",
    "RolloutBuffer",
    "Transitions",
    "insert_chunk",
    "norm_stats_from_env",
    "normalize_obs",
    "normalize_reward",
    "sample_transitions",
]

tree_map = jax.tree_util.tree_map


@partial(jax.jit, donate_argnums=(0,))
def _insert_jit(data: ReplayData, chunk: ReplayData, count: jax.Array, pos: jax.Array) -> ReplayData:
    return insert_chunk(data, chunk, count, pos)


# One background thread compiles the chunk insert while the first env steps run: during the warm-up (uniform
# random actions, no training call yet) the first full chunk is written by _insert_jit, and compiling it there
# stalled that env step by 0.2-0.5 s on this CPU. Lowering and compiling ahead of time fills the same caches that
# the first call then hits (about 1 ms instead).
_COMPILER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sbx_fast-precompile")


def _compile_insert(data: ReplayData, chunk: ReplayData) -> None:
    _insert_jit.lower(data, chunk, np.int32(0), np.int32(0)).compile()


def _host_view(field: str) -> property:
    """A replay buffer's property: one field of its storage as numpy arrays, the staged rows written first (None for
    ``next_observations`` when the buffer does not store them)."""

    def view(buffer: ReplayBuffer) -> Any:
        buffer.flush()
        value = getattr(buffer.data, field)
        return None if value is None else tree_map(np.asarray, value)

    return property(view, doc=f"The stored {field} (numpy; pulled from the device).")


class ReplayBuffer:
    """Replay buffer with Stable-Baselines3's interface and device-resident storage.

    :param buffer_size: maximum number of transitions (over all envs, as in SB3).
    :param observation_space: the observation space.
    :param action_space: the action space.
    :param device: accepted for SB3 compatibility; JAX places the arrays on its default device.
    :param n_envs: number of parallel environments.
    :param optimize_memory_usage: store each observation once (next observation = the following row);
        incompatible with ``handle_timeout_termination``, as in SB3.
    :param handle_timeout_termination: treat time-outs (``info["TimeLimit.truncated"]``) as non-terminal,
        bootstrapping from the next observation.
    :param chunk_size: number of vec-env steps staged on the host before they are written to the device.
    """

    n_steps: int = 1
    #: Whether the model passes its env to the constructor (``env=``), as SB3 does for its HerReplayBuffer.
    needs_env: bool = False

    def __init__(
        self,
        buffer_size: int,
        observation_space: gym.Space,
        action_space: gym.Space,
        device: Any = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        chunk_size: int = 1,
    ) -> None:
        check(int(buffer_size) >= 1, f"buffer_size must be >= 1, got {buffer_size}")
        if optimize_memory_usage and handle_timeout_termination:
            raise SbxFastInputError(
                "ReplayBuffer does not support optimize_memory_usage = True and handle_timeout_termination = True "
                "simultaneously: pass replay_buffer_kwargs=dict(handle_timeout_termination=False) "
                "or optimize_memory_usage=False."
            )
        self.buffer_size = max(int(buffer_size) // int(n_envs), 1)
        if optimize_memory_usage:
            check(self.buffer_size >= 2, "optimize_memory_usage needs buffer_size // n_envs >= 2")
        self.observation_space = observation_space
        self.action_space = action_space
        self.device = device
        self.n_envs = int(n_envs)
        self.optimize_memory_usage = bool(optimize_memory_usage)
        self.handle_timeout_termination = bool(handle_timeout_termination)
        self.obs_spec = obs_storage_spec(observation_space)
        self.action_dim = action_dim(action_space)
        self.pos = 0
        self.full = False
        self.chunk_size = int(chunk_size)
        # Refuse (or warn) before allocating a storage the device or the host cannot hold (sbx_fast.common.memory).
        check_buffer_memory(tree_nbytes(self._empty(self.buffer_size, with_next=not self.optimize_memory_usage, layout=True)))
        self.data = self._empty(self.buffer_size, with_next=not self.optimize_memory_usage)
        self._new_chunk()
        self._precompile_insert()

    # -- storage -------------------------------------------------------------------------------
    def _empty(self, rows: int, with_next: bool, device: bool = True, layout: bool = False) -> ReplayData:
        """Zeroed storage: on the device (allocated there, see :func:`_device_zeros`), in host numpy arrays
        (``device=False``), or only its layout (``layout=True``: ``ShapeDtypeStruct`` leaves, nothing allocated)."""
        lead = (rows, self.n_envs)
        make = _shape_struct if (device or layout) else np.zeros
        data = ReplayData(
            observations=_zeros(self.obs_spec, lead, make),
            next_observations=_zeros(self.obs_spec, lead, make) if with_next else None,
            actions=make((*lead, self.action_dim), np.float32),
            rewards=make(lead, np.float32),
            dones=make(lead, np.float32),
            timeouts=make(lead, np.float32),
        )
        if layout or not device:
            return data
        return _device_zeros(data)

    def _new_chunk(self) -> None:
        self._chunk = self._empty(self.chunk_size, with_next=True, device=False)
        self._chunk_count = 0
        self._chunk_pos = self.pos  # ring position of the chunk's first row

    def set_chunk_size(self, chunk_size: int) -> None:
        """Choose how many vec-env steps are staged before a device write (the driver sets it to the
        rollout length, so that one training call writes exactly one chunk).

        :param chunk_size: rows per chunk.
        """
        self.flush()
        self.chunk_size = max(int(chunk_size), 1)
        self._new_chunk()
        self._precompile_insert()

    def _precompile_insert(self) -> None:
        """Start compiling the chunk insert for these shapes on a background thread (see ``_COMPILER``)."""
        self._insert_ready: Future | None = _COMPILER.submit(_compile_insert, self.data, self._chunk)

    def take_chunk(self) -> tuple[ReplayData, int, int]:
        """Hand the staged rows to a compiled call that inserts them itself, and start a new chunk.

        :return: (the chunk, its number of valid rows, the ring position of its first row).
        """
        chunk, count, pos = self._chunk, self._chunk_count, self._chunk_pos
        self._new_chunk()
        return chunk, count, pos

    def flush(self) -> None:
        """Write the staged rows to the device storage now."""
        if self._chunk_count > 0:
            ready, self._insert_ready = getattr(self, "_insert_ready", None), None
            if ready is not None:
                ready.exception()  # waits for the background compile; had it failed, the call below compiles here
            with critical_section():  # the storage is donated: keep the new one even on Ctrl-C
                chunk, count, pos = self.take_chunk()
                self.data = _insert_jit(self.data, chunk, np.int32(count), np.int32(pos))

    # -- SB3 interface ------------------------------------------------------------------------
    def size(self) -> int:
        """:return: the number of stored transitions per env."""
        return self.buffer_size if self.full else self.pos

    def reset(self) -> None:
        """Forget every stored transition."""
        self.pos, self.full = 0, False
        self.data = self._empty(self.buffer_size, with_next=not self.optimize_memory_usage)
        self._new_chunk()

    def extend(self, *args: Any, **kwargs: Any) -> None:
        """Add a batch of transitions, one ``add`` per entry along the first axis (SB3's ``extend``)."""
        for data in zip(*args, strict=True):
            self.add(*data)

    def add(
        self, obs: Any, next_obs: Any, action: np.ndarray, reward: np.ndarray, done: np.ndarray, infos: list[dict]
    ) -> None:
        """Store one vec-env step (one transition per env).

        :param obs: observations, shape (n_envs, ...) (a dict of such arrays for Dict spaces).
        :param next_obs: next observations (the terminal observation where an episode ended).
        :param action: actions, shape (n_envs, action_dim): Box actions in the policy's [-1, 1] space, Discrete ones
            as the env takes them (shape (n_envs,) or (n_envs, 1); stored as float32, exact for indices below 2**24).
        :param reward: rewards, shape (n_envs,).
        :param done: episode ends (terminated or truncated), shape (n_envs,).
        :param infos: the VecEnv's infos; ``TimeLimit.truncated`` marks time-outs.
        """
        if self._chunk_count == self.chunk_size:
            # Written lazily, so that a training call right after the last add takes the full chunk itself.
            self.flush()
        row = self._chunk_count
        for store, value in ((self._chunk.observations, obs), (self._chunk.next_observations, next_obs)):
            batched, _ = batch_observation(value, self.observation_space)
            if isinstance(store, dict):
                for key in store:
                    store[key][row] = batched[key].reshape(store[key].shape[1:])
            else:
                store[row] = batched.reshape(store.shape[1:])
        self._chunk.actions[row] = np.asarray(action, np.float32).reshape(self.n_envs, self.action_dim)
        self._chunk.rewards[row] = np.asarray(reward, np.float32).reshape(self.n_envs)
        self._chunk.dones[row] = np.asarray(done, np.float32).reshape(self.n_envs)
        if self.handle_timeout_termination:
            self._chunk.timeouts[row] = [info.get("TimeLimit.truncated", False) for info in infos]
        self._chunk_count += 1
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full, self.pos = True, 0

    def sample(self, batch_size: int, env: Any = None, key: jax.Array | None = None) -> Transitions:
        """Sample a minibatch (outside training; the training call samples on the device by itself).

        :param batch_size: number of transitions.
        :param env: a VecNormalize whose statistics normalize the samples, or None.
        :param key: PRNG key (drawn from NumPy's global generator if None).
        :return: the minibatch, as device arrays.
        """
        self.flush()
        check(self.size() > 0, "Cannot sample from an empty replay buffer")
        stats = norm_stats_from_env(env)
        drawn = self.draw_batches(1, int(batch_size))
        if drawn is not None:
            return drawn_transitions(self.data, drawn, 0, getattr(self, "gamma", 0.99), stats=stats)
        if key is None:
            key = jax.random.PRNGKey(np.random.randint(2**31 - 1))
        return sample_transitions(
            self.data,
            key,
            int(batch_size),
            jnp.int32(self.pos),
            jnp.bool_(self.full),
            getattr(self, "gamma", 0.99),
            self.n_steps,
            stats,
        )

    def draw_batches(self, n_batches: int, batch_size: int) -> DrawnBatches | None:
        """Minibatches drawn on the host for the next training call, or None: this buffer's are drawn on the device,
        inside the compiled call (:func:`sample_transitions`). A buffer that relabels with the env's own Python
        ``compute_reward`` (Hindsight Experience Replay) draws them here.

        :param n_batches: number of gradient steps of the call.
        :param batch_size: minibatch size.
        :return: None.
        """
        return None

    # -- files and copies ----------------------------------------------------------------------
    def storable_attributes(self) -> dict[str, Any]:
        """The attributes a replay-buffer file stores as data (the storage arrays go apart; see
        :mod:`sbx_fast.common.buffer_file`).

        :return: name -> value.
        """
        return dict(self.__dict__)

    def _after_restore(self) -> None:
        """Rebuild what a file or a copy does not hold (called once the attributes and the storage are back)."""

    def on_load(self, env: Any, truncate_last_traj: bool = True) -> None:
        """Called by ``model.load_replay_buffer`` once this buffer is loaded into a model.

        :param env: the model's env.
        :param truncate_last_traj: SB3's argument (only buffers that track episodes use it).
        """

    # -- numpy views (pull from the device; for inspection and saving) ------------------------
    observations = _host_view("observations")
    next_observations = _host_view("next_observations")
    actions = _host_view("actions")
    rewards = _host_view("rewards")
    dones = _host_view("dones")
    timeouts = _host_view("timeouts")

    def __getstate__(self) -> dict:
        self.flush()
        state = self.__dict__.copy()
        state["data"] = tree_map(np.asarray, self.data)
        state.pop("_chunk", None)
        state.pop("_insert_ready", None)  # a Future (a lock inside); a loaded buffer's insert compiles on first use
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.data = jax.device_put(self.data)
        self._new_chunk()
        self._after_restore()


class DictReplayBuffer(ReplayBuffer):
    """Replay buffer for Dict observation spaces (``MultiInputPolicy``); same arguments as :class:`ReplayBuffer`."""

    def __init__(self, buffer_size: int, observation_space: spaces.Dict, action_space: gym.Space, *args, **kwargs) -> None:
        check(
            isinstance(observation_space, spaces.Dict),
            f"DictReplayBuffer needs a Dict observation space, got {observation_space}",
        )
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)


class NStepReplayBuffer(ReplayBuffer):
    """Replay buffer whose samples carry n-step returns (SB3's ``n_steps`` argument of off-policy algorithms).

    :param n_steps: number of steps summed into each return.
    :param gamma: discount factor of the sum and of the bootstrap.
    """

    def __init__(self, *args, n_steps: int = 3, gamma: float = 0.99, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        check(int(n_steps) >= 1, f"n_steps must be >= 1, got {n_steps}")
        self.n_steps = int(n_steps)
        self.gamma = float(gamma)


def norm_stats_from_env(env: Any) -> NormStats | None:
    """The current VecNormalize statistics of ``env`` as device inputs, or None if it normalizes nothing.

    :param env: a VecNormalize (ours or SB3's), or None.
    :return: the statistics.
    """
    if env is None:
        return None
    norm_obs, norm_reward = getattr(env, "norm_obs", False), getattr(env, "norm_reward", False)
    if not (norm_obs or norm_reward):
        return None
    obs_mean = obs_var = None
    if norm_obs:
        rms = env.obs_rms
        if isinstance(rms, dict):
            keys = getattr(env, "norm_obs_keys", None) or list(rms)
            obs_mean = {k: np.asarray(rms[k].mean, np.float32) for k in keys}
            obs_var = {k: np.asarray(rms[k].var, np.float32) for k in keys}
        else:
            obs_mean, obs_var = np.asarray(rms.mean, np.float32), np.asarray(rms.var, np.float32)
    reward_var = np.asarray(env.ret_rms.var, np.float32).reshape(()) if norm_reward else None
    return NormStats(
        obs_mean=obs_mean,
        obs_var=obs_var,
        clip_obs=np.float32(env.clip_obs),
        reward_var=reward_var,
        clip_reward=np.float32(env.clip_reward),
        epsilon=np.float32(env.epsilon),
    )


__getattr__ = missing_names(
    __name__,
    {
        "BaseBuffer": (
            "sbx_fast's ReplayBuffer (device arrays, sampled inside the compiled training step) and RolloutBuffer "
            "(host arrays of one rollout) share no base class; subclass the one you need"
        ),
    },
)
