"""SB3's ``common.envs``: the small test environments of SB3's own test suite.

The identity envs, ``FakeImageEnv``, ``BitFlippingEnv`` (:mod:`sbx_fast.envs.bit_flipping`) and
``SimpleMultiObsEnv`` (a grid world with Dict observations of a vector and an image).
"""

from sbx_fast.common.envs.bit_flipping_env import BitFlippingEnv
from sbx_fast.common.envs.identity_env import (
    FakeImageEnv,
    IdentityEnv,
    IdentityEnvBox,
    IdentityEnvMultiBinary,
    IdentityEnvMultiDiscrete,
)
from sbx_fast.common.envs.multi_input_envs import SimpleMultiObsEnv

__all__ = [
    "BitFlippingEnv",
    "FakeImageEnv",
    "IdentityEnv",
    "IdentityEnvBox",
    "IdentityEnvMultiBinary",
    "IdentityEnvMultiDiscrete",
    "SimpleMultiObsEnv",
]
