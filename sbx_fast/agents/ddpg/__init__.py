"""DDPG: TD3's special case (no delay, no target smoothing, one critic); TD3's core, the SB3-shaped class in ``model``."""

from sbx_fast.agents.ddpg.model import DDPG

__all__ = ["DDPG"]
