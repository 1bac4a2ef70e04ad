"""Several environments, each in its own process, stepped in parallel."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import pickle
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)
from sbx_fast.common.vec_env.util import copy_obs, get_env_attr, is_wrapped, set_env_attr, stack_obs


def _worker(remote: Connection, parent_remote: Connection, env_fn_wrapper: CloudpickleWrapper) -> None:
    """Run one env in a subprocess, answering the commands that come through ``remote``."""
    parent_remote.close()
    try:
        env = env_fn_wrapper.var()
    except Exception as error:
        # Answer the first request with the error, so that the main process raises it instead of hanging
        try:
            remote.recv()
            remote.send(_RemoteError(error, traceback.format_exc()))
        except (EOFError, OSError):
            pass
        remote.close()
        return
    reset_info: dict[str, Any] = {}
    while True:
        try:
            cmd, data = remote.recv()
            if cmd == "step":
                observation, reward, terminated, truncated, info = env.step(data)
                done = terminated or truncated
                info["TimeLimit.truncated"] = truncated and not terminated
                if done:
                    # Copied before reset(), which may write into the env's own observation buffer
                    info["terminal_observation"] = copy_obs(observation)
                    observation, reset_info = env.reset()
                remote.send((observation, reward, done, info, reset_info))
            elif cmd == "reset":
                seed, options = data
                maybe_options = {"options": options} if options else {}
                observation, reset_info = env.reset(seed=seed, **maybe_options)
                remote.send((observation, reset_info))
            elif cmd == "render":
                remote.send(env.render())
            elif cmd == "close":
                env.close()
                remote.close()
                break
            elif cmd == "get_spaces":
                remote.send((env.observation_space, env.action_space))
            elif cmd == "env_method":
                method = get_env_attr(env, data[0])
                remote.send(method(*data[1], **data[2]))
            elif cmd == "get_attr":
                remote.send(get_env_attr(env, data))
            elif cmd == "set_attr":
                remote.send(set_env_attr(env, data[0], data[1]))
            elif cmd == "is_wrapped":
                remote.send(is_wrapped(env, data))
            else:
                raise NotImplementedError(f"`{cmd}` is not implemented in the worker")
        except EOFError:
            break
        except KeyboardInterrupt:
            break
        except Exception as error:
            # Sent to the main process, which raises it (an AttributeError from get_attr, a bug in step...)
            remote.send(_RemoteError(error, traceback.format_exc()))


class _RemoteError:
    """An exception raised in a worker, carried back to the main process to be raised there."""

    def __init__(self, error: BaseException, traceback_text: str):
        try:
            pickle.dumps(error)
            self.error = error
        except Exception:
            self.error = RuntimeError(repr(error))
        self.traceback_text = traceback_text


def _recv(remote: Connection) -> Any:
    """Receive a worker's answer; a worker that died gives an error that says so."""
    try:
        return remote.recv()
    except (EOFError, ConnectionResetError, BrokenPipeError) as error:
        raise RuntimeError(
            "A SubprocVecEnv worker process died (its traceback, if any, is printed above). "
            "With the 'spawn' and 'forkserver' start methods, the main script must be importable and its code "
            "guarded by `if __name__ == '__main__':`, and the env functions must be picklable by cloudpickle."
        ) from error


def _send(remote: Connection, message: Any) -> None:
    """Send a command to a worker; a worker that died (even while idle) gives an error that says so."""
    try:
        remote.send(message)
    except (BrokenPipeError, ConnectionResetError, EOFError) as error:
        raise RuntimeError(
            "A SubprocVecEnv worker process died (killed, or crashed while idle): it can no longer step its env. "
            "Close this SubprocVecEnv and make a new one"
        ) from error


def _check(result: Any) -> Any:
    """Raise in the main process the error a worker sent back."""
    if isinstance(result, _RemoteError):
        error = result.error
        if hasattr(error, "add_note"):
            error.add_note(f"Raised in a SubprocVecEnv worker:\n{result.traceback_text}")
        raise error
    return result


class SubprocVecEnv(VecEnv):
    """
    Creates a multiprocess vectorized wrapper for multiple environments, distributing each environment to its own
    process, allowing significant speed up when the environment is computationally complex.

    For performance reasons, if your environment is not IO bound, the number of environments should not exceed the
    number of logical cores on your CPU.

    .. warning::

        Only 'forkserver' and 'spawn' start methods are thread-safe,
        which is important when TensorFlow sessions or other non thread-safe
        libraries are used in the parent (see issue #217). However, compared to
        'fork' they incur a small start-up cost and have restrictions on
        global variables. With those methods, users must wrap the code in an
        ``if __name__ == "__main__":`` block.
        For more information, see the multiprocessing documentation.

    :param env_fns: Environments to run in subprocesses
    :param start_method: method used to start the subprocesses.
           Must be one of the methods returned by multiprocessing.get_all_start_methods().
           Defaults to 'forkserver' on available platforms, and 'spawn' otherwise.
           'fork' is not safe once JAX (which runs threads) is imported.
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], start_method: str | None = None):
        if not isinstance(env_fns, (list, tuple)) or len(env_fns) == 0:
            raise ValueError("SubprocVecEnv expects a non-empty list of functions that return environments.")
        for env_fn in env_fns:
            if isinstance(env_fn, gym.Env) or not callable(env_fn):
                raise TypeError(
                    f"SubprocVecEnv expects functions that return environments, got {type(env_fn).__name__}. "
                    "Pass a function that makes a new env at every call (an env instance cannot be sent to a subprocess)."
                )
        self.waiting = False
        self.closed = False
        n_envs = len(env_fns)

        if start_method is None:
            # forkserver and spawn are thread-safe; fork is not (JAX, XLA and BLAS run threads)
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)

        self.remotes, self.work_remotes = zip(*[ctx.Pipe() for _ in range(n_envs)], strict=True)
        self.processes = []
        for work_remote, remote, env_fn in zip(self.work_remotes, self.remotes, env_fns, strict=True):
            args = (work_remote, remote, CloudpickleWrapper(env_fn))
            # daemon=True: if the main process crashes, the workers are stopped too
            process = ctx.Process(target=_worker, args=args, daemon=True)
            process.start()
            self.processes.append(process)
            work_remote.close()

        _send(self.remotes[0], ("get_spaces", None))
        observation_space, action_space = _check(_recv(self.remotes[0]))
        super().__init__(n_envs, observation_space, action_space)

    def step_async(self, actions: np.ndarray) -> None:
        for remote, action in zip(self.remotes, actions, strict=True):
            _send(remote, ("step", action))
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        self.waiting = False
        results = self._collect(self.remotes)
        obs, rews, dones, infos, reset_infos = zip(*results, strict=True)
        self.reset_infos = list(reset_infos)
        # float32 rewards, as DummyVecEnv's, whatever Python type the env returned
        return (
            stack_obs(obs, self.observation_space),
            np.array(rews, dtype=np.float32),
            np.array(dones, dtype=bool),
            list(infos),
        )

    def reset(self) -> VecEnvObs:
        for env_idx, remote in enumerate(self.remotes):
            _send(remote, ("reset", (self._seeds[env_idx], self._options[env_idx])))
        results = self._collect(self.remotes)
        obs, reset_infos = zip(*results, strict=True)
        self.reset_infos = list(reset_infos)
        # Seeds and options are used once
        self._reset_seeds()
        self._reset_options()
        return stack_obs(obs, self.observation_space)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for remote in self.remotes:
                with contextlib.suppress(EOFError, ConnectionResetError, BrokenPipeError):
                    remote.recv()
        for remote in self.remotes:
            # A worker that is already gone has nothing to close
            with contextlib.suppress(BrokenPipeError, EOFError, OSError):
                remote.send(("close", None))
        for process in self.processes:
            process.join()
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        if not self._renders_images():
            return [None for _ in self.remotes]
        for pipe in self.remotes:
            _send(pipe, ("render", None))
        return self._collect(self.remotes)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Return attribute from vectorized environment (see base class)."""
        target_remotes = self._get_target_remotes(indices)
        for remote in target_remotes:
            _send(remote, ("get_attr", attr_name))
        return self._collect(target_remotes)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set attribute inside vectorized environments (see base class)."""
        target_remotes = self._get_target_remotes(indices)
        for remote in target_remotes:
            _send(remote, ("set_attr", (attr_name, value)))
        self._collect(target_remotes)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call instance methods of vectorized environments."""
        target_remotes = self._get_target_remotes(indices)
        for remote in target_remotes:
            _send(remote, ("env_method", (method_name, method_args, method_kwargs)))
        return self._collect(target_remotes)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Check if worker environments are wrapped with a given wrapper"""
        target_remotes = self._get_target_remotes(indices)
        for remote in target_remotes:
            _send(remote, ("is_wrapped", wrapper_class))
        return self._collect(target_remotes)

    def _collect(self, remotes: Sequence[Connection]) -> list[Any]:
        """Receive one answer from every remote asked (all of them, so none is left in a pipe), then raise the first error."""
        results = [_recv(remote) for remote in remotes]
        return [_check(result) for result in results]

    def _get_target_remotes(self, indices: VecEnvIndices) -> list[Connection]:
        """
        Get the connection object needed to communicate with the wanted
        envs that are in subprocesses.

        :param indices: refers to indices of envs.
        :return: Connection object to communicate between processes.
        """
        return [self.remotes[i] for i in self._get_indices(indices)]
