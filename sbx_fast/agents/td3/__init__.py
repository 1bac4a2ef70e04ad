"""TD3: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.td3.model import TD3

__all__ = ["TD3"]
