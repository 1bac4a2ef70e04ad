"""SB3's ``common.envs.multi_input_envs``: a 4x4 grid world whose observation is a Dict of a vector and an image.

The grid (start 0, goal 15, cells 5, 6, 9 and 10 blocked; actions left, down, right, up)::

     0  1  2  3
     4 [5  6] 7
     8 [9 10]11
    12 13 14 15

Each column is encoded by a random vector and each row by a random 64x64 grayscale image, both drawn once at
construction from numpy's global generator (as SB3's: seed it with ``np.random.seed`` for reproducible encodings).
The reward is -0.1 per step and 1 on reaching the goal (terminated); an episode is truncated after 100 steps.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["SimpleMultiObsEnv"]

_IMAGE_SIDE = 64
_VECTOR_SIZE = 5
_ACTION_NAMES = ("left", "down", "right", "up")
# The cells from which each move is possible (the others bump into a wall or the blocked centre).
_LEFT = frozenset({1, 2, 3, 13, 14, 15})
_DOWN = frozenset({0, 4, 8, 3, 7, 11})
_RIGHT = frozenset({0, 1, 2, 12, 13, 14})
_UP = frozenset({4, 8, 12, 7, 11, 15})


class SimpleMultiObsEnv(gym.Env):
    """The grid world above with Dict observations ``{"vec": float64 (5,), "img": uint8 image}``.

    :param num_col: number of columns of the grid (the moves assume 4).
    :param num_row: number of rows of the grid (the moves assume 4).
    :param random_start: start each episode in a random cell other than the goal (else in cell 0).
    :param discrete_actions: Discrete(4) actions; else Box(0, 1, (4,)) whose argmax is the move.
    :param channel_last: image of shape (64, 64, 1); else channel-first (1, 64, 64).
    """

    def __init__(
        self,
        num_col: int = 4,
        num_row: int = 4,
        random_start: bool = True,
        discrete_actions: bool = True,
        channel_last: bool = True,
    ) -> None:
        super().__init__()
        self.vector_size = _VECTOR_SIZE
        self.img_size = [_IMAGE_SIDE, _IMAGE_SIDE, 1] if channel_last else [1, _IMAGE_SIDE, _IMAGE_SIDE]
        self.random_start = random_start
        self.discrete_actions = discrete_actions
        self.action_space = spaces.Discrete(4) if discrete_actions else spaces.Box(0, 1, (4,))
        self.observation_space = spaces.Dict(
            spaces={
                "vec": spaces.Box(0, 1, (self.vector_size,), dtype=np.float64),
                "img": spaces.Box(0, 255, self.img_size, dtype=np.uint8),
            }
        )
        self.count = 0
        self.max_count = 100
        self.log = ""
        self.state = 0
        self.action2str = list(_ACTION_NAMES)
        self.init_possible_transitions()
        self.num_col = num_col
        self.state_mapping: list[dict[str, np.ndarray]] = []
        self.init_state_mapping(num_col, num_row)
        self.max_state = len(self.state_mapping) - 1

    def init_state_mapping(self, num_col: int, num_row: int) -> None:
        """Draw the encodings: one random vector per column, one random image per row (cell = column * num_row + row).

        :param num_col: number of columns.
        :param num_row: number of rows.
        """
        col_vecs = np.random.random((num_col, self.vector_size))
        row_imgs = np.random.randint(0, 255, (num_row, _IMAGE_SIDE, _IMAGE_SIDE), dtype=np.uint8)
        for i in range(num_col):
            for j in range(num_row):
                self.state_mapping.append({"vec": col_vecs[i], "img": row_imgs[j].reshape(self.img_size)})

    def get_state_mapping(self) -> dict[str, np.ndarray]:
        """The observation of the current cell.

        :return: ``{"vec": ..., "img": ...}``.
        """
        return self.state_mapping[self.state]

    def init_possible_transitions(self) -> None:
        """The cells from which each move is possible: moving changes the cell id by -1 (left), +num_col (down),
        +1 (right) or -num_col (up)."""
        self.left_possible = sorted(_LEFT)
        self.down_possible = sorted(_DOWN)
        self.right_possible = sorted(_RIGHT)
        self.up_possible = sorted(_UP)

    def step(self, action: int | np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Move (a move into a wall stays put).

        :param action: 0 left, 1 down, 2 right, 3 up (with continuous actions: the argmax of the 4 values).
        :return: (observation, reward, terminated, truncated, info with ``got_to_end``).
        """
        move = int(np.argmax(action)) if not self.discrete_actions else int(action)
        self.count += 1
        prev_state = self.state
        if move == 0 and self.state in self.left_possible:
            self.state -= 1
        elif move == 1 and self.state in self.down_possible:
            self.state += self.num_col
        elif move == 2 and self.state in self.right_possible:
            self.state += 1
        elif move == 3 and self.state in self.up_possible:
            self.state -= self.num_col
        got_to_end = self.state == self.max_state
        reward = 1.0 if got_to_end else -0.1
        truncated = self.count > self.max_count
        self.log = f"Went {self.action2str[move]} in state {prev_state}, got to state {self.state}"
        return self.get_state_mapping(), reward, got_to_end, truncated, {"got_to_end": got_to_end}

    def render(self, mode: str = "human") -> None:
        """Print the last move.

        :param mode: ignored (the log is printed).
        """
        print(self.log)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """Start an episode (in cell 0, or a random cell other than the goal with ``random_start``).

        :param seed: seeds the env's generator (the start cell is drawn from numpy's global one, as SB3 does).
        :param options: unused.
        :return: (observation, empty info).
        """
        if seed is not None:
            super().reset(seed=seed)
        self.count = 0
        self.state = int(np.random.randint(0, self.max_state)) if self.random_start else 0
        return self.state_mapping[self.state], {}
