"""CrossQ: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.crossq.model import CrossQ

__all__ = ["CrossQ"]
