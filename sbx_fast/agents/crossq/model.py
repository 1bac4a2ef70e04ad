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
from sbx_fast.common.type_aliases import Schedule
from sbx_fast.nets.batch_renorm import BRNOptions, BRNQEnsemble, BRNSquashedGaussianActor
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs
from sbx_fast.nets.simba import SimbaActor, SimbaQEnsemble, check_simba_arch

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

    The arguments are SAC's (see :class:`sbx_fast.SAC`) without ``tau`` and ``target_update_interval`` (no target
    networks); CrossQ changes:

    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param batch_size: minibatch size of each gradient step (the critics see twice as many rows).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates (default 3).
    :param policy_kwargs: network options: those of SAC (net_arch default dict(pi=[256, 256], qf=[1024, 1024]);
        optimizer_kwargs default betas (0.5, 0.999) for Adam/AdamW) plus sb3-contrib's batch_norm (True),
        batch_norm_momentum (0.01), batch_norm_eps (0.001), renorm_warmup_steps (100 000), and
        actor_batch_norm (None: as batch_norm; False keeps BatchRenorm in the critics only). With "SimbaPolicy"
        (SBX's), residual blocks whose normalisation is BatchRenorm (also on the input), AdamW by default.
    """

    algo_name: ClassVar[str] = "CrossQ"
    state: CrossQState

    @extends(SAC.__init__, hide=("tau", "target_update_interval"))
    def __init__(self, *, learning_rate: float | Schedule = 1e-3, policy_delay: int = 3, **kwargs: Any) -> None:
        # No target networks: tau = 1 (as sb3-contrib passes it), so the "target" is the critic itself.
        super().__init__(learning_rate=learning_rate, policy_delay=policy_delay, tau=1.0, **kwargs)

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        kwargs = self._policy_kwargs_with_defaults()
        if kwargs.get("net_arch") is None:
            kwargs["net_arch"] = {"pi": [256, 256], "qf": [1024, 1024]}
        spec = parse_off_policy_kwargs(kwargs, extra_keys=_BN_KEYS, use_sde=self.use_sde)
        if kwargs.get("optimizer_kwargs") is None and _is_adam(spec.optimizer_class):
            # sb3-contrib: beta1 = 0.5 as in the original CrossQ, unless the user passes optimizer_kwargs.
            torch_style = isinstance(spec.optimizer_class, type)
            spec = dataclasses.replace(spec, optimizer_kwargs={"betas": (0.5, 0.999)} if torch_style else {"b1": 0.5})
        return spec

    def _batch_renorm_options(self, spec: OffPolicyNetSpec) -> tuple[bool, bool, BRNOptions]:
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
        return batch_norm, actor_batch_norm, BRNOptions(momentum=1.0 - momentum, epsilon=eps, warmup_steps=warmup)

    def _build_functions(self, spec: OffPolicyNetSpec) -> CrossQFunctions:
        batch_norm, actor_batch_norm, options = self._batch_renorm_options(spec)
        kwargs = self._function_kwargs(spec)
        n_actions = action_dim(self.action_space)
        if self._simba():
            # SBX's SimbaCrossQPolicy: BatchRenorm in place of every layer norm, and on the input; without batch_norm
            # (actor_batch_norm) that network keeps SimBa's layer normalisation.
            actor_class, critic_class = SimbaActor, SimbaQEnsemble
            pi_arch, qf_arch = check_simba_arch(spec.pi_arch, "pi"), check_simba_arch(spec.qf_arch, "qf")
        else:
            actor_class, critic_class, pi_arch, qf_arch = BRNSquashedGaussianActor, BRNQEnsemble, spec.pi_arch, spec.qf_arch
        kwargs["actor"] = actor_class(
            pi_arch,
            n_actions,
            spec.activation_fn,
            dtype=spec.dtype,
            brn=options if actor_batch_norm else None,
            **spec.actor_sde_kwargs(),
        )
        critic_brn = options if batch_norm else None
        kwargs["critic"] = critic_class(
            qf_arch, spec.activation_fn, brn=critic_brn, dtype=spec.dtype, n_critics=spec.n_critics
        )
        return CrossQFunctions(**kwargs)

    def _critic_params(self) -> Any:
        return self._fns.critic_variables(self.state)
