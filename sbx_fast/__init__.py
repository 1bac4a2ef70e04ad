"""sbx_fast: JAX-compiled reinforcement learning with Stable-Baselines3's API.

``from sbx_fast import SAC`` is a drop-in for ``from stable_baselines3 import SAC``.

The algorithms are imported lazily (on first attribute access), so that ``import sbx_fast`` stays
light: subprocess env workers and ``sbx-fast --help`` never load JAX.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Registers the gymnasium ids of the elastic robots (sbx_fast/ElasticQuadruped-v0, ...); loads neither MuJoCo nor JAX.
import sbx_fast.envs  # noqa: E402,F401,I001
from sbx_fast.version import __version__

# Public name -> module that defines it. New algorithms register here.
_ALGORITHMS = {
    "SAC": "sbx_fast.agents.sac",
    "TQC": "sbx_fast.agents.tqc",
    "DroQ": "sbx_fast.agents.droq",
    "CrossQ": "sbx_fast.agents.crossq",
    "PPO": "sbx_fast.agents.ppo",
}

# Public functions -> their module (imported on first access too).
_FUNCTIONS = {"train_seeds": "sbx_fast.drivers.seeds"}

__all__ = [*_ALGORITHMS, *_FUNCTIONS, "__version__"]

if TYPE_CHECKING:
    from sbx_fast.agents.crossq.model import CrossQ  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.droq.model import DroQ  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.ppo.model import PPO  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.sac.model import SAC  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.tqc.model import TQC  # noqa: F401 (re-exported lazily by __getattr__)


def __getattr__(name: str) -> Any:
    if name in _ALGORITHMS:
        return getattr(importlib.import_module(_ALGORITHMS[name]), name)
    if name in _FUNCTIONS:
        return getattr(importlib.import_module(_FUNCTIONS[name]), name)
    raise AttributeError(f"module 'sbx_fast' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
