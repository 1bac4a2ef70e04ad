"""Hindsight Experience Replay, at SB3's path ``stable_baselines3.her``.

``GoalSelectionStrategy`` is here; ``HerReplayBuffer`` is not offered yet (importing it raises an error that says so).
"""

from sbx_fast.common._compat import HER_NOT_OFFERED, missing_names
from sbx_fast.her.goal_selection_strategy import GoalSelectionStrategy

__all__ = ["GoalSelectionStrategy"]

__getattr__ = missing_names(__name__, {"HerReplayBuffer": HER_NOT_OFFERED})
