"""SAC: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.sac.model import SAC

__all__ = ["SAC"]
