"""Host driver for replay-buffer algorithms (the SAC family).

Environments step on the host (gymnasium / VecEnv); each training phase is ONE compiled call that
writes the freshly collected transitions into the device replay buffer, then runs all
``gradient_steps`` updates in a ``lax.fori_loop``, sampling each minibatch on the device. The number
of steps and the learning rate are traced inputs, so neither ``gradient_steps=-1`` nor a schedule
ever recompiles. Training metrics stay on the device until the logger dumps them.
"""

from __future__ import annotations

import copy
import pathlib
from functools import partial
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from sbx_fast.agents.base import BaseAlgorithm, Policy
from sbx_fast.common.buffers import (
    DictReplayBuffer,
    NormStats,
    NStepReplayBuffer,
    ReplayBuffer,
    ReplayData,
    insert_chunk,
    norm_stats_from_env,
    sample_transitions,
)
from sbx_fast.common.errors import SbxFastInputError, check
from sbx_fast.common.flat_state import FlatSpec, StateHolder, flatten, unflatten
from sbx_fast.common.host_transfer import (
    PackedLayout,
    compute_platform,
    host_result_sharding,
    pack,
    start_host_copy,
    to_host_result,
    unpack,
)
from sbx_fast.common.noise import ActionNoise, VectorizedActionNoise
from sbx_fast.common.preprocessing import action_dim, batch_observation, obs_storage_spec
from sbx_fast.common.save_util import load_pickle, save_pickle
from sbx_fast.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq, TrainFrequencyUnit
from sbx_fast.common.utils import convert_train_freq, should_collect_more_steps
from sbx_fast.envs.batched import BatchedJaxEnv


def train_phase(
    fns: Any,
    batch_size: int,
    gamma: float,
    n_steps: int,
    state: Any,
    data: ReplayData,
    chunk: ReplayData,
    chunk_count: jax.Array,
    chunk_pos: jax.Array,
    pos: jax.Array,
    full: jax.Array,
    gradient_steps: jax.Array,
    learning_rate: jax.Array,
    stats: NormStats | None,
    next_obs: Any,
    sde_noise: jax.Array | None = None,
    static_steps: int | None = None,
) -> tuple[Any, ReplayData, dict[str, jax.Array], jax.Array, jax.Array | None]:
    """Insert the staged transitions, run ``gradient_steps`` updates, then draw the exploration action for
    the envs' current observations with the new actor (pure; compiled by the driver).

    Drawing that action here saves the rollout's next ``predict()`` call, a separate device dispatch
    that would otherwise wait for these updates anyway. With gSDE that action is the first of the next rollout,
    which starts with fresh exploration matrices (SB3's ``reset_noise`` at the start of ``collect_rollouts``): they
    are drawn here, from the updated log_std, and returned for the driver to hold.

    :param fns: the algorithm's functions (``update(state, batch, key, learning_rate, step)``).
    :param batch_size: minibatch size (static).
    :param gamma: discount (static).
    :param n_steps: n-step return length (static).
    :param state: the algorithm state; its ``key`` drives sampling and updates.
    :param data: the replay storage.
    :param chunk: staged transitions to write first.
    :param chunk_count: valid rows of the chunk.
    :param chunk_pos: ring position of the chunk's first row.
    :param pos: ring write position after the chunk.
    :param full: whether the ring has wrapped.
    :param gradient_steps: number of updates (traced).
    :param learning_rate: learning rate (traced).
    :param stats: VecNormalize statistics or None.
    :param next_obs: the envs' current observations (as ``predict`` sees them).
    :param sde_noise: gSDE only: the matrices held now, shape (n_envs, latent_dim, action_dim) (only their shape
        is used); None without gSDE.
    :param static_steps: None, or ``gradient_steps`` known at compile time (the caller guarantees they are equal):
        the loop then has a fixed trip count (see :meth:`OffPolicyAlgorithm._static_loop_length`).
    :return: (state, storage, metrics averaged over the updates, actions in [-1, 1] for ``next_obs``, the fresh
        gSDE matrices or None).
    """
    data = insert_chunk(data, chunk, chunk_count, chunk_pos)

    def one_step(step: jax.Array, carry: tuple[Any, dict[str, jax.Array]]):
        state, sums = carry
        key, sample_key, update_key = update_keys(state.key)
        batch = sample_transitions(data, sample_key, batch_size, pos, full, gamma, n_steps, stats)
        state, metrics = fns.update(state.replace(key=key), batch, update_key, learning_rate, step)
        return state, jax.tree_util.tree_map(jnp.add, sums, metrics)

    metric_shapes = jax.eval_shape(
        lambda s: fns.update(
            s, sample_transitions(data, s.key, batch_size, pos, full, gamma, n_steps, stats), s.key, learning_rate, 0
        )[1],
        state,
    )
    zeros = jax.tree_util.tree_map(lambda m: jnp.zeros(m.shape, m.dtype), metric_shapes)
    trip_count = gradient_steps if static_steps is None else static_steps
    state, sums = jax.lax.fori_loop(0, trip_count, one_step, (state, zeros))
    # Means over the steps that computed each value: actor and alpha losses exist on policy steps only.
    n_steps_done = jnp.maximum(gradient_steps, 1).astype(jnp.float32)
    n_policy = jnp.maximum(sums.pop("policy_update", n_steps_done), 1.0)
    means = {name: value / (n_policy if name in POLICY_METRICS else n_steps_done) for name, value in sums.items()}
    key, act_key = jax.random.split(state.key)
    actor_variables = fns.actor_variables(state)
    if sde_noise is None:
        actions = fns.act(actor_variables, next_obs, act_key, False)
    else:
        key, noise_key = jax.random.split(key)
        sde_noise = fns.sample_exploration_noise(actor_variables, noise_key, sde_noise.shape[0])
        actions = fns.act(actor_variables, next_obs, act_key, False, matrices_for_batch(sde_noise, next_obs))
    return state.replace(key=key), data, means, actions, sde_noise


def policy_steps_in(done: int, steps: int, delay: int) -> int:
    """How many of the updates ``done + 1 .. done + steps`` are policy steps: those whose 1-based index is a
    multiple of ``policy_delay`` (as the SAC family's ``update`` decides on the device)."""
    return (done + steps) // delay - done // delay


def update_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One gradient step's keys: (the state's next key, the minibatch's, the update's). The updates never change
    the state's key otherwise, so the key after n steps depends on n alone (see :func:`act_after_updates`)."""
    key, sample_key, update_key = jax.random.split(key, 3)
    return key, sample_key, update_key


def act_after_updates(fns: Any, actor_variables: Any, key: jax.Array, gradient_steps: jax.Array, next_obs: Any) -> jax.Array:
    """The exploration action :func:`train_phase` draws after ``gradient_steps`` updates that leave the actor as it
    is (critic-only steps between policy steps), computed without them: same actor, same key, same values (pure).

    :param fns: the algorithm's functions.
    :param actor_variables: the actor's variables before (and so after) those updates.
    :param key: the state's key before them.
    :param gradient_steps: their number (traced).
    :param next_obs: the envs' current observations.
    :return: actions in [-1, 1].
    """
    key = jax.lax.fori_loop(0, gradient_steps, lambda _, k: update_keys(k)[0], key)
    _, act_key = jax.random.split(key)
    return fns.act(actor_variables, next_obs, act_key, False)


def train_phase_packed(
    fns: Any,
    batch_size: int,
    gamma: float,
    n_steps: int,
    layout: PackedLayout,
    state: Any,
    data: ReplayData,
    host_inputs: jax.Array,
    sde_noise: jax.Array | None = None,
    static_steps: int | None = None,
) -> tuple[Any, ReplayData, dict[str, jax.Array], jax.Array, jax.Array | None]:
    """:func:`train_phase` with every host input in one buffer (one host->device copy per call, see
    :mod:`sbx_fast.common.host_transfer`).

    :param layout: the buffer's layout (static): it packs (chunk, counters, learning_rate, stats, next_obs),
        counters being int32 [chunk_count, chunk_pos, pos, full, gradient_steps].
    :param host_inputs: the packed buffer.
    :param static_steps: as in :func:`train_phase`.
    :return: as :func:`train_phase`.
    """
    chunk, counters, learning_rate, stats, next_obs = unpack(host_inputs, layout)
    chunk_count, chunk_pos, pos, full, gradient_steps = (counters[i] for i in range(5))
    return train_phase(
        fns,
        batch_size,
        gamma,
        n_steps,
        state,
        data,
        chunk,
        chunk_count,
        chunk_pos,
        pos,
        full != 0,
        gradient_steps,
        learning_rate,
        stats,
        next_obs,
        sde_noise,
        static_steps,
    )


def matrices_for_batch(sde_noise: jax.Array, obs: Any) -> jax.Array:
    """One gSDE matrix per observation when the batch has one row per env; otherwise the first env's matrix for
    all rows (SB3 uses its single ``exploration_mat`` when the batch size differs from the number of matrices).

    :param sde_noise: matrices, shape (n_envs, latent_dim, action_dim).
    :param obs: a batch of observations (array or dict of arrays).
    :return: (batch, latent_dim, action_dim) or (latent_dim, action_dim).
    """
    batch = jax.tree_util.tree_leaves(obs)[0].shape[0]
    return sde_noise if batch == sde_noise.shape[0] else sde_noise[0]


# Metrics that only policy steps produce (averaged over those when policy_delay > 1).
POLICY_METRICS = frozenset({"actor_loss", "ent_coef_loss"})


class BoundNetwork:
    """A flax module with the model's current parameters, callable on a batch of preprocessed inputs
    (what ``model.actor`` / ``model.critic`` are in SB3).

    :param module: the flax module.
    :param get_params: returns its current parameters.
    """

    def __init__(self, module: Any, get_params: Any) -> None:
        self.module = module
        self._get_params = get_params

    @property
    def params(self) -> Any:
        return self._get_params()

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.module.apply(self._get_params(), *args, **kwargs)

    def __repr__(self) -> str:
        return repr(self.module)


class OffPolicyAlgorithm(BaseAlgorithm):
    """Base of the SAC family: replay buffer, rollout collection, training phases, logging.

    Arguments are those of :class:`sbx_fast.SAC` (see there), with SB3's meaning and defaults.
    """

    _metric_keys: ClassVar[dict[str, str]] = {}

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

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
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
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        device: str = "auto",
        support_multi_env: bool = True,
        monitor_wrapper: bool = True,
        seed: int | None = None,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        supported_action_spaces: tuple[type[spaces.Space], ...] = (spaces.Box,),
        n_envs: int | None = None,
    ) -> None:
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=support_multi_env,
            monitor_wrapper=monitor_wrapper,
            seed=seed,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            supported_action_spaces=supported_action_spaces,
            n_envs=n_envs,
        )
        self.buffer_size = buffer_size
        self.batch_size = batch_size
        self.learning_starts = learning_starts
        self.tau = tau
        self.gamma = gamma
        self.gradient_steps = gradient_steps
        self.action_noise = action_noise
        self.optimize_memory_usage = optimize_memory_usage
        self.replay_buffer_class = replay_buffer_class
        self.replay_buffer_kwargs = dict(replay_buffer_kwargs or {})
        self.n_steps = n_steps
        self.train_freq = convert_train_freq(train_freq)
        self.use_sde_at_warmup = use_sde_at_warmup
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
        def is_int(value: Any) -> bool:
            return isinstance(value, (int, np.integer)) and not isinstance(value, bool)

        check(is_int(self.buffer_size) and self.buffer_size >= 1, f"buffer_size must be an int >= 1, got {self.buffer_size!r}")
        check(is_int(self.batch_size) and self.batch_size >= 1, f"batch_size must be an int >= 1, got {self.batch_size!r}")
        check(
            self.batch_size <= self.buffer_size,
            f"batch_size ({self.batch_size}) must not be larger than buffer_size ({self.buffer_size}): "
            "every minibatch is drawn from the replay buffer",
        )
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

    def _sample_observation(self) -> Any:
        spec = obs_storage_spec(self.observation_space)

        def zeros(s: Any) -> Any:
            if isinstance(s, dict):
                return {key: zeros(sub) for key, sub in s.items()}
            shape, dtype = s
            return np.zeros((1, *shape), dtype)

        return zeros(spec)

    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        spec = self._parse_policy_kwargs()
        self._fns = self._build_functions(spec)
        # The buffer first: it compiles its chunk insert on a background thread, alongside the init below.
        self.replay_buffer = self._make_replay_buffer()
        self.state = self._fns.init(self._key_from_seed(), self._sample_observation(), action_dim(self.action_space))
        self.policy = Policy(self)
        self.actor = BoundNetwork(self._fns.actor, self._actor_params)
        self.critic = BoundNetwork(self._fns.critic, self._critic_params)
        self.policy.actor, self.policy.critic = self.actor, self.critic
        self._compile()
        self._reset_sde_noise()

    def _reset_sde_noise(self) -> None:
        """Placeholder gSDE matrices for ``n_envs`` envs, stale: the first stochastic action draws real ones."""
        self._sde_noise, self._sde_resample, self._sde_noise_fresh = None, True, False
        if self.use_sde:
            sample = partial(self._fns.sample_exploration_noise, n_envs=self.n_envs)
            shape = jax.eval_shape(sample, self._actor_params(), self.state.key)
            self._sde_noise = jnp.zeros(shape.shape, shape.dtype)

    def _compile(self) -> None:
        fns = self._fns
        host = host_result_sharding()  # actions leave each call in host memory on a GPU (see host_transfer)

        def act_deterministic(actor_params: Any, obs: Any) -> jax.Array:
            return to_host_result(fns.act(actor_params, obs, None, True), host)

        def act_stochastic(actor_params: Any, obs: Any, key: jax.Array) -> tuple[jax.Array, jax.Array]:
            key, sub = jax.random.split(key)
            return to_host_result(fns.act(actor_params, obs, sub, False), host), key

        def act_sde(
            actor_params: Any, obs: Any, key: jax.Array, sde_noise: jax.Array, resample: jax.Array
        ) -> tuple[jax.Array, jax.Array, jax.Array]:
            key, noise_key, act_key = jax.random.split(key, 3)
            fresh = fns.sample_exploration_noise(actor_params, noise_key, sde_noise.shape[0])
            sde_noise = jnp.where(resample, fresh, sde_noise)
            actions = fns.act(actor_params, obs, act_key, False, matrices_for_batch(sde_noise, obs))
            return to_host_result(actions, host), sde_noise, key

        buffer = self.replay_buffer
        batch_size, gamma, n_steps = int(self.batch_size), float(self.gamma), int(getattr(buffer, "n_steps", 1))

        def train(
            layout: Any,
            static_steps: int | None,
            spec: FlatSpec,
            flat_state: tuple[jax.Array, ...],
            data: Any,
            host_inputs: jax.Array,
            sde_noise: Any,
        ):
            state = unflatten(flat_state, spec)
            state, data, metrics, actions, sde_noise = train_phase_packed(
                fns, batch_size, gamma, n_steps, layout, state, data, host_inputs, sde_noise, static_steps
            )
            flat_state = flatten(state, spec)
            # The metrics go to host memory too: the logger holds one phase's metrics while the next call runs,
            # so fresh device outputs would alternate between two addresses and XLA would re-record the whole
            # program's CUDA graph before every launch (bench/command_buffer_log.py counts it). State and storage
            # are donated and keep their addresses.
            return flat_state, data, to_host_result(metrics, host), to_host_result(actions, host), sde_noise

        def act_ahead(spec: FlatSpec, flat_state: tuple[jax.Array, ...], next_obs: Any, gradient_steps: jax.Array):
            state = unflatten(flat_state, spec)
            actions = act_after_updates(fns, fns.actor_variables(state), state.key, gradient_steps, next_obs)
            return to_host_result(actions, host)

        self._jit_act_ahead = jax.jit(act_ahead, static_argnums=0)
        self._jit_act_deterministic = jax.jit(act_deterministic)
        self._jit_act_stochastic = jax.jit(act_stochastic)
        self._jit_act_sde = jax.jit(act_sde)
        self._jit_train = jax.jit(train, static_argnums=(0, 1, 2), donate_argnums=(3, 4))
        self._static_steps = self._static_loop_length()
        # Drawing the next action ahead of a critic-only phase (see train()): on the CPU, where the host's work
        # between two training calls is a sizeable part of an env step at UTD 1; with gSDE the phase also draws
        # the next rollout's exploration matrices, so it keeps the action drawn at its end.
        self._act_ahead = compute_platform() == "cpu" and not self.use_sde

    def _static_loop_length(self) -> int | None:
        """The number of gradient steps to compile as a constant, or None: every phase then runs a loop whose
        trip count is an input (one compile for any count).

        On a GPU, without XLA's loop command buffers (JAX's default flags), a loop with a traced trip count runs
        from the host: before each iteration the device evaluates the condition and the host waits for it. A
        constant trip count needs no such round trip (and a trip count of 1 is no loop at all): the training call
        back to back went from 999 to 641 us on an H200 (``bench/step_overhead.py``, variant ``dynamic_steps``);
        inside ``learn()`` the launch's host work hides most of it. The constant is the count a phase normally has;
        other counts (the last phase of ``learn()``, episodic training, manual ``train()`` calls) take the
        traced loop, so at most two programs are compiled. On the CPU the whole program, loop condition included,
        runs on the host with no such wait, so the traced loop alone is kept (one compile).
        """
        if compute_platform() == "cpu":
            return None
        if self.gradient_steps > 0:
            return int(self.gradient_steps)
        if self.train_freq.unit == TrainFrequencyUnit.STEP:
            return int(self.train_freq.frequency) * int(self.n_envs)
        return None

    # -- acting --------------------------------------------------------------------------------
    def _predict_scaled(self, obs: Any, deterministic: bool) -> np.ndarray:
        if deterministic:
            return np.asarray(self._jit_act_deterministic(self._actor_params(), obs))
        if self.use_sde:
            actions, self._sde_noise, key = self._jit_act_sde(
                self._actor_params(), obs, self.state.key, self._sde_noise, np.bool_(self._sde_resample)
            )
            self._sde_resample = False
            self.state = self.state.replace(key=key)
            return np.asarray(actions)
        actions, key = self._jit_act_stochastic(self._actor_params(), obs, self.state.key)
        self.state = self.state.replace(key=key)
        return np.asarray(actions)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Actions to take now (env bounds) and to store (policy's [-1, 1] space), as SB3 does.

        :param learning_starts: warm-up length (uniform random actions before it).
        :param action_noise: noise added in [-1, 1] space, then clipped.
        :param n_envs: number of envs.
        :return: (actions for env.step, actions for the buffer).
        """
        prefetched, self._prefetched_action = self._prefetched_action, None
        if self.num_timesteps < learning_starts and not (self.use_sde and self.use_sde_at_warmup):
            unscaled_action = np.array([self.action_space.sample() for _ in range(n_envs)])
        elif prefetched is not None and prefetched[0] is self._last_obs:
            unscaled_action = self.policy.unscale_action(np.asarray(prefetched[1]).reshape((n_envs, *self.action_space.shape)))
        else:
            unscaled_action, _ = self.predict(self._last_obs, deterministic=False)
        scaled_action = self.policy.scale_action(unscaled_action)
        if action_noise is not None:
            scaled_action = np.clip(scaled_action + action_noise(), -1, 1)
        buffer_action = scaled_action
        return self.policy.unscale_action(scaled_action), buffer_action

    # -- training ------------------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        """Run one training phase: ``gradient_steps`` updates in one compiled call.

        :param gradient_steps: number of gradient steps.
        :param batch_size: minibatch size (fixed at construction; a different value is an error).
        """
        if batch_size != self.batch_size:
            raise SbxFastInputError(f"batch_size is fixed at construction ({self.batch_size}); got {batch_size}")
        learning_rate = float(self.lr_schedule(self._current_progress_remaining))
        self.logger.record("train/learning_rate", learning_rate)
        buffer = self.replay_buffer
        chunk, count, chunk_pos = buffer.take_chunk()
        next_obs, _ = batch_observation(self._last_obs, self.observation_space)
        counters = np.array([count, chunk_pos, buffer.pos, buffer.full, gradient_steps], np.int32)
        host_inputs, layout = pack(
            (chunk, counters, np.float32(learning_rate), norm_stats_from_env(self._vec_normalize_env), next_obs)
        )
        static_steps = gradient_steps if gradient_steps == self._static_steps else None
        # Policy steps are those whose 1-based update index is a multiple of policy_delay (known on the host:
        # no device sync); a phase without one logs no actor or entropy loss, as SB3's delayed algorithms.
        delay = int(getattr(self._fns.config, "policy_delay", 1))
        policy_steps = policy_steps_in(self._n_updates, gradient_steps, delay)
        flat_state, spec = self._state.flat()
        ahead = None
        if self._act_ahead and not self._actor_changes(gradient_steps, delay):
            # The actor leaves this phase as it enters it: draw the next action from it now, so the next env step
            # need not wait for the updates and the host's work overlaps them (see act_after_updates).
            ahead = self._jit_act_ahead(spec, flat_state, next_obs, np.int32(gradient_steps))
        flat_state, buffer.data, metrics, actions, sde_noise = self._jit_train(
            layout, static_steps, spec, flat_state, buffer.data, host_inputs, self._sde_noise
        )
        self._state.set_flat(flat_state, spec)
        actions = actions if ahead is None else ahead
        start_host_copy(actions)  # the next env step reads it: start its copy as soon as it is computed
        if self.use_sde:
            self._sde_noise, self._sde_resample, self._sde_noise_fresh = sde_noise, False, True
        # Valid only while the envs still show this observation (checked by identity in _sample_action).
        self._prefetched_action = (self._last_obs, actions)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self._record_train_metrics(metrics, policy_steps > 0)

    def _actor_changes(self, gradient_steps: int, delay: int) -> bool:
        """Whether the next ``gradient_steps`` updates include a policy step (the only steps that change the actor),
        counted on the state's own update counter (read once after the state is replaced, then kept on the host)."""
        if self._state_updates is None:
            self._state_updates = int(self.state.n_updates)
        done, self._state_updates = self._state_updates, self._state_updates + gradient_steps
        return policy_steps_in(done, gradient_steps, delay) > 0

    def _record_train_metrics(self, metrics: dict[str, jax.Array], policy_updated: bool = True) -> None:
        for name, value in metrics.items():
            key = self._metric_keys.get(name)
            if key is None or (name == "ent_coef_loss" and not self._fns.config.learn_ent_coef):
                continue
            if name in POLICY_METRICS and not policy_updated:
                continue
            self.logger.record(key, value)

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
        next_obs = copy.deepcopy(new_obs_)
        for i, done in enumerate(dones):
            if done and infos[i].get("terminal_observation") is not None:
                terminal = infos[i]["terminal_observation"]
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

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        if self.action_noise is not None and self.n_envs > 1 and not isinstance(self.action_noise, VectorizedActionNoise):
            self.action_noise = VectorizedActionNoise(self.action_noise, self.n_envs)
        self._prefetched_action = None
        if self.use_sde and (self._sde_noise is None or self._sde_noise.shape[0] != self.n_envs):
            self._reset_sde_noise()  # set_env changed the number of envs
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> OffPolicyAlgorithm:
        """Train for ``total_timesteps`` env steps.

        :param total_timesteps: number of env steps (over all envs).
        :param callback: a callback, a list of them, or a function(locals, globals) -> bool.
        :param log_interval: dump logs every this many episodes.
        :param tb_log_name: name of the tensorboard run.
        :param reset_num_timesteps: restart the timestep count (False continues the previous run).
        :param progress_bar: show a progress bar.
        :return: self.
        """
        if isinstance(self.env, BatchedJaxEnv):
            from sbx_fast.agents.device import learn_off_policy  # a JAX env: the whole loop runs compiled

            return learn_off_policy(
                self, total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar
            )
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total_timesteps:
            rollout = self.collect_rollouts(
                self.env,
                train_freq=self.train_freq,
                action_noise=self.action_noise,
                callback=callback,
                learning_starts=self.learning_starts,
                replay_buffer=self.replay_buffer,
                log_interval=log_interval,
            )
            if not rollout.continue_training:
                break
            if self.num_timesteps > 0 and self.num_timesteps > self.learning_starts:
                gradient_steps = self.gradient_steps if self.gradient_steps >= 0 else rollout.episode_timesteps
                if gradient_steps > 0:
                    self.train(batch_size=self.batch_size, gradient_steps=gradient_steps)
        callback.on_training_end()
        return self

    # -- replay buffer files -------------------------------------------------------------------
    def save_replay_buffer(self, path: str | pathlib.Path) -> None:
        """Save the replay buffer (atomically; ".pkl" is appended if the path has no suffix).

        :param path: destination.
        """
        check(self.replay_buffer is not None, "The replay buffer is not defined")
        save_pickle(path, self.replay_buffer)

    def load_replay_buffer(self, path: str | pathlib.Path, truncate_last_traj: bool = True) -> None:
        """Load a replay buffer saved by :meth:`save_replay_buffer`.

        :param path: the file.
        :param truncate_last_traj: accepted for SB3 compatibility (only HER buffers use it).
        """
        buffer = load_pickle(path)
        if not isinstance(buffer, ReplayBuffer):
            raise SbxFastInputError(f"{path!s} does not hold an sbx_fast ReplayBuffer (got {type(buffer).__name__})")
        if buffer.n_envs != self.n_envs:
            raise SbxFastInputError(f"The replay buffer was filled with {buffer.n_envs} envs, this model has {self.n_envs}")
        if buffer.observation_space != self.observation_space or buffer.action_space != self.action_space:
            raise SbxFastInputError("The replay buffer's spaces do not match the model's")
        self.replay_buffer = buffer
