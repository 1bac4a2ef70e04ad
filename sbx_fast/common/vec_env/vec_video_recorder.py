"""SB3's ``common.vec_env.vec_video_recorder``, whose ``VecVideoRecorder`` sbx_fast does not offer (the error says why)."""

from sbx_fast.common._compat import VEC_WRAPPERS, missing_names

__getattr__ = missing_names(__name__, {"VecVideoRecorder": VEC_WRAPPERS["VecVideoRecorder"]})
