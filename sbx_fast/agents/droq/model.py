"""The SB3-shaped DROQ class over :mod:`sbx_fast.agents.droq.core`."""

from __future__ import annotations

from typing import Any, ClassVar

from sbx_fast.agents.droq.core import (
    ACTOR_Q_REDUCTIONS,
    DroQFunctions,
)
from sbx_fast.agents.sac.model import SAC
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.signature import extends
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.nets.mlp import DROPOUT_RNGS, QEnsemble
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs


class DroQ(SAC):
    """DroQ: SAC with dropout and layer-normalized critics, at 20 gradient steps per env step.

    Paper: https://arxiv.org/abs/2110.02034. The constructor is SAC's (SB3's arguments, plus
    ``policy_delay``), with the paper's UTD-20 defaults ``gradient_steps=20`` and ``policy_delay=20``, and
    ``actor_q_reduction``. SBX's equivalent configuration is
    ``SAC(..., gradient_steps=20, policy_delay=20, policy_kwargs=dict(dropout_rate=0.01, layer_norm=True))``
    with a min in the actor loss.

    :param policy: "MlpPolicy" or "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv.
    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: soft update coefficient of the target networks.
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout (default 20: the update-to-data ratio);
        -1 means as many as env steps collected.
    :param action_noise: action noise for exploration (usually None).
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer), or None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer.
    :param n_steps: length of the n-step return (1: one-step targets).
    :param ent_coef: entropy coefficient: "auto", "auto_<init>" or a fixed float.
    :param target_update_interval: update the target networks every this many gradient steps.
    :param target_entropy: target entropy when learning alpha; "auto" means -prod(action_space.shape).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates (default 20).
    :param actor_q_reduction: how the actor loss combines the critics: "mean" (default, the paper) or
        "min" (SAC's and SBX's DroQ configuration).
    :param use_sde: generalized State-Dependent Exploration (gSDE) instead of unstructured noise (see :class:`SAC`).
    :param sde_sample_freq: resample the gSDE exploration matrix every n steps (-1: only at the start of each rollout).
    :param use_sde_at_warmup: use gSDE instead of uniform random actions during warm-up.
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs, or None.
    :param policy_kwargs: network options: those of SAC plus dropout_rate (0.01), layer_norm (True) and
        dropout_rng ("hash" or "threefry": how the dropout masks are drawn).
    :param verbose: 0 no output, 1 info, 2 debug.
    :param seed: seed of the PRNG keys (dropout masks included), the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device.
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.drivers.device_off_policy`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "DroQ"

    @extends(SAC.__init__)
    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        *,
        gradient_steps: int = 20,
        policy_delay: int = 20,
        actor_q_reduction: str = "mean",
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            gradient_steps=gradient_steps,
            policy_delay=policy_delay,
            _init_setup_model=False,
            **kwargs,
        )
        if actor_q_reduction not in ACTOR_Q_REDUCTIONS:
            raise SbxFastInputError(f"actor_q_reduction must be one of {ACTOR_Q_REDUCTIONS}, got {actor_q_reduction!r}")
        self.actor_q_reduction = actor_q_reduction
        if _init_setup_model:
            self._setup_model()

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_off_policy_kwargs(
            self.policy_kwargs, extra_keys=("dropout_rate", "layer_norm", "dropout_rng"), use_sde=self.use_sde
        )

    def _build_functions(self, spec: OffPolicyNetSpec) -> DroQFunctions:
        dropout_rate = spec.extra.get("dropout_rate", 0.01)
        layer_norm = spec.extra.get("layer_norm", True)
        dropout_rng = spec.extra.get("dropout_rng", "hash")
        try:
            dropout_rate = float(dropout_rate)
        except (TypeError, ValueError) as e:
            raise SbxFastInputError(f"policy_kwargs dropout_rate must be a float in [0, 1), got {dropout_rate!r}") from e
        if not 0.0 <= dropout_rate < 1.0:
            raise SbxFastInputError(f"policy_kwargs dropout_rate must be in [0, 1), got {dropout_rate!r}")
        if dropout_rng not in DROPOUT_RNGS:
            raise SbxFastInputError(f"policy_kwargs dropout_rng must be one of {DROPOUT_RNGS}, got {dropout_rng!r}")
        kwargs = self._function_kwargs(spec)
        kwargs["critic"] = QEnsemble(
            spec.qf_arch,
            spec.n_critics,
            spec.activation_fn,
            use_layer_norm=bool(layer_norm),
            dropout_rate=dropout_rate,
            dtype=spec.dtype,
            dropout_rng=dropout_rng,
        )
        return DroQFunctions(**kwargs, actor_q_reduction=getattr(self, "actor_q_reduction", "mean"))
