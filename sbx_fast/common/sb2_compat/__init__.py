"""SB3's ``common.sb2_compat``: Stable-Baselines 2 compatibility (its only content is a torch optimizer)."""
