"""SB3's ``common.envs.multi_input_envs``, a test environment of SB3's own test suite, which sbx_fast does not offer."""

from sbx_fast.common._compat import SB3_TEST_ENVS, missing_names

__getattr__ = missing_names(__name__, dict.fromkeys(("SimpleMultiObsEnv",), SB3_TEST_ENVS))
