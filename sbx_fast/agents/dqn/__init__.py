"""DQN: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.dqn.model import DQN

__all__ = ["DQN"]
