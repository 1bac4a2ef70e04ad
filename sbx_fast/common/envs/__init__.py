"""SB3's ``common.envs``: the small test environments of SB3's own test suite, which sbx_fast does not offer.

Importing this package works; each of SB3's names raises an error that says what to use instead.
"""

from sbx_fast.common._compat import SB3_TEST_ENVS, missing_names

_NAMES = (
    "BitFlippingEnv",
    "FakeImageEnv",
    "IdentityEnv",
    "IdentityEnvBox",
    "IdentityEnvMultiBinary",
    "IdentityEnvMultiDiscrete",
    "SimpleMultiObsEnv",
)

__getattr__ = missing_names(__name__, dict.fromkeys(_NAMES, SB3_TEST_ENVS))
