"""PPO: the pure functions and their config in ``core``, the SB3-shaped class in ``model``."""

from sbx_fast.agents.ppo.model import PPO

__all__ = ["PPO"]
