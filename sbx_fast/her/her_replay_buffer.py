"""SB3's ``her.her_replay_buffer``: Hindsight Experience Replay's buffer, not offered yet (the error says so)."""

from sbx_fast.common._compat import HER_NOT_OFFERED, missing_names

__getattr__ = missing_names(__name__, {"HerReplayBuffer": HER_NOT_OFFERED})
