"""Host driver for replay-buffer algorithms (the SAC family).

Environments step on the host (gymnasium / VecEnv); each training phase is ONE compiled call that
writes the freshly collected transitions into the device replay buffer, then runs all
``gradient_steps`` updates in a ``lax.fori_loop``, sampling each minibatch on the device. The number
of steps and the learning rate are traced inputs, so neither ``gradient_steps=-1`` nor a schedule
ever recompiles. Training metrics stay on the device until the logger dumps them.
"""

from __future__ import annotations

import copy
import io
import pathlib
from functools import partial
from typing import Any, ClassVar, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from sbx_fast.common.base_class import BaseAlgorithm
from sbx_fast.common.bound_networks import BoundNetwork, Policy
from sbx_fast.common.buffer_file import load_buffer, save_buffer
from sbx_fast.common.buffers import (
    DictReplayBuffer,
    NStepReplayBuffer,
    ReplayBuffer,
)
from sbx_fast.common.compiled_init import compiled_init
from sbx_fast.common.errors import SbxFastInputError, check, is_int
from sbx_fast.common.finite import check_host_values
from sbx_fast.common.flat_state import StateHolder
from sbx_fast.common.noise import ActionNoise, VectorizedActionNoise
from sbx_fast.common.preprocessing import action_dim, obs_storage_spec
from sbx_fast.common.signature import extends, keep_arguments
from sbx_fast.common.type_aliases import RolloutReturn, TrainFreq, TrainFrequencyUnit
from sbx_fast.common.utils import convert_train_freq, should_collect_more_steps
from sbx_fast.drivers import select_driver


class OffPolicyAlgorithm(BaseAlgorithm):
    """Base of the replay-buffer algorithms (the SAC family, DQN): replay buffer, rollout collection, training
    phases, logging. Box actions are stored in the policy's [-1, 1] space; Discrete ones as they are (SB3's rule).

    Arguments are those of :class:`sbx_fast.SAC` (see there), with SB3's meaning and defaults.
    """

    default_log_interval: ClassVar[int] = 4  # of learn(), as in SB3
    driver_family: ClassVar[str] = "off_policy"
    # Arguments the algorithms set themselves and do not offer (hidden from their signatures, see common/signature.py).
    internal_arguments: ClassVar[tuple[str, ...]] = ("support_multi_env", "monitor_wrapper", "supported_action_spaces")

    @property
    def state(self) -> Any:
        """The algorithm state (parameters, optimizer states, running statistics, counters, PRNG key) as a pytree.
        Between training calls the driver holds it as flat buffers (:mod:`sbx_fast.common.flat_state`); reading
        this property then builds the pytree once."""
        return self._state.tree

    @state.setter
    def state(self, value: Any) -> None:
        self._state = StateHolder(value)
        self._state_updates: int | None = None  # the state's update counter, read from it when next needed

    @extends(BaseAlgorithm.__init__)
    def __init__(
        self,
        *,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = (1, "step"),
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        support_multi_env: bool = True,
        use_sde_at_warmup: bool = False,
        supported_action_spaces: tuple[type[spaces.Space], ...] = (spaces.Box,),
        **kwargs: Any,
    ) -> None:
        arguments = dict(locals())
        super().__init__(support_multi_env=support_multi_env, supported_action_spaces=supported_action_spaces, **kwargs)
        keep_arguments(self, arguments, "support_multi_env", "supported_action_spaces", "replay_buffer_kwargs", "train_freq")
        self.replay_buffer_kwargs = dict(replay_buffer_kwargs or {})
        self.train_freq = convert_train_freq(train_freq)
        self.replay_buffer: ReplayBuffer | None = None
        self._prefetched_action: tuple[Any, jax.Array] | None = None
        # gSDE's exploration matrices (n_envs, latent_dim, action_dim), drawn from state.key at resample points:
        # _sde_resample marks them stale (drawn before their next use, in the same compiled call as the action);
        # _sde_noise_fresh says that the last training call drew them for the coming rollout's start.
        self._sde_noise: jax.Array | None = None
        self._sde_resample = True
        self._sde_noise_fresh = False
        self._check_hyperparameters()
        self._check_n_envs(self.n_envs)

    def _check_hyperparameters(self) -> None:
        check(is_int(self.buffer_size) and self.buffer_size >= 1, f"buffer_size must be an int >= 1, got {self.buffer_size!r}")
        check(is_int(self.batch_size) and self.batch_size >= 1, f"batch_size must be an int >= 1, got {self.batch_size!r}")
        check(
            is_int(self.learning_starts) and self.learning_starts >= 0,
            f"learning_starts must be an int >= 0, got {self.learning_starts!r}",
        )
        check(0.0 <= float(self.tau) <= 1.0, f"tau must be in [0, 1], got {self.tau!r}")
        check(0.0 <= float(self.gamma) <= 1.0, f"gamma must be in [0, 1], got {self.gamma!r}")
        check(
            is_int(self.gradient_steps) and self.gradient_steps >= -1,
            f"gradient_steps must be an int >= 0, or -1 for as many as env steps collected; got {self.gradient_steps!r}",
        )
        check(is_int(self.n_steps) and self.n_steps >= 1, f"n_steps must be an int >= 1, got {self.n_steps!r}")
        if self.action_noise is not None and not isinstance(self.action_noise, ActionNoise):
            raise SbxFastInputError(f"action_noise must be an ActionNoise (e.g. NormalActionNoise), got {self.action_noise!r}")
        self._setup_lr_schedule()

    def _check_n_envs(self, n_envs: int) -> None:
        if n_envs > 1 and self.train_freq.unit == TrainFrequencyUnit.EPISODE:
            raise SbxFastInputError(
                "You must use only one env when doing episodic training: train_freq=(n, 'episode') needs n_envs=1, "
                "use train_freq=(n, 'step') with several envs"
            )

    # -- hooks for the algorithms --------------------------------------------------------------
    def _parse_policy_kwargs(self) -> Any:
        raise NotImplementedError

    def _build_functions(self, spec: Any) -> Any:
        raise NotImplementedError

    def _actor_params(self) -> Any:
        raise NotImplementedError

    def _critic_params(self) -> Any:
        return self.state.critic.params

    # -- model setup ---------------------------------------------------------------------------
    def _make_replay_buffer(self) -> ReplayBuffer:
        buffer_class = self.replay_buffer_class
        kwargs = dict(self.replay_buffer_kwargs)
        if buffer_class is None:
            if self.n_steps > 1:
                buffer_class = NStepReplayBuffer
            elif isinstance(self.observation_space, spaces.Dict):
                buffer_class = DictReplayBuffer
            else:
                buffer_class = ReplayBuffer
        if not (isinstance(buffer_class, type) and issubclass(buffer_class, ReplayBuffer)):
            raise SbxFastInputError(
                f"replay_buffer_class must be sbx_fast.common.buffers.ReplayBuffer or a subclass, got {buffer_class!r} "
                "(the buffers of stable_baselines3 hold torch tensors and cannot feed compiled updates)"
            )
        if issubclass(buffer_class, NStepReplayBuffer):
            kwargs.setdefault("n_steps", self.n_steps)
            kwargs.setdefault("gamma", self.gamma)
        kwargs.setdefault("chunk_size", self._chunk_rows())
        if buffer_class.needs_env:  # HerReplayBuffer rewards relabelled goals with env.compute_reward (not saved)
            kwargs["env"] = self.env
        return buffer_class(
            self.buffer_size,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_envs=self.n_envs,
            optimize_memory_usage=self.optimize_memory_usage,
            **kwargs,
        )

    def _chunk_rows(self) -> int:
        """Vec-env steps staged on the host per device write: at least one rollout (so a training call writes
        its rollout itself), and up to 64 small rows, so that warm-up does not pay a device write per step."""
        leaves = jax.tree_util.tree_leaves(obs_storage_spec(self.observation_space), is_leaf=lambda x: isinstance(x, tuple))
        row_bytes = self.n_envs * (2 * sum(int(np.prod(shape)) * np.dtype(dtype).itemsize for shape, dtype in leaves) + 64)
        rows = int(np.clip((256 * 1024) // max(row_bytes, 1), 1, 64))
        if self.train_freq.unit == TrainFrequencyUnit.STEP:
            rows = max(rows, self.train_freq.frequency)
        return rows

    def _setup_model(self) -> None:
        check(  # SB3 fails with an AttributeError here
            self.observation_space is not None and self.action_space is not None,
            f"{type(self).__name__} needs an environment to build its networks: pass env= (a gymnasium.Env, an env "
            "id or a VecEnv); env=None is only for load()",
        )
        self.train_freq = convert_train_freq(self.train_freq)  # SB3 converts here too: load(..., train_freq=4) gives an int
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        spec = self._parse_policy_kwargs()
        self._fns = self._build_functions(spec)
        # The buffer first: it compiles its chunk insert on a background thread, alongside the init below.
        self.replay_buffer = self._make_replay_buffer()
        # The networks' action width: the action dimension (Box), the number of actions (Discrete).
        discrete = isinstance(self.action_space, spaces.Discrete)
        n_actions = int(self.action_space.n) if discrete else action_dim(self.action_space)
        self.state = compiled_init(
            self._fns.init, self._key_from_seed(), self._sample_observation(), n_actions, static_argnums=(2,)
        )
        self.policy = Policy(self)
        self._create_aliases()
        self._compile()
        self._reset_sde_noise()

    def _create_aliases(self) -> None:
        """The networks bound to the current parameters, under SB3's names (``model.actor``, ``model.critic``, and
        on ``model.policy``); an algorithm with other networks (DQN's ``q_net``) names its own."""
        self.actor = BoundNetwork(self._fns.actor, self._actor_params)
        self.critic = BoundNetwork(self._fns.critic, self._critic_params)
        self.policy.actor, self.policy.critic = self.actor, self.critic

    def _reset_sde_noise(self) -> None:
        """Placeholder gSDE matrices for ``n_envs`` envs, stale: the first stochastic action draws real ones."""
        self._sde_noise, self._sde_resample, self._sde_noise_fresh = None, True, False
        if self.use_sde:
            sample = partial(self._fns.sample_exploration_noise, n_envs=self.n_envs)
            shape = jax.eval_shape(sample, self._actor_params(), self.state.key)
            self._sde_noise = jnp.zeros(shape.shape, shape.dtype)

    def _compile(self) -> None:
        """Choose the driver for this env and compile its calls (again after ``set_env`` to another kind of env)."""
        self._driver = select_driver(self)

    # -- acting --------------------------------------------------------------------------------
    def _predict_scaled(self, obs: Any, deterministic: bool) -> np.ndarray:
        return self._driver.predict_scaled(self, obs, deterministic)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Actions to take now (env bounds) and to store, as SB3 does: Box actions are stored in the policy's
        [-1, 1] space (with the noise added, then clipped), Discrete actions as they are.

        :param learning_starts: warm-up length (uniform random actions before it).
        :param action_noise: noise added in [-1, 1] space, then clipped (Box only).
        :param n_envs: number of envs.
        :return: (actions for env.step, actions for the buffer).
        """
        prefetched, self._prefetched_action = self._prefetched_action, None
        if self.num_timesteps < learning_starts and not (self.use_sde and self.use_sde_at_warmup):
            unscaled_action = np.array([self.action_space.sample() for _ in range(n_envs)])
        else:
            fresh = prefetched[1] if prefetched is not None and prefetched[0] is self._last_obs else None
            unscaled_action = self._exploration_action(fresh, n_envs)
        if not isinstance(self.action_space, spaces.Box):
            return unscaled_action, unscaled_action
        scaled_action = self.policy.scale_action(unscaled_action)
        if action_noise is not None:
            scaled_action = np.clip(scaled_action + action_noise(), -1, 1)
        buffer_action = scaled_action
        return self.policy.unscale_action(scaled_action), buffer_action

    def _exploration_action(self, prefetched: Any, n_envs: int) -> np.ndarray:
        """The exploration action for ``self._last_obs`` in the env's action space, once past the warm-up.

        :param prefetched: the action the last training call drew for these observations (policy's space), or None.
        :param n_envs: number of envs.
        :return: ``predict(deterministic=False)``'s actions, or the prefetched ones in the env's space.
        """
        if prefetched is None:
            return self.predict(self._last_obs, deterministic=False)[0]
        return self._to_env_actions(np.asarray(prefetched).reshape((n_envs, *self.action_space.shape)))

    # -- training ------------------------------------------------------------------------------
    # -- training ------------------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        """Run one training phase: ``gradient_steps`` updates in one compiled call.

        :param gradient_steps: number of gradient steps.
        :param batch_size: minibatch size (fixed at construction; a different value is an error).
        """
        if batch_size != self.batch_size:
            raise SbxFastInputError(f"batch_size is fixed at construction ({self.batch_size}); got {batch_size}")
        self._driver.train(self, gradient_steps)

    def _on_step(self) -> None:
        """Hook called after each vec-env step."""

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store a vec-env step: the un-normalized observations and rewards, and the true terminal observation
        (not the reset one) as next observation where an episode ended."""
        if self._vec_normalize_env is not None:
            new_obs_ = self._vec_normalize_env.get_original_obs()
            reward_ = self._vec_normalize_env.get_original_reward()
        else:
            self._last_original_obs, new_obs_, reward_ = self._last_obs, new_obs, reward
        check_host_values(self, "observation", new_obs_, "returned by env.step")
        check_host_values(self, "reward", reward_, "returned by env.step")
        next_obs = copy.deepcopy(new_obs_)
        for i, done in enumerate(dones):
            if done and infos[i].get("terminal_observation") is not None:
                terminal = infos[i]["terminal_observation"]
                check_host_values(self, "terminal observation", _one_row(terminal), "in infos", env_index=i)
                if self._vec_normalize_env is not None:
                    # Our VecNormalize keeps the raw terminal observation; SB3's only has the normalized one.
                    raw = infos[i].get("original_terminal_observation")
                    terminal = raw if raw is not None else self._vec_normalize_env.unnormalize_obs(terminal)
                if isinstance(next_obs, dict):
                    for key in next_obs:
                        next_obs[key][i] = terminal[key]
                else:
                    next_obs[i] = terminal
        replay_buffer.add(self._last_original_obs, next_obs, buffer_action, reward_, dones, infos)
        self._last_obs = new_obs
        if self._vec_normalize_env is not None:
            self._last_original_obs = new_obs_

    def collect_rollouts(
        self,
        env: Any,
        callback: Any,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """Step the envs for one rollout of ``train_freq`` and store the transitions.

        :param env: the VecEnv.
        :param callback: the callback (``on_step`` may stop training).
        :param train_freq: how much to collect.
        :param replay_buffer: where to store.
        :param action_noise: exploration noise.
        :param learning_starts: warm-up length.
        :param log_interval: dump logs every this many episodes.
        :return: what was collected.
        """
        num_collected_steps, num_collected_episodes = 0, 0
        if env.num_envs > 1 and train_freq.unit != TrainFrequencyUnit.STEP:
            raise SbxFastInputError("You must use only one env when doing episodic training.")
        if self.use_sde:
            # SB3 resamples gSDE's matrices at the start of every rollout (not when an episode ends); the training
            # call before it may have drawn them already, for the action it prefetched.
            self._sde_resample = self._sde_resample or not self._sde_noise_fresh
            self._sde_noise_fresh = False
        callback.on_rollout_start()
        continue_training = True
        continuity = self._continuity
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            if self.use_sde and self.sde_sample_freq > 0 and num_collected_steps % self.sde_sample_freq == 0:
                # Also every sde_sample_freq steps within the rollout (step 0 is its start, handled above).
                self._sde_resample = self._sde_resample or num_collected_steps > 0
            actions, buffer_actions = self._sample_action(learning_starts, action_noise, env.num_envs)
            check_host_values(self, "action", actions, "about to be sent to env.step")
            new_obs, rewards, dones, infos = env.step(actions)
            if continuity is not None:
                continuity.add(actions, dones)
            self.num_timesteps += env.num_envs
            num_collected_steps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training=False)
            self._update_info_buffer(infos, dones)
            self._store_transition(replay_buffer, buffer_actions, new_obs, rewards, dones, infos)
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()
            for idx, done in enumerate(dones):
                if done:
                    num_collected_episodes += 1
                    self._episode_num += 1
                    if action_noise is not None:
                        action_noise.reset(**({"indices": [idx]} if env.num_envs > 1 else {}))
                    if log_interval is not None and self._episode_num % log_interval == 0:
                        self._dump_logs()
        callback.on_rollout_end()
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training)

    def _dump_logs(self) -> None:
        self.logger.record("time/episodes", self._episode_num, exclude="tensorboard")
        self._record_rollout_and_time()

    def _setup_learn(self, total_timesteps: int, *args: Any, **kwargs: Any) -> tuple[int, Any]:
        """The action noise and gSDE's matrices for the current envs, then the base class's setup (same arguments)."""
        if self.action_noise is not None and self.n_envs > 1 and not isinstance(self.action_noise, VectorizedActionNoise):
            self.action_noise = VectorizedActionNoise(self.action_noise, self.n_envs)
        self._prefetched_action = None
        if self.use_sde and (self._sde_noise is None or self._sde_noise.shape[0] != self.n_envs):
            self._reset_sde_noise()  # set_env changed the number of envs
        return super()._setup_learn(total_timesteps, *args, **kwargs)

    # -- replay buffer files -------------------------------------------------------------------
    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Save the replay buffer as data (``.npy`` arrays and JSON in a zip, never a pickle; atomically; ".pkl" is
        appended if the path has no suffix, as in SB3).

        :param path: destination path or binary file object.
        """
        check(self.replay_buffer is not None, "The replay buffer is not defined")
        save_buffer(self.replay_buffer, path)

    def load_replay_buffer(
        self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True, allow_pickle: bool = False
    ) -> None:
        """Load a replay buffer saved by :meth:`save_replay_buffer`.

        :param path: the file (path or binary file object).
        :param truncate_last_traj: HerReplayBuffer only: treat the episodes still running in the file as finished
            (False: the next steps continue them).
        :param allow_pickle: also load the pickled buffers of sbx_fast 0.1. Unpickling runs code stored in the file:
            only for files you trust (without it, such a file is an error that says so).
        """
        current = getattr(self, "replay_buffer", None)  # SB3's tests `del model.replay_buffer` before loading
        candidates = [c for c in (self.replay_buffer_class, type(current)) if isinstance(c, type)]
        buffer = load_buffer(path, allow_pickle=allow_pickle, candidates=candidates)
        if not isinstance(buffer, ReplayBuffer):
            raise SbxFastInputError(f"{path!s} does not hold an sbx_fast ReplayBuffer (got {type(buffer).__name__})")
        if buffer.n_envs != self.n_envs:
            raise SbxFastInputError(f"The replay buffer was filled with {buffer.n_envs} envs, this model has {self.n_envs}")
        if buffer.observation_space != self.observation_space or buffer.action_space != self.action_space:
            raise SbxFastInputError("The replay buffer's spaces do not match the model's")
        buffer.on_load(self.env, truncate_last_traj=truncate_last_traj)  # HER: the env, the last episodes cut
        self.replay_buffer = buffer


def _one_row(obs: Any) -> Any:
    """One env's observation as a batch of one (a dict of them for Dict observations)."""
    if isinstance(obs, dict):
        return {key: np.asarray(value)[None] for key, value in obs.items()}
    return np.asarray(obs)[None]


SelfOffPolicyAlgorithm = TypeVar("SelfOffPolicyAlgorithm", bound="OffPolicyAlgorithm")
