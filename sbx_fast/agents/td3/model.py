"""The SB3-shaped TD3 class over :mod:`sbx_fast.agents.td3.core`."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from sbx_fast.agents.td3.core import TD3Config, TD3Functions, TD3State
from sbx_fast.common.bound_networks import BoundNetwork
from sbx_fast.common.errors import SbxFastInputError, is_int
from sbx_fast.common.off_policy_algorithm import OffPolicyAlgorithm
from sbx_fast.common.preprocessing import action_dim
from sbx_fast.common.signature import extends, keep_arguments
from sbx_fast.common.type_aliases import Schedule
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import DeterministicActor, OffPolicyNetSpec, make_optimizer, parse_off_policy_kwargs

# SB3's TD3Policy default ("from the original paper"), for both the actor and the critics.
DEFAULT_NET_ARCH = [400, 300]
# policy_kwargs of the SAC family's parser that SB3's TD3Policy does not take (TD3 has no gSDE).
_NOT_TD3_KWARGS = ("log_std_init", "use_expln", "full_std", "clip_mean", "use_sde", "sde_net_arch")
# Arguments of OffPolicyAlgorithm that SB3's TD3 does not take (it has no gSDE).
_NOT_TD3_ARGUMENTS = ("use_sde", "sde_sample_freq", "use_sde_at_warmup")


class TD3(OffPolicyAlgorithm):
    """Twin Delayed DDPG (TD3): deterministic actor, clipped double-Q critics, target policy smoothing, delayed
    policy updates.

    Paper: https://arxiv.org/abs/1802.09477. Same constructor, defaults and behaviour as
    ``stable_baselines3.TD3`` (plus ``n_envs`` for JAX envs); all gradient steps of a training phase run in one
    compiled call.

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations; images are flattened) or
        "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's); a JAX env is trained
        by the device driver (see ``n_envs``).
    :param learning_rate: learning rate of the actor's and the critics' Adam optimizers, a float or a schedule of
        progress_remaining (from 1 to 0).
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with uniform random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: soft update coefficient of the target networks ("Polyak update", between 0 and 1).
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or a tuple
        ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: the exploration noise (``NormalActionNoise``, ``OrnsteinUhlenbeckActionNoise``, in the
        policy's [-1, 1] space, then clipped), added to the deterministic action; None: no exploration beyond the
        warm-up's random actions (SB3's default too; the RL Zoo uses ``NormalActionNoise(0, 0.1)``).
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer); chosen from the
        observation space and ``n_steps`` if None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer (needs
        ``replay_buffer_kwargs=dict(handle_timeout_termination=False)``).
    :param n_steps: length of the n-step return (1: standard one-step targets); with ``replay_buffer_class=None``
        only.
    :param policy_delay: the actor and the target networks are updated once every ``policy_delay`` critic updates
        (counted over all updates, 1-based, as SB3's ``_n_updates``).
    :param target_policy_noise: standard deviation of the Gaussian noise added to the target policy's actions
        (smoothing noise).
    :param target_noise_clip: limit for the absolute value of the target policy smoothing noise.
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options, as SB3's TD3Policy: net_arch (default [400, 300]; a list, or
        dict(pi=..., qf=...)), activation_fn (ReLU), n_critics (2), optimizer_class (Adam), optimizer_kwargs,
        normalize_images; and sbx_fast's dtype ("bfloat16" for bf16 matmuls).
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.drivers.device_off_policy`, which takes no ``action_noise``);
        None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "TD3"
    state: TD3State

    @extends(OffPolicyAlgorithm.__init__, hide=(*OffPolicyAlgorithm.internal_arguments, *_NOT_TD3_ARGUMENTS))
    def __init__(
        self,
        *,
        learning_rate: float | Schedule = 1e-3,
        train_freq: int | tuple[int, str] = 1,
        policy_delay: int = 2,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments = dict(locals())
        super().__init__(learning_rate=learning_rate, train_freq=train_freq, **kwargs)
        keep_arguments(self, arguments, "learning_rate", "train_freq")
        self._check_td3_hyperparameters()
        if _init_setup_model:
            self._setup_model()

    def _check_td3_hyperparameters(self) -> None:
        delay = self.policy_delay
        if not is_int(delay) or delay < 1:
            raise SbxFastInputError(f"policy_delay must be an int >= 1, got {delay!r}")
        for name in ("target_policy_noise", "target_noise_clip"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise SbxFastInputError(f"{name} must be a float >= 0, got {value!r}")
            if not (np.isfinite(value) and value >= 0):
                raise SbxFastInputError(f"{name} must be a float >= 0, got {value!r}")

    # -- hooks of OffPolicyAlgorithm --------------------------------------------------------------
    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        kwargs = dict(self.policy_kwargs)
        foreign = sorted(key for key in _NOT_TD3_KWARGS if key in kwargs)
        if foreign:
            raise SbxFastInputError(
                f"Unsupported policy_kwargs for {self.algo_name}: {foreign} (gSDE options; {self.algo_name} has no gSDE)"
            )
        kwargs.setdefault("net_arch", list(DEFAULT_NET_ARCH))
        return parse_off_policy_kwargs(kwargs)

    def _function_kwargs(self, spec: OffPolicyNetSpec) -> dict[str, Any]:
        """The fields of :class:`TD3Functions`."""
        lr0 = self.lr_schedule(1.0)
        return dict(
            observation_space=self.observation_space,
            normalize_images=spec.normalize_images,
            actor=DeterministicActor(spec.pi_arch, action_dim(self.action_space), spec.activation_fn, spec.dtype),
            critic=QEnsemble(spec.qf_arch, spec.activation_fn, dtype=spec.dtype, n_critics=spec.n_critics),
            actor_tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, lr0),
            critic_tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, lr0),
            config=TD3Config(
                tau=float(self.tau),
                policy_delay=int(self.policy_delay),
                target_policy_noise=float(self.target_policy_noise),
                target_noise_clip=float(self.target_noise_clip),
            ),
        )

    def _build_functions(self, spec: OffPolicyNetSpec) -> TD3Functions:
        return TD3Functions(**self._function_kwargs(spec))

    def _actor_params(self) -> Any:
        return self._fns.actor_variables(self.state)

    def _create_aliases(self) -> None:
        super()._create_aliases()
        # SB3's names of the target networks too (model.actor_target(obs), model.critic_target(obs, actions)).
        self.actor_target = BoundNetwork(self._fns.actor, lambda: self.state.actor_target)
        self.critic_target = BoundNetwork(self._fns.critic, lambda: self.state.critic_target)
        self.policy.actor_target, self.policy.critic_target = self.actor_target, self.critic_target

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor_target", "critic_target"]
