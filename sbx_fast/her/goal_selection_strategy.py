"""How Hindsight Experience Replay picks the goals it relabels transitions with (SB3's names and values)."""

from enum import Enum

__all__ = ["KEY_TO_GOAL_STRATEGY", "GoalSelectionStrategy"]


class GoalSelectionStrategy(Enum):
    """Where a relabelled transition's new goal comes from: a goal achieved in the same episode."""

    #: a goal achieved later in the episode than the transition
    FUTURE = 0
    #: the goal achieved at the episode's last step
    FINAL = 1
    #: a goal achieved anywhere in the episode
    EPISODE = 2


#: The strategy for each of its names ("future", "final", "episode"), so that it can be given as a string.
KEY_TO_GOAL_STRATEGY = {strategy.name.lower(): strategy for strategy in GoalSelectionStrategy}
