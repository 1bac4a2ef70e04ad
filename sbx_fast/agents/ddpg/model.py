"""The SB3-shaped DDPG class: TD3 without its three tricks, over :mod:`sbx_fast.agents.td3.core`.

Deep Deterministic Policy Gradient (Lillicrap et al. 2016, https://arxiv.org/abs/1509.02971), as SB3 treats
it: a special case of its successor TD3 with ``policy_delay=1`` (the actor and the targets every update),
``target_noise_clip=0.0`` (so no target smoothing noise, whatever its standard deviation; SB3 passes 0.1) and
one critic (``policy_kwargs["n_critics"] = 1`` unless given). The update is TD3's, unchanged.
"""

from __future__ import annotations

from typing import Any

from sbx_fast.agents.td3.model import TD3
from sbx_fast.common.signature import extends

# TD3's arguments that SB3's DDPG does not take: it fixes the first three, and keeps the default window (100).
_NOT_DDPG_ARGUMENTS = ("policy_delay", "target_policy_noise", "target_noise_clip", "stats_window_size")


class DDPG(TD3):
    """Deep Deterministic Policy Gradient (DDPG), as TD3's special case (SB3's ``stable_baselines3.DDPG``).

    Paper: https://arxiv.org/abs/1509.02971. Same constructor, defaults and behaviour as
    ``stable_baselines3.DDPG`` (plus ``n_envs`` for JAX envs).

    The arguments are TD3's (see :class:`sbx_fast.TD3`, with the same defaults) without its three tricks
    (``policy_delay``, ``target_policy_noise``, ``target_noise_clip``) and without ``stats_window_size``; DDPG changes:

    :param policy_kwargs: network options, as SB3's TD3Policy: net_arch (default [400, 300]; a list, or
        dict(pi=..., qf=...)), activation_fn (ReLU), n_critics (1 for DDPG unless given), optimizer_class (Adam),
        optimizer_kwargs, normalize_images; and sbx_fast's dtype ("bfloat16" for bf16 matmuls).
    """

    algo_name = "DDPG"

    @extends(TD3.__init__, hide=_NOT_DDPG_ARGUMENTS)
    def __init__(self, *, policy_kwargs: dict[str, Any] | None = None, **kwargs: Any) -> None:
        # One critic unless policy_kwargs says otherwise: the target's min over critics is that critic.
        policy_kwargs = {"n_critics": 1, **(policy_kwargs or {})}
        # TD3 without its tricks, as SB3 does: no delay, and a noise clip of 0 leaves no target smoothing noise.
        super().__init__(policy_delay=1, target_noise_clip=0.0, target_policy_noise=0.1, policy_kwargs=policy_kwargs, **kwargs)
