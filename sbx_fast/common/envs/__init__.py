"""SB3's ``common.envs``: the small test environments of SB3's own test suite.

The identity envs and ``FakeImageEnv`` are here; ``BitFlippingEnv`` and ``SimpleMultiObsEnv`` are not yet (their
names raise an error that says so).
"""

from sbx_fast.common._compat import SB3_TEST_ENVS, missing_names
from sbx_fast.common.envs.identity_env import (
    FakeImageEnv,
    IdentityEnv,
    IdentityEnvBox,
    IdentityEnvMultiBinary,
    IdentityEnvMultiDiscrete,
)

__all__ = ["FakeImageEnv", "IdentityEnv", "IdentityEnvBox", "IdentityEnvMultiBinary", "IdentityEnvMultiDiscrete"]

__getattr__ = missing_names(__name__, dict.fromkeys(("BitFlippingEnv", "SimpleMultiObsEnv"), SB3_TEST_ENVS))
