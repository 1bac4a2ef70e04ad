"""Hindsight Experience Replay, at SB3's path ``stable_baselines3.her``: ``HerReplayBuffer`` and
``GoalSelectionStrategy``.

``HerReplayBuffer`` is imported on first access (it loads JAX; ``GoalSelectionStrategy`` does not).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sbx_fast.common._compat import missing_names
from sbx_fast.her.goal_selection_strategy import GoalSelectionStrategy

if TYPE_CHECKING:
    from sbx_fast.her.her_replay_buffer import HerReplayBuffer  # noqa: F401 (re-exported lazily by __getattr__)

__all__ = ["GoalSelectionStrategy", "HerReplayBuffer"]

__getattr__ = missing_names(__name__, {}, lazy={"HerReplayBuffer": "sbx_fast.her.her_replay_buffer"})
