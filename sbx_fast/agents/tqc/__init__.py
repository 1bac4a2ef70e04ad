"""TQC: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.tqc.model import TQC

__all__ = ["TQC"]
