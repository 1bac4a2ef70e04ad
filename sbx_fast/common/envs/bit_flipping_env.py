"""SB3's ``common.envs.bit_flipping_env``: the bit-flipping goal env (defined in :mod:`sbx_fast.envs.bit_flipping`)."""

from sbx_fast.envs.bit_flipping import BitFlippingEnv

__all__ = ["BitFlippingEnv"]
