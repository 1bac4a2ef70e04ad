"""DroQ: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.droq.model import DroQ

__all__ = ["DroQ"]
