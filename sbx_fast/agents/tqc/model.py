"""The SB3-shaped TQC class over :mod:`sbx_fast.agents.tqc.core`."""

from __future__ import annotations

from typing import Any, ClassVar

from sbx_fast.agents.sac.model import SAC
from sbx_fast.agents.tqc.core import (
    TQCFunctions,
)
from sbx_fast.common.errors import SbxFastInputError, is_int
from sbx_fast.common.signature import extends
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs

# ---------------------------------------------------------------------------------------------
# The SB3-shaped shell
# ---------------------------------------------------------------------------------------------


class TQC(SAC):
    """Truncated Quantile Critics (TQC): SAC with distributional critics whose largest target quantiles are dropped.

    Paper: https://arxiv.org/abs/2005.04269. Same constructor, defaults and behaviour as
    ``sb3_contrib.TQC`` (plus ``policy_delay``, as in SBX's TQC); the update is one compiled JAX function.

    The arguments are SAC's (see :class:`sbx_fast.SAC`, with the same defaults); TQC adds or changes:

    :param top_quantiles_to_drop_per_net: how many of the largest target quantiles to drop per critic
        (``top_quantiles_to_drop_per_net * n_critics`` of the pooled ``n_quantiles * n_critics``).
    :param policy_kwargs: network options: those of SAC plus n_quantiles (25, quantiles per critic) and
        n_critics (2).
    """

    algo_name: ClassVar[str] = "TQC"

    @extends(SAC.__init__)
    def __init__(self, *, top_quantiles_to_drop_per_net: int = 2, **kwargs: Any) -> None:
        self.top_quantiles_to_drop_per_net = top_quantiles_to_drop_per_net  # before SAC's __init__ builds the networks
        super().__init__(**kwargs)

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_off_policy_kwargs(self._policy_kwargs_with_defaults(), extra_keys=("n_quantiles",), use_sde=self.use_sde)

    def _build_functions(self, spec: OffPolicyNetSpec) -> TQCFunctions:
        n_quantiles = spec.extra.get("n_quantiles", 25)
        if not is_int(n_quantiles) or n_quantiles < 1:
            raise SbxFastInputError(f"policy_kwargs n_quantiles must be an int >= 1, got {n_quantiles!r}")
        drop = self.top_quantiles_to_drop_per_net
        if not is_int(drop) or not 0 <= drop < n_quantiles:
            raise SbxFastInputError(
                f"top_quantiles_to_drop_per_net must be an int in [0, n_quantiles) = [0, {n_quantiles}), got {drop!r}: "
                "at least one target quantile per critic must remain"
            )
        kwargs = self._function_kwargs(spec)
        kwargs["critic"] = self._critic_network(spec, n_outputs=int(n_quantiles))
        return TQCFunctions(**kwargs, n_target_quantiles=int((n_quantiles - drop) * spec.n_critics))
