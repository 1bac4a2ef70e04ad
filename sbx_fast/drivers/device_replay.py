"""What a device driver's chunk hands back to the host, and how the host replays it to the callbacks.

Both device drivers (off- and on-policy) record every vec-env step of a compiled chunk and, between chunks,
replay the records to the callbacks (one ``on_step`` per vec-env step, as SB3 counts them), the episode
statistics and the logger.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np
from flax import struct

__all__ = ["ChunkRecord", "replay_chunk"]


class ChunkRecord(struct.PyTreeNode):
    """Per-step records of one seed, leading axes (K, n_envs): what the host replays to callbacks and logs."""

    rewards: jax.Array
    dones: jax.Array
    ep_returns: jax.Array  # return of the episode that ended at this step (0 where none did)
    ep_lengths: jax.Array
    metrics: dict[str, jax.Array]  # leading axis K: the training phase's means (0 on steps without one)


def replay_chunk(
    model: Any, callback: Any, records: ChunkRecord, start: int, n_active: int, n_envs: int, log_interval: int | None
) -> bool:
    """Hand the chunk's steps to the callbacks and the episode statistics, one vec-env step at a time."""
    rewards = np.asarray(records.rewards)
    dones = np.asarray(records.dones) > 0
    ep_returns, ep_lengths = np.asarray(records.ep_returns), np.asarray(records.ep_lengths)
    no_infos: list[dict] = [{} for _ in range(n_envs)]
    elapsed = round(time.time() - model.start_time / 1e9, 6)
    continue_training = True
    for i in range(n_active):
        model.num_timesteps = start + (i + 1) * n_envs
        infos = no_infos
        ended = np.nonzero(dones[i])[0]
        if len(ended):
            infos = [{} for _ in range(n_envs)]
            for j in ended:
                episode = {"r": float(ep_returns[i, j]), "l": int(ep_lengths[i, j]), "t": elapsed}
                infos[j] = {"episode": episode}
                model.ep_info_buffer.append(episode)
        if continue_training:
            callback.update_locals({"rewards": rewards[i], "dones": dones[i], "infos": infos})
            continue_training = bool(callback.on_step())
        model._update_current_progress_remaining(model.num_timesteps, model._total_timesteps)
        for _ in ended:
            model._episode_num += 1
            if log_interval is not None and model._episode_num % log_interval == 0:
                model._dump_logs()
        if not continue_training:
            break
    return continue_training
