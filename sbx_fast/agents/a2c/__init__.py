"""A2C: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.a2c.model import A2C

__all__ = ["A2C"]
