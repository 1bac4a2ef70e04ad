"""SB3's ``common.envs.identity_env``, test environments of SB3's own test suite, which sbx_fast does not offer."""

from sbx_fast.common._compat import SB3_TEST_ENVS, missing_names

_NAMES = ("IdentityEnv", "IdentityEnvBox", "IdentityEnvMultiBinary", "IdentityEnvMultiDiscrete", "FakeImageEnv", "T")

__getattr__ = missing_names(__name__, dict.fromkeys(_NAMES, SB3_TEST_ENVS))
