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
from sbx_fast.nets.mlp import DROPOUT_RNGS
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs


class DroQ(SAC):
    """DroQ: SAC with dropout and layer-normalized critics, at 20 gradient steps per env step.

    Paper: https://arxiv.org/abs/2110.02034. The constructor is SAC's (SB3's arguments, plus
    ``policy_delay``), with the paper's UTD-20 defaults ``gradient_steps=20`` and ``policy_delay=20``, and
    ``actor_q_reduction``. SBX's equivalent configuration is
    ``SAC(..., gradient_steps=20, policy_delay=20, policy_kwargs=dict(dropout_rate=0.01, layer_norm=True))``
    with a min in the actor loss.

    The arguments are SAC's (see :class:`sbx_fast.SAC`); DroQ adds or changes:

    :param gradient_steps: gradient steps after each rollout (default 20: the update-to-data ratio);
        -1 means as many as env steps collected.
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates (default 20).
    :param actor_q_reduction: how the actor loss combines the critics: "mean" (default, the paper) or
        "min" (SAC's and SBX's DroQ configuration).
    :param policy_kwargs: network options: those of SAC plus dropout_rate (0.01), layer_norm (True) and
        dropout_rng ("hash" or "threefry": how the dropout masks are drawn). With "SimbaPolicy" the dropout follows
        each residual block and layer normalisation is always on, as in SBX's SimbaPolicy.
    """

    algo_name: ClassVar[str] = "DroQ"

    @extends(SAC.__init__)
    def __init__(
        self, *, gradient_steps: int = 20, policy_delay: int = 20, actor_q_reduction: str = "mean", **kwargs: Any
    ) -> None:
        if actor_q_reduction not in ACTOR_Q_REDUCTIONS:
            raise SbxFastInputError(f"actor_q_reduction must be one of {ACTOR_Q_REDUCTIONS}, got {actor_q_reduction!r}")
        self.actor_q_reduction = actor_q_reduction  # before SAC's __init__ builds the networks
        super().__init__(gradient_steps=gradient_steps, policy_delay=policy_delay, **kwargs)

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_off_policy_kwargs(
            self._policy_kwargs_with_defaults(), extra_keys=("dropout_rate", "layer_norm", "dropout_rng"), use_sde=self.use_sde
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
        kwargs["critic"] = self._critic_network(
            spec, use_layer_norm=bool(layer_norm), dropout_rate=dropout_rate, dropout_rng=dropout_rng
        )
        return DroQFunctions(**kwargs, actor_q_reduction=getattr(self, "actor_q_reduction", "mean"))
