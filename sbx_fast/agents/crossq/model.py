"""The SB3-shaped CROSSQ class over :mod:`sbx_fast.agents.crossq.core`."""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any, ClassVar

import optax

from sbx_fast.agents.crossq.core import (
    CrossQFunctions,
    CrossQState,
)
from sbx_fast.agents.sac.model import SAC
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.preprocessing import action_dim
from sbx_fast.common.signature import extends
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.nets.batch_renorm import BRNQEnsemble, BRNSquashedGaussianActor
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs

# ---------------------------------------------------------------------------------------------
# The SB3-shaped shell
# ---------------------------------------------------------------------------------------------

_BN_KEYS = ("batch_norm", "batch_norm_momentum", "batch_norm_eps", "renorm_warmup_steps", "actor_batch_norm")


def _is_adam(optimizer_class: Any) -> bool:
    if optimizer_class in (optax.adam, optax.adamw):
        return True
    return isinstance(optimizer_class, type) and optimizer_class.__name__ in ("Adam", "AdamW")


class CrossQ(SAC):
    """CrossQ: SAC with Batch Renormalization in the critics (and the actor), no target networks, and a joint
    forward pass of current and next states.

    Paper: https://openreview.net/forum?id=PczQtTsTIX. Same constructor, defaults and behaviour as
    ``sb3_contrib.CrossQ``: learning_rate 1e-3, policy_delay 3, Adam with beta1 = 0.5, critic [1024, 1024],
    actor [256, 256], BatchRenorm momentum 0.01 (sb3-contrib's convention: the weight of the new batch),
    epsilon 0.001 and 100 000 warm-up steps.

    :param policy: "MlpPolicy" or "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv.
    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step (the critics see twice as many rows).
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: action noise for exploration (usually None).
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer), or None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer.
    :param n_steps: length of the n-step return (1: one-step targets).
    :param ent_coef: entropy coefficient: "auto", "auto_<init>" or a fixed float.
    :param target_entropy: target entropy when learning alpha; "auto" means -prod(action_space.shape).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates (default 3).
    :param use_sde: generalized State-Dependent Exploration (gSDE) instead of unstructured noise (see :class:`SAC`).
    :param sde_sample_freq: resample the gSDE exploration matrix every n steps (-1: only at the start of each rollout).
    :param use_sde_at_warmup: use gSDE instead of uniform random actions during warm-up.
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs, or None.
    :param policy_kwargs: network options: those of SAC (net_arch default dict(pi=[256, 256], qf=[1024, 1024]);
        optimizer_kwargs default betas (0.5, 0.999) for Adam/AdamW) plus sb3-contrib's batch_norm (True),
        batch_norm_momentum (0.01), batch_norm_eps (0.001), renorm_warmup_steps (100 000), and
        actor_batch_norm (None: as batch_norm; False keeps BatchRenorm in the critics only).
    :param verbose: 0 no output, 1 info, 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device.
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.drivers.device_off_policy`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    policy_aliases: ClassVar[dict[str, str]] = {"MlpPolicy": "MlpPolicy", "MultiInputPolicy": "MultiInputPolicy"}
    algo_name: ClassVar[str] = "CrossQ"
    state: CrossQState

    @extends(SAC.__init__, hide=("tau", "target_update_interval"))
    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-3,
        *,
        policy_delay: int = 3,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        # No target networks: tau = 1 (as sb3-contrib passes it), so the "target" is the critic itself.
        super().__init__(policy, env, learning_rate, tau=1.0, policy_delay=policy_delay, _init_setup_model=False, **kwargs)
        if _init_setup_model:
            self._setup_model()

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        kwargs = dict(self.policy_kwargs)
        if kwargs.get("net_arch") is None:
            kwargs["net_arch"] = {"pi": [256, 256], "qf": [1024, 1024]}
        spec = parse_off_policy_kwargs(kwargs, extra_keys=_BN_KEYS, use_sde=self.use_sde)
        if kwargs.get("optimizer_kwargs") is None and _is_adam(spec.optimizer_class):
            # sb3-contrib: beta1 = 0.5 as in the original CrossQ, unless the user passes optimizer_kwargs.
            torch_style = isinstance(spec.optimizer_class, type)
            spec = dataclasses.replace(spec, optimizer_kwargs={"betas": (0.5, 0.999)} if torch_style else {"b1": 0.5})
        return spec

    def _batch_renorm_options(self, spec: OffPolicyNetSpec) -> tuple[bool, bool, dict[str, Any]]:
        extra = spec.extra
        batch_norm = bool(extra.get("batch_norm", True))
        actor_batch_norm = extra.get("actor_batch_norm")
        actor_batch_norm = batch_norm if actor_batch_norm is None else bool(actor_batch_norm)
        momentum = float(extra.get("batch_norm_momentum", 0.01))
        eps = float(extra.get("batch_norm_eps", 0.001))
        warmup = extra.get("renorm_warmup_steps", 100_000)
        if not 0.0 < momentum <= 1.0:
            raise SbxFastInputError(f"policy_kwargs batch_norm_momentum must be in (0, 1], got {momentum!r}")
        if momentum > 0.5:
            warnings.warn(
                f"batch_norm_momentum={momentum} weighs each new batch by {momentum} (sb3-contrib's and PyTorch's convention, "
                "default 0.01); flax's and SBX's momentum 0.99 is batch_norm_momentum=0.01 here",
                stacklevel=3,
            )
        if not eps > 0.0:
            raise SbxFastInputError(f"policy_kwargs batch_norm_eps must be > 0, got {eps!r}")
        if not isinstance(warmup, int) or isinstance(warmup, bool) or warmup < 0:
            raise SbxFastInputError(f"policy_kwargs renorm_warmup_steps must be an int >= 0, got {warmup!r}")
        return batch_norm, actor_batch_norm, dict(momentum=1.0 - momentum, epsilon=eps, warmup_steps=warmup)

    def _build_functions(self, spec: OffPolicyNetSpec) -> CrossQFunctions:
        batch_norm, actor_batch_norm, brn = self._batch_renorm_options(spec)
        kwargs = self._function_kwargs(spec)
        n_actions = action_dim(self.action_space)
        kwargs["actor"] = BRNSquashedGaussianActor(
            spec.pi_arch,
            n_actions,
            spec.activation_fn,
            batch_norm=actor_batch_norm,
            dtype=spec.dtype,
            **brn,
            **spec.actor_sde_kwargs(),
        )
        kwargs["critic"] = BRNQEnsemble(
            spec.qf_arch, spec.n_critics, spec.activation_fn, batch_norm=batch_norm, dtype=spec.dtype, **brn
        )
        return CrossQFunctions(**kwargs)

    def _critic_params(self) -> Any:
        return self._fns.critic_variables(self.state)
