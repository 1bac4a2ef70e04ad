"""sbx_fast: JAX-compiled reinforcement learning with Stable-Baselines3's API.

``from sbx_fast import SAC`` is a drop-in for ``from stable_baselines3 import SAC``.
"""

from sbx_fast.agents.sac import SAC
from sbx_fast.version import __version__

__all__ = ["SAC", "__version__"]
