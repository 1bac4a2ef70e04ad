"""SB3's ``common.envs``: the small test environments of SB3's own test suite.

The identity envs, ``FakeImageEnv`` and ``BitFlippingEnv`` (:mod:`sbx_fast.envs.bit_flipping`) are here;
``SimpleMultiObsEnv`` is not yet (its name raises an error that says so).
"""

from sbx_fast.common._compat import SB3_TEST_ENVS, missing_names
from sbx_fast.common.envs.bit_flipping_env import BitFlippingEnv
from sbx_fast.common.envs.identity_env import (
    FakeImageEnv,
    IdentityEnv,
    IdentityEnvBox,
    IdentityEnvMultiBinary,
    IdentityEnvMultiDiscrete,
)

__all__ = [
    "BitFlippingEnv",
    "FakeImageEnv",
    "IdentityEnv",
    "IdentityEnvBox",
    "IdentityEnvMultiBinary",
    "IdentityEnvMultiDiscrete",
]

__getattr__ = missing_names(__name__, dict.fromkeys(("SimpleMultiObsEnv",), SB3_TEST_ENVS))
