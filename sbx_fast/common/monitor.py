"""Episode statistics of an env (return, length, time), in its infos and in a ``monitor.csv`` file."""

from __future__ import annotations

__all__ = ["Monitor", "ResultsWriter", "LoadMonitorResultsError", "get_monitor_files", "load_results"]

import csv
import json
import os
import time
from glob import glob
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.core import ActType, ObsType

from sbx_fast.common.errors import SbxFastInputError


class Monitor(gym.Wrapper[ObsType, ActType, ObsType, ActType]):
    """
    A monitor wrapper for Gym environments, it is used to know the episode reward, length, time and other data.

    At the end of each episode, ``info["episode"]`` holds ``{"r": return, "l": length,
    "t": seconds since the monitor was made}`` and, with a ``filename``, one row is written
    to a ``monitor.csv`` file (first line: a JSON header with ``t_start`` and ``env_id``).

    :param env: The environment
    :param filename: the location to save a log file, can be None for no log
    :param allow_early_resets: allows the reset of the environment before it is done
    :param reset_keywords: extra keywords for the reset call,
        if extra parameters are needed at reset
    :param info_keywords: extra information to log, from the information return of env.step()
    :param override_existing: appends to file if ``filename`` exists, otherwise
        override existing files (default)
    """

    EXT = "monitor.csv"

    def __init__(
        self,
        env: gym.Env,
        filename: str | None = None,
        allow_early_resets: bool = True,
        reset_keywords: tuple[str, ...] = (),
        info_keywords: tuple[str, ...] = (),
        override_existing: bool = True,
    ):
        super().__init__(env=env)
        self.t_start = time.time()
        self.results_writer = None
        if filename is not None:
            env_id = env.spec.id if env.spec is not None else None
            self.results_writer = ResultsWriter(
                filename,
                header={"t_start": self.t_start, "env_id": str(env_id)},
                extra_keys=reset_keywords + info_keywords,
                override_existing=override_existing,
            )

        self.reset_keywords = reset_keywords
        self.info_keywords = info_keywords
        self.allow_early_resets = allow_early_resets
        self.rewards: list[float] = []
        self.needs_reset = True
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        self.episode_times: list[float] = []
        self.total_steps = 0
        # Extra info about the current episode, that was passed in during reset()
        self.current_reset_info: dict[str, Any] = {}

    def reset(self, **kwargs) -> tuple[ObsType, dict[str, Any]]:
        """
        Calls the Gym environment reset. Can only be called if the environment is over, or if allow_early_resets is True

        :param kwargs: Extra keywords saved for the next episode. only if defined by reset_keywords
        :return: the first observation of the environment
        """
        if not self.allow_early_resets and not self.needs_reset:
            raise RuntimeError(
                "Tried to reset an environment before done. If you want to allow early resets, "
                "wrap your env with Monitor(env, path, allow_early_resets=True)"
            )
        self.rewards = []
        self.needs_reset = False
        for key in self.reset_keywords:
            value = kwargs.get(key)
            if value is None:
                raise ValueError(f"Expected you to pass keyword argument {key} into reset")
            self.current_reset_info[key] = value
        return self.env.reset(**kwargs)

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """
        Step the environment with the given action

        :param action: the action
        :return: observation, reward, terminated, truncated, information
        """
        if self.needs_reset:
            raise RuntimeError("Tried to step environment that needs reset")
        observation, reward, terminated, truncated, info = self.env.step(action)
        try:
            self.rewards.append(float(reward))
        except (TypeError, ValueError) as error:
            raise SbxFastInputError(
                f"The env's reward must be one number (a float), got {type(reward).__name__} "
                f"{'of shape ' + str(np.shape(reward)) + ' ' if np.ndim(reward) else ''}{reward!r:.80}: "
                "a gymnasium env returns a scalar reward per step (sum or select the components you want)"
            ) from error
        if terminated or truncated:
            self.needs_reset = True
            ep_rew = sum(self.rewards)
            ep_len = len(self.rewards)
            ep_info = {"r": round(ep_rew, 6), "l": ep_len, "t": round(time.time() - self.t_start, 6)}
            for key in self.info_keywords:
                ep_info[key] = info[key]
            self.episode_returns.append(ep_rew)
            self.episode_lengths.append(ep_len)
            self.episode_times.append(time.time() - self.t_start)
            ep_info.update(self.current_reset_info)
            if self.results_writer:
                self.results_writer.write_row(ep_info)
            info["episode"] = ep_info
        self.total_steps += 1
        return observation, reward, terminated, truncated, info

    def close(self) -> None:
        """
        Closes the environment
        """
        super().close()
        if self.results_writer is not None:
            self.results_writer.close()

    def get_total_steps(self) -> int:
        """
        Returns the total number of timesteps

        :return:
        """
        return self.total_steps

    def get_episode_rewards(self) -> list[float]:
        """
        Returns the rewards of all the episodes

        :return:
        """
        return self.episode_returns

    def get_episode_lengths(self) -> list[int]:
        """
        Returns the number of timesteps of all the episodes

        :return:
        """
        return self.episode_lengths

    def get_episode_times(self) -> list[float]:
        """
        Returns the runtime in seconds of all the episodes

        :return:
        """
        return self.episode_times


class LoadMonitorResultsError(Exception):
    """
    Raised when loading the monitor log fails.
    """

    pass


class ResultsWriter:
    """
    A result writer that saves the data from the `Monitor` class

    :param filename: the location to save a log file. When it does not end in the string ``"monitor.csv"``,
        this suffix will be appended to it
    :param header: the header dictionary object of the saved csv
    :param extra_keys: the extra information to log, typically is composed of
        ``reset_keywords`` and ``info_keywords``
    :param override_existing: appends to file if ``filename`` exists, otherwise
        override existing files (default)
    """

    def __init__(
        self,
        filename: str = "",
        header: dict[str, float | str] | None = None,
        extra_keys: tuple[str, ...] = (),
        override_existing: bool = True,
    ):
        if header is None:
            header = {}
        filename = os.fspath(filename)
        if not filename.endswith(Monitor.EXT):
            filename = os.path.join(filename, Monitor.EXT) if os.path.isdir(filename) else f"{filename}.{Monitor.EXT}"
        filename = os.path.realpath(filename)
        os.makedirs(os.path.dirname(filename), exist_ok=True)
        mode = "w" if override_existing else "a"
        # Appending to a file that does not exist yet still starts it with its header
        write_header = override_existing or not os.path.exists(filename) or os.path.getsize(filename) == 0
        # newline="\n": the same file on every platform
        self.file_handler = open(filename, f"{mode}t", newline="\n")  # noqa: SIM115  (open until close())
        self.logger = csv.DictWriter(self.file_handler, fieldnames=("r", "l", "t", *extra_keys))
        if write_header:
            self.file_handler.write(f"#{json.dumps(header)}\n")
            self.logger.writeheader()
        self.file_handler.flush()

    def write_row(self, epinfo: dict[str, float]) -> None:
        """
        Write one row of episode data to the file, and flush it.

        :param epinfo: the information on episodic return, length, and time
        """
        if self.logger:
            self.logger.writerow(epinfo)
            self.file_handler.flush()

    def close(self) -> None:
        """
        Close the file handler
        """
        self.file_handler.close()


def get_monitor_files(path: str) -> list[str]:
    """
    get all the monitor files in the given path

    :param path: the logging folder
    :return: the log files
    """
    return glob(os.path.join(path, "*" + Monitor.EXT))


def load_results(path: str) -> Any:
    """
    Load all Monitor logs from a given directory path matching ``*monitor.csv``

    Times (``t``) are made relative to the earliest ``t_start`` among the files, and rows are
    sorted by time. The result is a ``pandas.DataFrame`` when pandas is installed (as in SB3);
    without pandas, a dict of numpy arrays, one per column (``"index"``, ``"r"``, ``"l"``, ``"t"``
    and any extra keys).

    :param path: the directory path containing the log file(s)
    :return: the logged data
    """
    monitor_files = get_monitor_files(path)
    if len(monitor_files) == 0:
        raise LoadMonitorResultsError(f"No monitor files of the form *{Monitor.EXT} found in {path}")
    headers = []
    columns: dict[str, list[Any]] = {}
    row_index: list[int] = []
    for file_name in monitor_files:
        with open(file_name) as file_handler:
            first_line = file_handler.readline()
            if not first_line.startswith("#"):
                raise LoadMonitorResultsError(f"{file_name} does not start with the '#{{...}}' JSON header of a monitor file")
            header = json.loads(first_line[1:])
            headers.append(header)
            reader = csv.DictReader(file_handler)
            for key in reader.fieldnames or ():  # the columns even of a file without rows (as SB3's r, l, t)
                columns.setdefault(key, [])
            for index, row in enumerate(reader):
                row_index.append(index)
                for key in reader.fieldnames or ():
                    columns.setdefault(key, []).append(row[key])
                columns.setdefault("_t_start", []).append(header["t_start"])

    def _to_array(values: list[Any]) -> np.ndarray:
        try:
            return np.array([float(value) for value in values])
        except (TypeError, ValueError):
            return np.array(values, dtype=object)

    data = {key: _to_array(values) for key, values in columns.items() if key != "_t_start"}
    t_start = np.array(columns.get("_t_start", []), dtype=np.float64)
    if "l" in data:
        data["l"] = data["l"].astype(np.int64)
    if "t" in data:
        data["t"] = data["t"] + t_start - min(header["t_start"] for header in headers)
        order = np.argsort(data["t"], kind="stable")
        data = {key: value[order] for key, value in data.items()}
        row_index = [row_index[i] for i in order]
    data = {"index": np.array(row_index, dtype=np.int64), **data}

    try:
        import pandas
    except ImportError:
        return data
    return pandas.DataFrame(data)
