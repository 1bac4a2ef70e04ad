"""The Stable-Baselines3-shaped shell shared by every algorithm.

It owns what users touch (environments, seeding, the logger, callbacks, ``predict``, save and load)
and nothing of the math: an algorithm's parameters and optimizer states live in one pytree,
``self.state``, updated only by compiled functions.
"""

from __future__ import annotations

import io
import pathlib
import sys
import time
import warnings
from abc import ABC, abstractmethod
from collections import deque
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization
from gymnasium import spaces

from sbx_fast.common.bound_networks import Policy
from sbx_fast.common.continuity import ContinuityTracker, make_tracker
from sbx_fast.common.env_inspect import find_vec_normalize, is_monitored
from sbx_fast.common.errors import SbxFastInputError, UnsupportedSpaceError, check, is_int
from sbx_fast.common.interrupts import interrupt_guard
from sbx_fast.common.model_file import load_model, read_parameters
from sbx_fast.common.parameter_tree import check_same_structure, merge_parameters
from sbx_fast.common.preprocessing import batch_observation, check_observation_space, zero_observations
from sbx_fast.common.save_util import save_to_zip_file
from sbx_fast.common.type_aliases import GymEnv, MaybeCallback, Schedule
from sbx_fast.common.utils import as_schedule, check_for_correct_spaces, check_learning_rate, safe_mean, set_random_seed
from sbx_fast.common.vec_env.base_vec_env import is_vec_env_like
from sbx_fast.drivers import driver_matches
from sbx_fast.drivers.contract import LearnCall
from sbx_fast.drivers.schedule import progress_remaining
from sbx_fast.envs.batched import BatchedJaxEnv, batch_jax_env, is_jax_env

SelfBaseAlgorithm = TypeVar("SelfBaseAlgorithm", bound="BaseAlgorithm")

# XLA on CPU may decline a donation; that costs a copy, not correctness.
warnings.filterwarnings("ignore", message="Some donated buffers were not usable")


class BaseAlgorithm(ABC):
    """Base of all algorithms: environment handling, seeding, logging, callbacks, predict, save/load.

    :param policy: policy name ("MlpPolicy", "MultiInputPolicy").
    :param env: a gymnasium.Env, an env id, a VecEnv, or None (when loading).
    :param learning_rate: a float or a schedule of progress_remaining.
    :param policy_kwargs: network options.
    :param stats_window_size: episodes averaged for rollout/* statistics.
    :param tensorboard_log: tensorboard folder or None.
    :param verbose: 0 no output, 1 info, 2 debug.
    :param device: accepted for SB3 compatibility (JAX picks its default device).
    :param support_multi_env: whether more than one env is allowed.
    :param monitor_wrapper: wrap a plain env in Monitor.
    :param seed: random seed.
    :param use_sde: generalized State-Dependent Exploration (gSDE) instead of unstructured Gaussian noise.
    :param sde_sample_freq: resample gSDE's exploration matrix every n steps (-1: only at the start of a rollout).
    :param supported_action_spaces: the action space types the algorithm handles.
    :param n_envs: number of worlds of a JAX env (see :func:`sbx_fast.envs.batched.batch_jax_env`); only valid with one.
    """

    policy_aliases: ClassVar[dict[str, str]] = {"MlpPolicy": "MlpPolicy", "MultiInputPolicy": "MultiInputPolicy"}
    algo_name: ClassVar[str] = "Algorithm"
    default_log_interval: ClassVar[int] = 100  # of learn(), as in SB3
    state: Any

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        *,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        device: str = "auto",
        support_multi_env: bool = False,
        monitor_wrapper: bool = True,
        seed: int | None = None,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        supported_action_spaces: tuple[type[spaces.Space], ...] | None = None,
        n_envs: int | None = None,
    ) -> None:
        self.policy_alias = self._check_policy(policy)
        self.policy: Policy | None = None  # built by _setup_model
        self.device = device
        self.verbose = verbose
        self.policy_kwargs = {} if policy_kwargs is None else dict(policy_kwargs)
        self.num_timesteps = 0
        self._total_timesteps = 0
        self._num_timesteps_at_start = 0
        self.seed = seed
        self.action_noise = None
        self.start_time = 0
        self.learning_rate = learning_rate
        self.tensorboard_log = tensorboard_log
        self._last_obs: Any = None
        self._last_episode_starts: np.ndarray | None = None
        self._last_original_obs: Any = None
        self._episode_num = 0
        self.use_sde = use_sde
        self.sde_sample_freq = sde_sample_freq
        self._current_progress_remaining = 1.0
        self._stats_window_size = stats_window_size
        self.ep_info_buffer: deque | None = None
        self.ep_success_buffer: deque | None = None
        # running continuity cost of the training actions (rollout/continuity_cost), Box actions only
        self._continuity: ContinuityTracker | None = None
        self._n_updates = 0
        self._custom_logger = False
        self._logger: Any = None
        self.env: Any = None
        self._vec_normalize_env: Any = None
        self.supported_action_spaces = supported_action_spaces
        self.observation_space: gym.Space | None = None
        self.action_space: gym.Space | None = None
        self.n_envs = 1
        if not is_int(sde_sample_freq):
            raise SbxFastInputError(
                f"sde_sample_freq must be an int (-1: resample only at rollout start), got {sde_sample_freq!r}"
            )
        if env is not None:
            env = self._wrap_env(self._maybe_make_env(env, verbose), verbose, monitor_wrapper, n_envs)
            self.observation_space = env.observation_space
            self.action_space = env.action_space
            self.n_envs = env.num_envs
            self.env = env
            self._vec_normalize_env = find_vec_normalize(env)
            self._check_spaces(self.observation_space, self.action_space)
            if not support_multi_env and self.n_envs > 1:
                raise SbxFastInputError(
                    f"{self.algo_name} does not support multiple envs; you passed a VecEnv with {self.n_envs} envs"
                )

    # -- construction helpers ---------------------------------------------------------------------
    def _check_policy(self, policy: str | type) -> str:
        name = policy if isinstance(policy, str) else getattr(policy, "__name__", repr(policy))
        if name not in self.policy_aliases:
            raise SbxFastInputError(
                f"Policy {name!r} unknown: {self.algo_name} supports {sorted(self.policy_aliases)} "
                "(CnnPolicy: DQN only so far)"
            )
        return self.policy_aliases[name]

    @staticmethod
    def _maybe_make_env(env: GymEnv | str, verbose: int) -> GymEnv:
        if isinstance(env, str):
            if verbose >= 1:
                print(f"Creating environment from the given name '{env}'")
            try:
                return gym.make(env)
            except gym.error.Error as e:
                raise SbxFastInputError(f"Could not make environment {env!r}: {e}") from e
        return env

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True, n_envs: int | None = None) -> Any:
        from sbx_fast.common.monitor import Monitor
        from sbx_fast.common.vec_env import DummyVecEnv

        if is_jax_env(env) or isinstance(env, BatchedJaxEnv) or n_envs is not None:
            return batch_jax_env(env, n_envs)  # trained by the device driver
        if is_vec_env_like(env):
            return env
        if not isinstance(env, gym.Env):
            raise SbxFastInputError(f"env must be a gymnasium.Env, an env id (str) or a VecEnv, got {type(env).__name__}")
        if monitor_wrapper and not is_monitored(env):
            if verbose >= 1:
                print("Wrapping the env with a `Monitor` wrapper")
            env = Monitor(env)
        if verbose >= 1:
            print("Wrapping the env in a DummyVecEnv.")
        return DummyVecEnv([lambda: env])

    def _check_spaces(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        check_observation_space(observation_space, self.policy_alias)
        if self.supported_action_spaces is not None and not isinstance(action_space, self.supported_action_spaces):
            names = " or ".join(s.__name__ for s in self.supported_action_spaces)
            raise UnsupportedSpaceError(  # SB3's words, with the algorithm named
                f"The algorithm only supports {names} as action spaces but {action_space} was provided ({self.algo_name})"
            )
        if isinstance(action_space, spaces.Box) and not np.all(
            np.isfinite(np.concatenate([action_space.low.ravel(), action_space.high.ravel()]))
        ):
            raise UnsupportedSpaceError(
                f"Continuous action space must have a finite lower and upper bound, got {action_space}: "
                "bound it (e.g. with gymnasium.wrappers.ClipAction and a bounded space) before training"
            )

    def _setup_lr_schedule(self) -> None:
        self.lr_schedule = as_schedule(self.learning_rate, "learning_rate")
        check_learning_rate(self.lr_schedule)

    def _key_from_seed(self) -> jax.Array:
        seed = self.seed if self.seed is not None else int(np.random.randint(2**31 - 1))
        return jax.random.PRNGKey(seed)

    def _sample_observation(self) -> Any:
        """A batch of one zero observation, as the buffers store it (what the networks are initialised with)."""
        return zero_observations(self.observation_space)

    @abstractmethod
    def _setup_model(self) -> None:
        """Build networks, compiled functions and the state."""

    def learn(
        self: SelfBaseAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = None,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfBaseAlgorithm:
        """Train for ``total_timesteps`` env steps (on-policy algorithms: rounded up to whole rollouts).

        :param total_timesteps: number of env steps (over all envs).
        :param callback: a callback, a list of them, or a function(locals, globals) -> bool.
        :param log_interval: dump the logs every this many episodes (off-policy algorithms, default 4) or iterations
            (on-policy ones, default 1; A2C 100), as in SB3.
        :param tb_log_name: name of the tensorboard run (default: the algorithm's name, e.g. "SAC", as in SB3).
        :param reset_num_timesteps: restart the timestep count (False continues the previous run).
        :param progress_bar: show a progress bar (tqdm and rich).
        :return: self.
        """
        log_interval = self.default_log_interval if log_interval is None else log_interval
        tb_log_name = self.algo_name if tb_log_name is None else tb_log_name
        call = LearnCall(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
        with interrupt_guard():  # one SIGINT handler for the run: donating calls defer a Ctrl-C to their end
            return self._driver.learn(self, call)

    # -- seeding, env ------------------------------------------------------------------------------
    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed Python, NumPy, the action space (warm-up actions) and the env.

        :param seed: the seed (nothing happens if None).
        """
        if seed is None:
            return
        set_random_seed(seed)
        if self.action_space is not None:
            self.action_space.seed(seed)
        if self.env is not None:
            self.env.seed(seed)

    def get_env(self) -> Any:
        """:return: the VecEnv the model trains on (None if there is none)."""
        return self.env

    def get_vec_normalize_env(self) -> Any:
        """:return: the VecNormalize wrapper of the training env, or None."""
        return self._vec_normalize_env

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """Train on another env with the same spaces.

        :param env: the new env (wrapped in Monitor and DummyVecEnv if needed).
        :param force_reset: reset it at the next ``learn()`` (SB3's default); False continues from the last obs.
        """
        n_envs = self.n_envs if is_jax_env(env) else None
        env = self._wrap_env(self._maybe_make_env(env, self.verbose), self.verbose, n_envs=n_envs)
        check_for_correct_spaces(env, self.observation_space, self.action_space)
        self._check_n_envs(env.num_envs)
        check(
            env.num_envs == self.n_envs,
            f"The number of environments to be set is different from the number of environments in the model: "
            f"({env.num_envs} != {self.n_envs}), whereas `set_env` requires them to be the same (as in SB3). To load a "
            "model with a different number of environments, pass the env to load(): Algorithm.load(path, env=env)",
        )
        self.env = env
        self._vec_normalize_env = find_vec_normalize(env)
        if force_reset:
            self._last_obs = None
        if getattr(self, "_driver", None) is not None and not driver_matches(self._driver, env):
            self._compile()  # a JAX env after a gymnasium one (or back): the other driver

    def _check_n_envs(self, n_envs: int) -> None:
        """Hook: algorithms whose buffers depend on n_envs check it here."""

    # -- logging -----------------------------------------------------------------------------------
    @property
    def logger(self) -> Any:
        """The logger (configured by ``learn()`` unless set with :meth:`set_logger`)."""
        if self._logger is None:
            from sbx_fast.common.utils import configure_logger

            self._logger = configure_logger(self.verbose, None, "", True)
        return self._logger

    def set_logger(self, logger: Any) -> None:
        """Use ``logger`` instead of the one ``learn()`` would configure.

        :param logger: a :class:`sbx_fast.common.logger.Logger`.
        """
        self._logger = logger
        self._custom_logger = True

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        self._current_progress_remaining = progress_remaining(num_timesteps, total_timesteps)

    def _record_rollout_and_time(self) -> None:
        """Record the rollout/* and time/* statistics both host drivers log (SB3's keys), then dump the logger."""
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed)
        if len(self.ep_info_buffer) > 0 and len(self.ep_info_buffer[0]) > 0:
            self.logger.record("rollout/ep_rew_mean", safe_mean([ep_info["r"] for ep_info in self.ep_info_buffer]))
            self.logger.record("rollout/ep_len_mean", safe_mean([ep_info["l"] for ep_info in self.ep_info_buffer]))
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        if len(self.ep_success_buffer) > 0:
            self.logger.record("rollout/success_rate", safe_mean(self.ep_success_buffer))
        if self._continuity is not None and self._continuity.count:
            self.logger.record("rollout/continuity_cost", self._continuity.mean())
        self.logger.dump(step=self.num_timesteps)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        if dones is None:
            dones = np.array([False] * len(infos))
        for idx, info in enumerate(infos):
            maybe_ep_info = info.get("episode")
            maybe_is_success = info.get("is_success")
            if maybe_ep_info is not None:
                self.ep_info_buffer.extend([maybe_ep_info])
            if maybe_is_success is not None and dones[idx]:
                self.ep_success_buffer.append(maybe_is_success)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> Any:
        from sbx_fast.common.callbacks import BaseCallback, CallbackList, ConvertCallback, ProgressBarCallback

        if isinstance(callback, list):
            callback = CallbackList(callback)
        elif callback is None:
            callback = CallbackList([])
        elif not isinstance(callback, BaseCallback):
            if not callable(callback):
                raise SbxFastInputError(f"callback must be a BaseCallback, a list of them, or a function, got {callback!r}")
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, ProgressBarCallback()])
        callback.init_callback(self)
        return callback

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        from sbx_fast.common.utils import configure_logger

        if not isinstance(total_timesteps, (int, np.integer)) or total_timesteps < 0:
            raise SbxFastInputError(f"total_timesteps must be an int >= 0, got {total_timesteps!r}")
        if self.env is None:
            raise SbxFastInputError(
                "This model has no environment: pass env= to load() or call model.set_env(env) before learn()"
            )
        self.start_time = time.time_ns()
        if self.ep_info_buffer is None or reset_num_timesteps:
            self.ep_info_buffer = deque(maxlen=self._stats_window_size)
            self.ep_success_buffer = deque(maxlen=self._stats_window_size)
        if self._continuity is None or reset_num_timesteps:
            self._continuity = make_tracker(self.action_space)
        if self.action_noise is not None:
            self.action_noise.reset()
        if reset_num_timesteps:
            self.num_timesteps = 0
            self._episode_num = 0
        else:
            total_timesteps += self.num_timesteps
        self._total_timesteps = int(total_timesteps)
        self._num_timesteps_at_start = self.num_timesteps
        if reset_num_timesteps or self._last_obs is None:
            self._last_obs = self.env.reset()
            self._last_episode_starts = np.ones((self.env.num_envs,), dtype=bool)
            if self._vec_normalize_env is not None:
                self._last_original_obs = self._vec_normalize_env.get_original_obs()
        if not self._custom_logger:
            self._logger = configure_logger(self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps)
        return self._total_timesteps, self._init_callback(callback, progress_bar)

    # -- acting ------------------------------------------------------------------------------------
    @abstractmethod
    def _predict_scaled(self, obs: Any, deterministic: bool) -> np.ndarray:
        """Actions in the policy's space ([-1, 1] for squashed policies) for a batch of observations."""

    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The policy's action for one observation or a batch of them.

        :param observation: one observation, or a batch with a leading n_env axis (a dict for Dict spaces).
        :param state: recurrent state (unused by MLP policies, returned as is).
        :param episode_start: episode starts (unused by MLP policies).
        :param deterministic: return the mode of the action distribution instead of a sample.
        :return: (actions in the env's bounds, the state).
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise SbxFastInputError(
                "You have passed a tuple to the predict() function instead of a Numpy array or a Dict. You are probably "
                "mixing Gym API with SB3 VecEnv API: `obs, info = env.reset()` (Gym) vs `obs = vec_env.reset()` (VecEnv)"
            )
        obs, vectorized = batch_observation(observation, self.observation_space)
        if (next(iter(obs.values())) if isinstance(obs, dict) else obs).shape[0] == 0:  # an empty batch, as SB3
            return np.zeros((0, *self.action_space.shape), self.action_space.dtype), state
        actions = np.asarray(self._predict_scaled(obs, deterministic)).reshape((-1, *self.action_space.shape))
        actions = self._to_env_actions(actions).astype(self.action_space.dtype, copy=False)
        if not vectorized:
            actions = actions.squeeze(axis=0)  # an ndarray (0-d for Discrete), not a numpy scalar, as SB3's
        return actions, state

    def _to_env_actions(self, actions: np.ndarray) -> np.ndarray:
        """The policy's actions in the env's bounds: squashed Box actions in [-1, 1] are rescaled to them."""
        return self.policy.unscale_action(actions) if isinstance(self.action_space, spaces.Box) else actions

    def export(self, path: str | pathlib.Path, format: str = "onnx", deterministic: bool = True, **kwargs: Any) -> Any:
        """Write the policy (raw observation -> env action) to a file that runs without JAX (sbx_fast.common.export).

        :param path: the file (".onnx" / ".npz" appended when it has no suffix); :return: the path written.
        :param format: "onnx" (any ONNX runtime) or "numpy" (run by ``sbx_fast.deploy.NumpyPolicy``).
        :param deterministic: the mode, as ``predict(deterministic=True)``; False: a sampling policy.
        :param kwargs: ``vec_normalize`` ("auto": the env's; None; or a VecNormalize), ``check`` (read it back).
        """
        from sbx_fast.common.export import export_policy

        return export_policy(self, path, format, deterministic, **kwargs)

    # -- parameters --------------------------------------------------------------------------------
    def get_parameters(self) -> dict[str, Any]:
        """:return: the whole state (parameters, optimizer states, targets, counters) as nested dicts of numpy arrays."""
        return jax.tree_util.tree_map(np.asarray, serialization.to_state_dict(self.state))

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, Any],
        exact_match: bool = True,
        device: str = "auto",
        allow_pickle: bool = False,
    ) -> None:
        """Replace the state with one from :meth:`get_parameters` or from a model file.

        A file's parameters are data (flax msgpack), checked against this model's (structure, shapes, dtypes)
        before anything is assigned; its other entries are not decoded at all.

        :param load_path_or_dict: a dict from ``get_parameters()`` or a path to a model file.
        :param exact_match: require the same entries and shapes (with False, missing entries keep their value).
        :param device: accepted for SB3 compatibility.
        :param allow_pickle: accepted for symmetry with :meth:`load`; never needed, since nothing is unpickled here.
        """
        from_file = not isinstance(load_path_or_dict, dict)
        params = read_parameters(load_path_or_dict, self.algo_name) if from_file else load_path_or_dict
        current = serialization.to_state_dict(self.state)
        if not exact_match:
            params = merge_parameters(current, params)
        check_same_structure(current, params, check_dtypes=from_file)
        restored = serialization.from_state_dict(self.state, params)
        self.state = jax.tree_util.tree_map(jnp.asarray, restored)

    # -- save / load -------------------------------------------------------------------------------
    def _excluded_save_params(self) -> list[str]:
        """Attributes never written to the data file (environments, buffers, compiled functions, the state)."""
        return [
            "env",
            "_vec_normalize_env",
            "replay_buffer",
            "_logger",
            "_custom_logger",
            "state",
            "_state",
            "_state_updates",
            "_fns",
            "policy",
            "_last_obs",
            "_last_original_obs",
            "_last_episode_starts",
            "ep_info_buffer",
            "ep_success_buffer",
            "_continuity",
            "actor",
            "critic",
            "lr_schedule",
            "_prefetched_action",
            "_sde_noise",
            "_driver",
        ]

    def save(
        self, path: str | pathlib.Path | io.BufferedIOBase, exclude: list[str] | None = None, include: list[str] | None = None
    ) -> None:
        """Save the model to a zip file, atomically (a crash never leaves a half-written file).

        :param path: file path (".zip" is appended if it has no suffix) or a binary file object.
        :param exclude: further attributes not to save.
        :param include: attributes to save although excluded by default.
        """
        excluded = set(self._excluded_save_params()) | set(exclude or [])
        excluded -= set(include or [])
        data = {key: value for key, value in self.__dict__.items() if key not in excluded and not key.startswith("_jit")}
        data["algo_name"] = self.algo_name
        save_to_zip_file(path, data, serialization.to_bytes(self.state), self._current_progress_remaining)

    @classmethod
    def load(
        cls: type[SelfBaseAlgorithm],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        allow_pickle: bool = False,
        **kwargs: Any,
    ) -> SelfBaseAlgorithm:
        """Load a model saved by :meth:`save`, decoding only data (see SECURITY.md).

        The file's algorithm, format version and parameters (structure, shapes and dtypes of the model its settings
        build) are checked before anything is assigned; entries the model does not use are ignored, not decoded.

        :param path: the model file.
        :param env: the env to train on next (its spaces must match); None to only predict.
        :param device: accepted for SB3 compatibility.
        :param custom_objects: attribute -> value replacing saved ones, which are then not decoded.
        :param print_system_info: print the system that saved the model.
        :param force_reset: reset the env at the next ``learn()``.
        :param allow_pickle: also decode the pickled entries of files written by sbx_fast 0.1. Unpickling runs code
            stored in the file: only for files you trust (without it, such a file is an error that says so).
        :param kwargs: attributes to override after loading (e.g. ``learning_starts=0``).
        :return: the model.
        """
        return load_model(cls, path, env, device, custom_objects, allow_pickle, print_system_info, force_reset, kwargs)


# SB3's module-level name for it
maybe_make_env = BaseAlgorithm._maybe_make_env
