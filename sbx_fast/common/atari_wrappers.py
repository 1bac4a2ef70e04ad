"""SB3's ``common.atari_wrappers``, which sbx_fast does not offer (it has no CNN policies yet).

Importing this module works; each of SB3's names raises an error that says what to use instead.
"""

from sbx_fast.common._compat import NO_ATARI, missing_names

_NAMES = (
    "AtariWrapper",
    "ClipRewardEnv",
    "EpisodicLifeEnv",
    "FireResetEnv",
    "MaxAndSkipEnv",
    "NoopResetEnv",
    "StickyActionEnv",
    "WarpFrame",
)

__getattr__ = missing_names(__name__, dict.fromkeys(_NAMES, NO_ATARI))
