"""sbx_fast: JAX-compiled reinforcement learning with Stable-Baselines3's API.

``from sbx_fast import SAC`` is a drop-in for ``from stable_baselines3 import SAC``.

The algorithms are imported lazily (on first attribute access), so that ``import sbx_fast`` stays
light: subprocess env workers and ``sbx-fast --help`` never load JAX.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

# Registers the gymnasium ids of the elastic robots (sbx_fast/ElasticQuadruped-v0, ...); loads neither MuJoCo nor JAX.
import sbx_fast.envs  # noqa: E402,F401,I001
from sbx_fast.common._compat import missing_names
from sbx_fast.version import __version__

# Public name -> module that defines it. New algorithms register here.
_ALGORITHMS = {
    "SAC": "sbx_fast.agents.sac",
    "TQC": "sbx_fast.agents.tqc",
    "DroQ": "sbx_fast.agents.droq",
    "CrossQ": "sbx_fast.agents.crossq",
    "PPO": "sbx_fast.agents.ppo",
    "TD3": "sbx_fast.agents.td3",
    "DDPG": "sbx_fast.agents.ddpg",
    "A2C": "sbx_fast.agents.a2c",
    "DQN": "sbx_fast.agents.dqn",
}

# Public functions -> their module (imported on first access too).
_FUNCTIONS = {
    "train_seeds": "sbx_fast.drivers.seeds",
    "train_population": "sbx_fast.drivers.population",
    "get_system_info": "sbx_fast.common.utils",
}
# SB3's top-level classes that are not algorithms (imported on first access too).
_CLASSES = {"HerReplayBuffer": "sbx_fast.her.her_replay_buffer"}

__all__ = [*_ALGORITHMS, *_FUNCTIONS, *_CLASSES, "__version__"]

if TYPE_CHECKING:
    from sbx_fast.agents.a2c.model import A2C  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.crossq.model import CrossQ  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.ddpg.model import DDPG  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.dqn.model import DQN  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.droq.model import DroQ  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.ppo.model import PPO  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.sac.model import SAC  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.td3.model import TD3  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.agents.tqc.model import TQC  # noqa: F401 (re-exported lazily by __getattr__)
    from sbx_fast.her.her_replay_buffer import HerReplayBuffer  # noqa: F401 (re-exported lazily by __getattr__)


# Imports the algorithms and functions on first access; SB3's top-level names that sbx_fast does not offer
# raise an error that says so (see sbx_fast.common._compat).
__getattr__ = missing_names(
    __name__,
    {
        "HER": (
            "SB3 replaced the HER class by the replay buffer class HerReplayBuffer in 2.1: pass "
            "replay_buffer_class=HerReplayBuffer (from sbx_fast import HerReplayBuffer) to an off-policy algorithm"
        ),
        "version_file": "it is the path of SB3's version.txt; sbx_fast.__version__ is sbx_fast's version",
    },
    lazy={**_ALGORITHMS, **_FUNCTIONS, **_CLASSES},
)


def __dir__() -> list[str]:
    return sorted(__all__)
