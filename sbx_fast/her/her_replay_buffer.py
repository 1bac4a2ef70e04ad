"""SB3's ``her.her_replay_buffer``: Hindsight Experience Replay's buffer, with SB3's contract.

The transitions live on the device like every sbx_fast buffer. The episode index (where each stored episode starts
and how long it is) and a copy of the achieved goals stay on the host, where the minibatches of a training call are
drawn as SB3 draws them and the env's own ``compute_reward`` (a Python method) rewards the relabelled rows, once
per training call for all its gradient steps. The compiled call then gathers the drawn rows from the device storage
and substitutes the new goals and rewards (:func:`sbx_fast.common.replay_data.drawn_transitions`).
"""

from __future__ import annotations

import copy
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbx_fast.common.buffers import DictReplayBuffer, DrawnBatches
from sbx_fast.common.errors import SbxFastInputError, check
from sbx_fast.her.goal_sampling import NO_EPISODE_MESSAGE, draw_rows, goal_rows, n_relabelled
from sbx_fast.her.goal_selection_strategy import KEY_TO_GOAL_STRATEGY, GoalSelectionStrategy

__all__ = ["HerReplayBuffer"]

_GOAL_KEYS = ("achieved_goal", "desired_goal")


class HerReplayBuffer(DictReplayBuffer):
    """Hindsight Experience Replay (HER) buffer (paper: https://arxiv.org/abs/1707.01495), as SB3's.

    Used as in SB3::

        SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"))

    A minibatch holds ``int(batch_size * (1 - 1 / (n_sampled_goal + 1)))`` virtual transitions: stored transitions
    whose ``desired_goal`` is replaced by a goal achieved in the same episode, rewarded by
    ``env.compute_reward(next achieved goal, new goal, infos)`` (the first env's method, called on the whole batch:
    it must be vectorized). The rest are the stored transitions as they are. Only transitions of finished episodes
    are drawn (an episode ends at a termination or a time-out; goals never come from another episode). The
    ``future`` strategy is inclusive: the transition's own achieved goal can be drawn, as in SB3.

    :param buffer_size: maximum number of transitions (over all envs).
    :param observation_space: a Dict space with ``observation``, ``achieved_goal`` and ``desired_goal`` (a goal env).
    :param action_space: the action space.
    :param env: the training VecEnv, whose ``compute_reward`` rewards the relabelled transitions (the model passes
        its own; a buffer loaded from a file gets it from ``model.load_replay_buffer`` or :meth:`set_env`).
    :param device: accepted for SB3 compatibility.
    :param n_envs: number of parallel environments.
    :param optimize_memory_usage: not supported (as SB3's Dict buffers); must be False.
    :param handle_timeout_termination: bootstrap from the next observation at time-outs (``TimeLimit.truncated``).
    :param n_sampled_goal: virtual transitions per real transition (0: no relabelling; still only finished
        episodes are drawn).
    :param goal_selection_strategy: "future", "final" or "episode" (or a :class:`GoalSelectionStrategy`).
    :param copy_info_dict: keep each transition's info dict and pass copies to ``compute_reward`` (slower);
        otherwise ``compute_reward`` gets empty dicts.
    :param chunk_size: vec-env steps staged on the host before a device write (set by the model).
    """

    needs_env = True

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: gym.Space,
        env: Any = None,
        device: Any = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_sampled_goal: int = 4,
        goal_selection_strategy: GoalSelectionStrategy | str = "future",
        copy_info_dict: bool = False,
        chunk_size: int = 1,
    ) -> None:
        _check_goal_space(observation_space)
        if optimize_memory_usage:
            raise SbxFastInputError(
                "HerReplayBuffer does not support optimize_memory_usage=True (as SB3's Dict replay buffers): "
                "pass optimize_memory_usage=False"
            )
        check(
            isinstance(n_sampled_goal, (int, np.integer)) and not isinstance(n_sampled_goal, bool) and n_sampled_goal >= 0,
            f"n_sampled_goal must be an int >= 0, got {n_sampled_goal!r}",
        )
        self.goal_selection_strategy = _strategy(goal_selection_strategy)
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
            chunk_size=chunk_size,
        )
        self.env = env
        self.copy_info_dict = bool(copy_info_dict)
        self.n_sampled_goal = int(n_sampled_goal)
        self.her_ratio = 1 - (1.0 / (self.n_sampled_goal + 1))
        # SB3's episode index: start row and length of each row's episode (0: unfinished or being overwritten).
        self.ep_start = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        self.ep_length = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        self._current_ep_start = np.zeros(self.n_envs, dtype=np.int64)
        self._after_restore()

    # -- the env -------------------------------------------------------------------------------
    def set_env(self, env: Any) -> None:
        """Give the buffer its env (after loading it from a file or a copy), as SB3's ``set_env``.

        :param env: the VecEnv whose ``compute_reward`` rewards relabelled transitions.
        """
        if self.env is not None:
            raise ValueError("Trying to set env of already initialized environment.")
        self.env = env

    def on_load(self, env: Any, truncate_last_traj: bool = True) -> None:
        """``model.load_replay_buffer``'s step for HER, as SB3's: the model's env, then the last episodes cut.

        :param env: the model's env.
        :param truncate_last_traj: treat the episodes still running in the file as finished (done and, with
            ``handle_timeout_termination``, a time-out, so that they bootstrap); False continues them.
        """
        check(env is not None, "You must pass an environment at load time when using `HerReplayBuffer`")
        self.env = None
        self.set_env(env)
        if truncate_last_traj:
            self.truncate_last_trajectory()

    # -- storing -------------------------------------------------------------------------------
    def add(
        self, obs: Any, next_obs: Any, action: np.ndarray, reward: np.ndarray, done: np.ndarray, infos: list[dict]
    ) -> None:
        """Store one vec-env step and keep the episode index (arguments as :meth:`ReplayBuffer.add`)."""
        pos = self.pos
        # An episode whose first row is overwritten is dropped whole: its rows can no longer be drawn.
        for env_idx in range(self.n_envs):
            length = self.ep_length[pos, env_idx]
            if length > 0:
                end = self.ep_start[pos, env_idx] + length
                self.ep_length[np.arange(pos, end) % self.buffer_size, env_idx] = 0
                self._valid = None
        self.ep_start[pos] = self._current_ep_start
        if self.copy_info_dict:
            self.infos[pos] = list(infos)
        super().add(obs, next_obs, action, reward, done, infos)
        self._next_achieved[pos] = self._chunk.next_observations["achieved_goal"][self._chunk_count - 1]
        for env_idx in np.flatnonzero(np.asarray(done).reshape(-1)):
            self._end_episode(int(env_idx))

    def _end_episode(self, env_idx: int) -> None:
        """Record the length of the episode of env ``env_idx`` that ended at the row before ``pos``."""
        start, end = self._current_ep_start[env_idx], self.pos
        if end < start:  # the ring wrapped during the episode
            end += self.buffer_size
        self.ep_length[np.arange(start, end) % self.buffer_size, env_idx] = end - start
        self._current_ep_start[env_idx] = self.pos
        self._valid = None

    def reset(self) -> None:
        """Forget every stored transition and episode."""
        super().reset()
        self.ep_start[:] = 0
        self.ep_length[:] = 0
        self._current_ep_start[:] = 0
        self._after_restore()

    def truncate_last_trajectory(self) -> None:
        """Treat the episodes still running as finished at the last stored row (SB3's method, used when a buffer
        is loaded): done there, and a time-out with ``handle_timeout_termination`` (it bootstraps)."""
        running = np.flatnonzero(self._current_ep_start != self.pos)
        if len(running) == 0:
            return
        warnings.warn(
            "The last trajectory in the replay buffer will be truncated.\n"
            "If you are in the same episode as when the replay buffer was saved,\n"
            "you should use `truncate_last_trajectory=False` to avoid that issue.",
            stacklevel=2,
        )
        self.flush()
        last = (self.pos - 1) % self.buffer_size
        dones, timeouts = self.data.dones.at[last, running].set(1.0), self.data.timeouts
        if self.handle_timeout_termination:
            timeouts = timeouts.at[last, running].set(1.0)  # not an actual time-out, but it allows bootstrapping
        self.data = self.data.replace(dones=dones, timeouts=timeouts)
        for env_idx in running:
            self._end_episode(int(env_idx))

    # -- drawing -------------------------------------------------------------------------------
    def draw_batches(self, n_batches: int, batch_size: int) -> DrawnBatches:
        """Draw the minibatches of ``n_batches`` gradient steps as SB3's ``sample`` draws each, and reward the
        relabelled rows with one ``compute_reward`` call for all of them.

        :param n_batches: number of minibatches (gradient steps); the result is padded to a power of two of them,
            so that the compiled call sees few shapes.
        :param batch_size: minibatch size.
        :return: the drawn minibatches.
        """
        check(
            self.env is not None,
            "You must initialize HerReplayBuffer with a VecEnv so it can compute rewards for virtual transitions "
            "(pass env=..., or call buffer.set_env(env) after loading it)",
        )
        if self._valid is None:
            self._valid = np.flatnonzero(self.ep_length > 0)
        if len(self._valid) == 0:
            raise RuntimeError(NO_EPISODE_MESSAGE)
        n_virtual = n_relabelled(self.n_sampled_goal, batch_size)
        padded = 1 << max(int(n_batches) - 1, 0).bit_length()
        indices = np.zeros((padded, batch_size), np.int32)
        envs = np.zeros((padded, batch_size), np.int32)
        goal_at = []
        for step in range(int(n_batches)):
            rows, columns = draw_rows(self._valid, self.ep_length.shape, batch_size)
            virtual_rows, virtual_envs = rows[:n_virtual], columns[:n_virtual]
            starts, lengths = self.ep_start[virtual_rows, virtual_envs], self.ep_length[virtual_rows, virtual_envs]
            goal_at.append(
                (
                    virtual_rows,
                    virtual_envs,
                    goal_rows(self.goal_selection_strategy, virtual_rows, starts, lengths, self.buffer_size),
                )
            )
            # SB3's order in the minibatch: the real transitions, then the virtual ones.
            indices[step] = np.concatenate((rows[n_virtual:], virtual_rows))
            envs[step] = np.concatenate((columns[n_virtual:], virtual_envs))
        goal_shape = self._next_achieved.shape[2:]
        goals = np.zeros((padded, n_virtual, *goal_shape), self._next_achieved.dtype)
        rewards = np.zeros((padded, n_virtual), np.float32)
        if n_virtual > 0 and n_batches > 0:
            rows = np.concatenate([g[0] for g in goal_at])
            columns = np.concatenate([g[1] for g in goal_at])
            new_goals = self._next_achieved[np.concatenate([g[2] for g in goal_at]), columns]
            goals[: int(n_batches)] = new_goals.reshape(int(n_batches), n_virtual, *goal_shape)
            rewards[: int(n_batches)] = self._relabelled_rewards(rows, columns, new_goals).reshape(int(n_batches), n_virtual)
        return DrawnBatches(indices=indices, envs=envs, goals=goals, rewards=rewards)

    def _relabelled_rewards(self, rows: np.ndarray, columns: np.ndarray, new_goals: np.ndarray) -> np.ndarray:
        """``compute_reward(next achieved goal, new goal, infos)`` of the first env, on the whole batch."""
        if self.copy_info_dict:
            stored = [
                self.infos[row][column] if self.infos[row] is not None else {}
                for row, column in zip(rows, columns, strict=True)
            ]
            infos = copy.deepcopy(stored)  # compute_reward may change them
        else:
            infos = [{} for _ in range(len(rows))]
        # r_t = reward(s_{t+1}, g): the achieved goal of the next observation against the new desired goal.
        achieved = self._next_achieved[rows, columns]
        space = self.observation_space["achieved_goal"]
        dtype = space.dtype if isinstance(space, (spaces.Box, spaces.MultiBinary)) else achieved.dtype
        args = (achieved.astype(dtype, copy=False), new_goals.astype(dtype, copy=False), infos)
        if hasattr(self.env, "env_method"):
            rewards = self.env.env_method("compute_reward", *args, indices=[0])[0]
        else:  # a gymnasium env given directly
            rewards = self.env.unwrapped.compute_reward(*args)
        rewards = np.asarray(rewards, dtype=np.float32)
        if rewards.size != len(rows):
            raise SbxFastInputError(
                f"env.compute_reward must be vectorized (HER calls it on a batch): given {len(rows)} achieved goals "
                f"of shape {achieved.shape}, it returned shape {rewards.shape}; return one reward per goal"
            )
        return rewards.reshape(-1)

    # -- files and copies ----------------------------------------------------------------------
    def storable_attributes(self) -> dict[str, Any]:
        """As :meth:`ReplayBuffer.storable_attributes`, without the env (never stored, as in SB3) and what
        :meth:`_after_restore` rebuilds; the strategy by its name, the infos (``copy_info_dict``) as lists."""
        attributes = {k: v for k, v in self.__dict__.items() if k not in ("env", "_next_achieved", "_valid", "infos")}
        attributes["goal_selection_strategy"] = self.goal_selection_strategy.name.lower()
        if self.copy_info_dict:
            attributes["infos"] = [row if row is not None else [{}] * self.n_envs for row in self.infos]
        return attributes

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        for key in ("env", "_next_achieved", "_valid"):  # the env, as in SB3; the rest is rebuilt
            state.pop(key, None)
        return state

    def _after_restore(self) -> None:
        """The env unset (``set_env``), the strategy as an enum, the host copy of the achieved goals rebuilt from
        the storage, the infos as an array of rows."""
        self.__dict__.setdefault("env", None)
        self.goal_selection_strategy = _strategy(self.goal_selection_strategy)
        spec = self.obs_spec["achieved_goal"]
        if getattr(self, "data", None) is not None and self.pos + int(self.full) > 0:
            self.flush()
            self._next_achieved = np.array(self.data.next_observations["achieved_goal"])
        else:
            self._next_achieved = np.zeros((self.buffer_size, self.n_envs, *spec[0]), spec[1])
        infos = self.__dict__.get("infos")
        if not self.__dict__.get("copy_info_dict", False):
            self.infos = None
        elif infos is None or len(infos) != self.buffer_size:
            self.infos = [None] * self.buffer_size
        else:
            self.infos = list(infos)
        self._valid: np.ndarray | None = None  # flat indices of the drawable rows, recomputed when episodes change


def _strategy(value: GoalSelectionStrategy | str) -> GoalSelectionStrategy:
    if isinstance(value, GoalSelectionStrategy):
        return value
    if isinstance(value, str) and value.lower() in KEY_TO_GOAL_STRATEGY:
        return KEY_TO_GOAL_STRATEGY[value.lower()]
    raise SbxFastInputError(
        f"Invalid goal selection strategy {value!r}, please use one of {list(KEY_TO_GOAL_STRATEGY)} "
        "(or a GoalSelectionStrategy)"
    )


def _check_goal_space(space: gym.Space) -> None:
    if not isinstance(space, spaces.Dict) or any(key not in space.spaces for key in _GOAL_KEYS):
        keys = list(space.spaces) if isinstance(space, spaces.Dict) else None
        raise SbxFastInputError(
            "HerReplayBuffer needs a goal env: a Dict observation space with 'observation', 'achieved_goal' and "
            f"'desired_goal' entries, got {space if keys is None else f'a Dict with keys {keys}'}"
        )
    achieved, desired = space["achieved_goal"], space["desired_goal"]
    if achieved.shape != desired.shape:
        raise SbxFastInputError(
            f"HerReplayBuffer: 'achieved_goal' {achieved} and 'desired_goal' {desired} must have the same shape"
        )
