"""The SB3-shaped DQN class over :mod:`sbx_fast.agents.dqn.core`.

What the shell adds to the compiled update, as SB3's ``DQN`` does: the linear exploration schedule and the
epsilon-greedy ``predict``, and the target network's update every ``target_update_interval`` env steps in
``_on_step``. That update runs on the host between env steps, as one small compiled call on the state's flat
buffers; with ``tau=1`` (a copy, SB3's default) it is skipped when the target already equals the Q-network (no
gradient step since the last copy), which leaves one copy per rollout where SB3 makes many identical ones.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import jax
import numpy as np
from gymnasium import spaces

from sbx_fast.agents.dqn.core import DQNConfig, DQNFunctions, DQNState
from sbx_fast.common.bound_networks import BoundNetwork, Policy
from sbx_fast.common.errors import SbxFastInputError, check, is_int
from sbx_fast.common.flat_state import flatten, unflatten
from sbx_fast.common.off_policy_algorithm import OffPolicyAlgorithm
from sbx_fast.common.signature import extends, keep_arguments
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.common.utils import LinearSchedule
from sbx_fast.common.vec_env.vec_transpose import maybe_transpose_env
from sbx_fast.envs.batched import BatchedJaxEnv, is_jax_env
from sbx_fast.nets.cnn import cnn_extractor
from sbx_fast.nets.mlp import DiscreteQNetwork
from sbx_fast.nets.policies import OffPolicyNetSpec, make_optimizer, parse_off_policy_kwargs

__all__ = ["DQN", "DQNPolicy", "parse_dqn_policy_kwargs"]

# Arguments of the base classes that SB3's DQN does not take (no action noise, no gSDE; no device driver, no n_envs).
_NOT_DQN_ARGUMENTS = ("action_noise", "use_sde", "sde_sample_freq", "use_sde_at_warmup", "n_envs")
# SB3's DQNPolicy arguments (features extractors: the flattening ones only), and sbx_fast's dtype.
_DQN_POLICY_KWARGS = frozenset(
    {
        "net_arch",
        "activation_fn",
        "features_extractor_class",
        "features_extractor_kwargs",
        "normalize_images",
        "optimizer_class",
        "optimizer_kwargs",
        "dtype",
    }
)


def parse_dqn_policy_kwargs(policy_kwargs: dict[str, Any] | None) -> OffPolicyNetSpec:
    """SB3's DQN ``policy_kwargs``: net_arch a list (default [64, 64]), activation_fn, normalize_images,
    optimizer_class, optimizer_kwargs (and sbx_fast's dtype). The Q-network's layers are ``spec.qf_arch``.

    :param policy_kwargs: the user's dict.
    :return: the parsed specification.
    """
    kwargs = dict(policy_kwargs or {})
    unknown = set(kwargs) - _DQN_POLICY_KWARGS
    if unknown:
        raise SbxFastInputError(f"Unsupported policy_kwargs for DQN: {sorted(unknown)} (known: {sorted(_DQN_POLICY_KWARGS)})")
    net_arch = kwargs.pop("net_arch", None)
    if net_arch is None:
        net_arch = [64, 64]
    if not isinstance(net_arch, (list, tuple)):
        raise SbxFastInputError(f"DQN's net_arch must be a list of layer sizes (the Q-network's), got {net_arch!r}")
    return parse_off_policy_kwargs({**kwargs, "net_arch": list(net_arch)})


class DQNPolicy(Policy):
    """What SB3 calls ``model.policy`` for DQN: ``q_net`` and ``q_net_target`` bound to the current parameters.

    :param model: the DQN model.
    """

    def __init__(self, model: DQN) -> None:
        super().__init__(model)
        self.squash_output = False
        self.q_net = BoundNetwork(model._fns.q_net, lambda: model.state.q_net.params)
        self.q_net_target = BoundNetwork(model._fns.q_net, lambda: model.state.q_net_target)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False):
        """The greedy action, deterministic or not (SB3's ``DQNPolicy``: epsilon-greedy is ``model.predict``'s)."""
        return self._model.predict(observation, state, episode_start, deterministic=True)

    def __repr__(self) -> str:
        return f"DQNPolicy(q_net={self.q_net!r}, q_net_target={self.q_net_target!r})"


class DQN(OffPolicyAlgorithm):
    """Deep Q-Network (DQN).

    Paper: https://arxiv.org/abs/1312.5602, https://www.nature.com/articles/nature14236. Same constructor,
    defaults and behaviour as ``stable_baselines3.DQN`` (default hyperparameters from the Nature paper, except the
    optimizer and learning rate); the update is a compiled JAX function and all gradient steps of a training phase
    run in one call. Discrete action spaces only; gymnasium envs and VecEnvs only (no device driver).

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations) or
        "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's).
    :param learning_rate: learning rate, a float or a schedule of progress_remaining (1 at the start, 0 at the end).
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with uniform random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1); 1 (default) copies the Q-network.
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or a tuple
        ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer); chosen from the
        observation space and ``n_steps`` if None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer (needs
        ``replay_buffer_kwargs=dict(handle_timeout_termination=False)``).
    :param n_steps: length of the n-step return (1: one-step targets); the target's discount is then gamma^k.
    :param target_update_interval: update the target network every this many environment steps (over all envs:
        every ``max(target_update_interval // n_envs, 1)`` vec-env steps, as SB3 counts them).
    :param exploration_fraction: fraction of the whole training over which the exploration rate is reduced.
    :param exploration_initial_eps: initial probability of a random action.
    :param exploration_final_eps: final probability of a random action.
    :param max_grad_norm: the maximum global norm of the gradient (clipped as ``torch.nn.utils.clip_grad_norm_``).
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options, as SB3's DQNPolicy: net_arch (a list, default [64, 64]), activation_fn
        (ReLU), optimizer_class (Adam), optimizer_kwargs, normalize_images; and sbx_fast's dtype ("bfloat16" for bf16
        matmuls).
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys, the random actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "DQN"
    policy_aliases: ClassVar[dict[str, str]] = {**OffPolicyAlgorithm.policy_aliases, "CnnPolicy": "CnnPolicy"}
    state: DQNState
    policy: DQNPolicy
    exploration_schedule: Schedule

    @extends(OffPolicyAlgorithm.__init__, hide=(*OffPolicyAlgorithm.internal_arguments, *_NOT_DQN_ARGUMENTS))
    def __init__(
        self,
        *,
        learning_rate: float | Schedule = 1e-4,
        batch_size: int = 32,
        tau: float = 1.0,
        train_freq: int | tuple[int, str] = 4,
        target_update_interval: int = 10000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments = dict(locals())
        inherited = dict(learning_rate=learning_rate, batch_size=batch_size, tau=tau, train_freq=train_freq)
        super().__init__(supported_action_spaces=(spaces.Discrete,), **inherited, **kwargs)
        keep_arguments(self, arguments, *inherited)
        # Vec-env steps so far, for the target update's clock (SB3's name).
        self._n_calls = 0
        # "epsilon" of the epsilon-greedy exploration, set by each _on_step.
        self.exploration_rate = 0.0
        self._check_dqn_hyperparameters()
        if _init_setup_model:
            self._setup_model()

    def _check_dqn_hyperparameters(self) -> None:
        interval = self.target_update_interval
        check(
            is_int(interval) and interval >= 1,
            f"target_update_interval must be an int >= 1 (env steps), got {interval!r}",
        )
        for name in ("exploration_initial_eps", "exploration_final_eps"):
            value = getattr(self, name)
            check(0.0 <= float(value) <= 1.0, f"{name} is a probability in [0, 1], got {value!r}")
        check(float(self.exploration_fraction) >= 0.0, f"exploration_fraction must be >= 0, got {self.exploration_fraction!r}")
        check(float(self.max_grad_norm) > 0.0, f"max_grad_norm must be > 0, got {self.max_grad_norm!r}")

    # -- environments: the host driver only ----------------------------------------------------------
    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True, n_envs: int | None = None) -> Any:
        if is_jax_env(env) or isinstance(env, BatchedJaxEnv) or n_envs is not None:
            raise SbxFastInputError(
                "DQN trains on gymnasium envs and VecEnvs only, not on a JAX env: the device driver has no epsilon-greedy "
                "exploration and no target update every target_update_interval env steps. Wrap the task as a gymnasium "
                "env (or a VecEnv) with a Discrete action space."
            )
        return maybe_transpose_env(OffPolicyAlgorithm._wrap_env(env, verbose, monitor_wrapper, n_envs), verbose)

    # -- hooks of OffPolicyAlgorithm ------------------------------------------------------------------
    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_dqn_policy_kwargs(self.policy_kwargs)

    def _build_functions(self, spec: OffPolicyNetSpec) -> DQNFunctions:
        return DQNFunctions(
            observation_space=self.observation_space,
            normalize_images=spec.normalize_images,
            q_net=DiscreteQNetwork(
                spec.qf_arch,
                int(self.action_space.n),
                spec.activation_fn,
                spec.dtype,
                cnn_extractor(
                    self.policy_alias, self.observation_space, spec.normalize_images, self.policy_kwargs, spec.dtype
                ),
            ),
            tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, self.lr_schedule(1.0)),
            config=DQNConfig(max_grad_norm=float(self.max_grad_norm), action_start=int(self.action_space.start)),
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        fns = self._fns

        def target_update(spec: Any, flat_state: tuple[jax.Array, ...], tau: jax.Array) -> tuple[jax.Array, ...]:
            return flatten(fns.target_update(unflatten(flat_state, spec), tau), spec)

        self._jit_target_update = jax.jit(target_update, static_argnums=0, donate_argnums=1)
        self._target_synced: tuple[Any, int] | None = None  # (state holder, _n_updates) of the last copy
        if self.n_envs > 1 and self.n_envs > self.target_update_interval:
            warnings.warn(
                "The number of environments used is greater than the target network "
                f"update interval ({self.n_envs} > {self.target_update_interval}), "
                "therefore the target network will be updated after each call to env.step() "
                f"which corresponds to {self.n_envs} steps.",
                stacklevel=2,
            )

    def _create_aliases(self) -> None:
        """``model.q_net`` and ``model.q_net_target`` (and on ``model.policy``), as SB3's DQN names them."""
        self.policy = DQNPolicy(self)
        self.q_net, self.q_net_target = self.policy.q_net, self.policy.q_net_target

    def _actor_params(self) -> Any:
        return self._fns.actor_variables(self.state)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "q_net", "q_net_target", "_target_synced"]

    # -- the target network ---------------------------------------------------------------------------
    def _update_target(self) -> None:
        """target <- tau * Q + (1 - tau) * target, on the state's flat buffers (SB3's ``polyak_update``); a copy
        (tau 1) onto a target that already equals the Q-network is skipped."""
        tau = float(self.tau)
        synced = self._target_synced
        if tau == 1.0 and synced is not None and synced[0] is self._state and synced[1] == self._n_updates:
            return
        flat_state, spec = self._state.flat()
        self._state.set_flat(self._jit_target_update(spec, flat_state, np.float32(tau)), spec)
        self._target_synced = (self._state, self._n_updates) if tau == 1.0 else None

    def _on_step(self) -> None:
        """After each vec-env step (SB3's ``DQN._on_step``): the target update every
        ``max(target_update_interval // n_envs, 1)`` calls, and the exploration rate of the new progress."""
        self._n_calls += 1
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            self._update_target()
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    # -- acting ---------------------------------------------------------------------------------------
    def _random_actions(self, n_batch: int | None) -> np.ndarray:
        """Uniform random actions from the action space: a batch of ``n_batch``, or one (None)."""
        if n_batch is None:
            return np.array(self.action_space.sample())
        return np.array([self.action_space.sample() for _ in range(n_batch)])

    def _predict_scaled(self, obs: Any, deterministic: bool) -> np.ndarray:
        """``predict``'s actions: the greedy ones, or with probability ``exploration_rate`` (unless deterministic)
        random ones, one draw for the whole batch, as SB3's ``DQN.predict``.

        :param obs: a batch of observations (storage dtype).
        :param deterministic: the greedy actions, never random ones.
        :return: actions, shape (batch,).
        """
        if not deterministic and np.random.rand() < self.exploration_rate:
            return self._random_actions(jax.tree_util.tree_leaves(obs)[0].shape[0])
        return super()._predict_scaled(obs, True)

    def _exploration_action(self, prefetched: Any, n_envs: int) -> np.ndarray:
        """``predict(deterministic=False)`` on the envs' observations; its greedy branch takes the action that the last
        training call drew for them (``prefetched``) when there is one."""
        if prefetched is None:
            return self.predict(self._last_obs, deterministic=False)[0]
        if np.random.rand() < self.exploration_rate:
            return self._random_actions(n_envs)
        return super()._exploration_action(prefetched, n_envs).astype(self.action_space.dtype)
