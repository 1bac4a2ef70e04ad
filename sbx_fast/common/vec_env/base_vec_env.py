"""The vectorized-environment interface of Stable-Baselines3, and the wrapper base class.

A ``VecEnv`` steps ``num_envs`` environments at once and resets each one by itself when its
episode ends: the observation returned for a finished env is the first one of its next
episode, and the last one of the finished episode is in ``infos[i]["terminal_observation"]``.
"""

from __future__ import annotations

import inspect
import warnings
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from copy import deepcopy
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
from gymnasium import spaces

# Which envs a call is about: all of them (None), one index, or several.
VecEnvIndices = None | int | Iterable[int]
# What reset() returns: one array with a leading num_envs axis, or a dict / tuple of them.
VecEnvObs = np.ndarray | dict[str, np.ndarray] | tuple[np.ndarray, ...]
# What step() returns: observations, rewards, dones and one info dict per env.
VecEnvStepReturn = tuple[VecEnvObs, np.ndarray, np.ndarray, list[dict]]

# What any object needs to be driven like a VecEnv by this library.
_VEC_ENV_INTERFACE = ("num_envs", "observation_space", "action_space", "reset", "step_async", "step_wait")


def is_vec_env_like(obj: Any) -> bool:
    """
    Whether ``obj`` can be used where a VecEnv is expected.

    True for every :class:`VecEnv`, and for foreign objects (a Stable-Baselines3 VecEnv, a
    hand-written batch env) that have ``num_envs``, ``observation_space``, ``action_space``,
    ``reset``, ``step_async`` and ``step_wait``. Such objects are used as they are, through
    that interface only; nothing from their library is imported.

    :param obj: the object to test
    :return: True if ``obj`` has the VecEnv interface
    """
    if isinstance(obj, VecEnv):
        return True
    if isinstance(obj, (gym.Env, type)):
        return False
    return all(hasattr(obj, name) for name in _VEC_ENV_INTERFACE)


def tile_images(images_nhwc: Sequence[np.ndarray]) -> np.ndarray:
    """
    Tile N images into one big image of P x Q images, P and Q as close as possible.

    :param images_nhwc: N images of the same shape (height, width, channels)
    :return: one image of shape (P * height, Q * width, channels)
    """
    img_nhwc = np.asarray(images_nhwc)
    n_images, height, width, n_channels = img_nhwc.shape
    new_height = int(np.ceil(np.sqrt(n_images)))
    new_width = int(np.ceil(float(n_images) / new_height))
    padding = [np.zeros_like(img_nhwc[0]) for _ in range(n_images, new_height * new_width)]
    img_nhwc = np.array(list(img_nhwc) + padding)
    out_image = img_nhwc.reshape((new_height, new_width, height, width, n_channels))
    out_image = out_image.transpose(0, 2, 1, 3, 4)
    return out_image.reshape((new_height * height, new_width * width, n_channels))


class VecEnv(ABC):
    """
    An abstract asynchronous, vectorized environment.

    :param num_envs: Number of environments
    :param observation_space: Observation space (of one env)
    :param action_space: Action space (of one env)
    """

    def __init__(self, num_envs: int, observation_space: spaces.Space, action_space: spaces.Space):
        self.num_envs = num_envs
        self.observation_space = observation_space
        self.action_space = action_space
        # Infos returned by the last reset of each env (by reset() or by an automatic reset in step())
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(num_envs)]
        # Seeds and options for the next call to reset(); used once, then cleared
        self._seeds: list[int | None] = [None for _ in range(num_envs)]
        self._options: list[dict[str, Any]] = [{} for _ in range(num_envs)]

        try:
            render_modes = self.get_attr("render_mode")
        except AttributeError:
            warnings.warn(
                "The `render_mode` attribute is not defined in your environment. It will be set to None.", stacklevel=2
            )
            render_modes = [None for _ in range(num_envs)]

        assert all(render_mode == render_modes[0] for render_mode in render_modes), (
            "render_mode mode should be the same for all environments"
        )
        self.render_mode = render_modes[0]

        metadata_modes = []
        if self.render_mode is not None:
            # An rgb_array env can still be shown on screen (with OpenCV), so "human" works too
            metadata_modes = ["human", "rgb_array"] if self.render_mode == "rgb_array" else [self.render_mode]
        self.metadata = {"render_modes": metadata_modes}

    def _reset_seeds(self) -> None:
        """Forget the seeds once they have been used by a reset."""
        self._seeds = [None for _ in range(self.num_envs)]

    def _reset_options(self) -> None:
        """Forget the options once they have been used by a reset."""
        self._options = [{} for _ in range(self.num_envs)]

    @abstractmethod
    def reset(self) -> VecEnvObs:
        """
        Reset all the environments and return their observations.

        Seeds given by :meth:`seed` and options given by :meth:`set_options` are passed to
        this reset only. If ``step_async`` is still running, its work is cancelled and
        ``step_wait()`` must not be called before ``step_async()`` is called again.

        :return: observation
        """
        raise NotImplementedError()

    @abstractmethod
    def step_async(self, actions: np.ndarray) -> None:
        """
        Tell all the environments to start taking a step with the given actions.
        Call ``step_wait()`` to get the results of the step.
        Do not call this while a step is already pending.

        :param actions: one action per env, stacked on the first axis
        """
        raise NotImplementedError()

    @abstractmethod
    def step_wait(self) -> VecEnvStepReturn:
        """
        Wait for the step taken with ``step_async()``.

        :return: observation, reward, done, information
        """
        raise NotImplementedError()

    @abstractmethod
    def close(self) -> None:
        """Clean up the environments' resources."""
        raise NotImplementedError()

    @abstractmethod
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """
        Return an attribute of the vectorized environments.

        :param attr_name: The name of the attribute whose value to return
        :param indices: Indices of envs to get attribute from
        :return: List of values of 'attr_name' in all environments
        """
        raise NotImplementedError()

    @abstractmethod
    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """
        Set an attribute inside the vectorized environments.

        :param attr_name: The name of attribute to assign new value
        :param value: Value to assign to `attr_name`
        :param indices: Indices of envs to assign value
        """
        raise NotImplementedError()

    @abstractmethod
    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """
        Call a method of the vectorized environments.

        :param method_name: The name of the environment method to invoke.
        :param indices: Indices of envs whose method to call
        :param method_args: Any positional arguments to provide in the call
        :param method_kwargs: Any keyword arguments to provide in the call
        :return: List of items returned by the environment's method call
        """
        raise NotImplementedError()

    @abstractmethod
    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """
        Check whether the environments are wrapped with a given gymnasium wrapper.

        :param wrapper_class: The wrapper class to look for
        :param indices: Indices of envs to check
        :return: True if the env is wrapped, False otherwise, for each env queried.
        """
        raise NotImplementedError()

    def step(self, actions: np.ndarray) -> VecEnvStepReturn:
        """
        Step the environments with the given actions.

        :param actions: one action per env, stacked on the first axis
        :return: observation, reward, done, information
        """
        self.step_async(actions)
        return self.step_wait()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """
        :return: one RGB image per environment, when their render mode is "rgb_array"
        """
        raise NotImplementedError

    def _renders_images(self) -> bool:
        """Whether :meth:`get_images` can return images (render mode "rgb_array"); if not, warn (as SB3 does) that it
        returns Nones."""
        if self.render_mode == "rgb_array":
            return True
        warnings.warn(
            f"The render mode is {self.render_mode}, but this method assumes it is `rgb_array` to obtain images.",
            stacklevel=3,  # get_images()'s caller
        )
        return False

    def has_attr(self, attr_name: str) -> bool:
        """
        Check whether the environments (or their wrappers) have an attribute.

        :param attr_name: The name of the attribute to look for
        :return: True if the first environment has it
        """
        try:
            self.get_attr(attr_name, indices=0)
            return True
        except AttributeError:
            return False

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """
        Render the environments.

        The render mode is chosen when an env is made (gymnasium >= 0.26); ``mode`` is kept for
        backward compatibility and must match it, except that "human" may be asked of
        "rgb_array" envs (their images are tiled and shown with OpenCV).

        :param mode: the rendering type, by default the envs' own ``render_mode``
        :return: the tiled image in "rgb_array" mode, else None
        """
        if mode == "human" and self.render_mode != mode:
            if self.render_mode != "rgb_array":
                warnings.warn(
                    f"You tried to render a VecEnv with mode='{mode}' "
                    "but the render mode defined when initializing the environment must be "
                    f"'human' or 'rgb_array', not '{self.render_mode}'.",
                    stacklevel=2,
                )
                return None
        elif mode and self.render_mode != mode:
            warnings.warn(
                f"Starting from gymnasium v0.26, render modes are determined when the environment is made. "
                f"The mode passed to render() ({mode}) must be the environment's render mode "
                f"({self.render_mode}), which is not the case.",
                stacklevel=2,
            )
            return None

        mode = mode or self.render_mode
        if mode is None:
            warnings.warn("You tried to call render() but no `render_mode` was passed to the env constructor.", stacklevel=2)
            return None

        if self.render_mode == "human":
            # The envs show themselves (this may not work from subprocesses)
            self.env_method("render")
            return None

        if mode in ("rgb_array", "human"):
            images = self.get_images()
            big_image = tile_images(images)  # type: ignore[arg-type]
            if mode == "rgb_array":
                return big_image
            try:
                import cv2
            except ImportError:
                warnings.warn(
                    "Showing 'rgb_array' images in 'human' mode needs OpenCV (`pip install opencv-python`).", stacklevel=2
                )
                return None
            cv2.imshow("vecenv", big_image[:, :, ::-1])
            cv2.waitKey(1)
            return None

        # Other render modes: let the envs do it, return nothing
        self.env_method("render")
        return None

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """
        Set the seeds used by the next :meth:`reset`: env ``i`` gets ``seed + i``.

        Since gymnasium 0.26 envs are seeded through ``reset(seed=...)``, so the seeds take
        effect at the next call to ``reset()`` only (automatic resets inside ``step()`` are not
        seeded again: the env's generator just continues).

        :param seed: The random seed. May be None for a random one (drawn from ``np.random``).
        :return: the seed of each env
        """
        if seed is None:
            # Still draw a seed so that the envs get distinct, consecutive seeds
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._seeds = [seed + idx for idx in range(self.num_envs)]
        return self._seeds

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """
        Set the ``options`` passed to the next :meth:`reset` only (each env's ``reset(options=...)``).

        :param options: one dict for every env, or a list with one dict per env
        """
        if options is None:
            options = {}
        # Copies, so that envs never share (and mutate) one options dict
        if isinstance(options, dict):
            self._options = deepcopy([options] * self.num_envs)
        else:
            self._options = deepcopy(list(options))

    @property
    def unwrapped(self) -> VecEnv:
        """The innermost VecEnv, below all VecEnvWrappers."""
        if isinstance(self, VecEnvWrapper):
            return self.venv.unwrapped
        return self

    def getattr_depth_check(self, name: str, already_found: bool) -> str | None:
        """
        Check whether an attribute reference is hidden by one of a wrapper above.

        :param name: name of attribute to check for
        :param already_found: whether this attribute has already been found in a wrapper
        :return: name of module whose attribute is being shadowed, if any.
        """
        if hasattr(self, name) and already_found:
            return f"{type(self).__module__}.{type(self).__name__}"
        return None

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        """
        Convert the flexible ``indices`` argument into an iterable of env indices.

        :param indices: None (all envs), one index, or several
        :return: the env indices
        """
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return indices


class VecEnvWrapper(VecEnv):
    """
    Base class for the wrappers of a vectorized environment.

    Attributes this wrapper does not have are looked up in the wrapped VecEnv, recursively
    (``vec_normalize.envs`` reaches the DummyVecEnv below it). The wrapped object may be
    any VecEnv-like object (see :func:`is_vec_env_like`).

    :param venv: the vectorized environment to wrap
    :param observation_space: the observation space (can be None to load from venv)
    :param action_space: the action space (can be None to load from venv)
    """

    def __init__(
        self,
        venv: VecEnv,
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
    ):
        if not is_vec_env_like(venv):
            raise TypeError(
                f"{type(self).__name__} wraps a vectorized environment (a VecEnv), got {type(venv).__name__}. "
                "Wrap a single gymnasium env first, e.g. DummyVecEnv([lambda: env]) or make_vec_env(env_id)."
            )
        self.venv = venv
        super().__init__(
            num_envs=venv.num_envs,
            observation_space=observation_space or venv.observation_space,
            action_space=action_space or venv.action_space,
        )
        self.class_attributes = dict(inspect.getmembers(self.__class__))

    # The reset infos live in the innermost VecEnv, which does the resets
    @property
    def reset_infos(self) -> list[dict[str, Any]]:  # type: ignore[override]
        venv = self.__dict__.get("venv")
        if venv is not None and hasattr(venv, "reset_infos"):
            return venv.reset_infos
        return self.__dict__.get("_own_reset_infos", [])

    @reset_infos.setter
    def reset_infos(self, value: list[dict[str, Any]]) -> None:
        self.__dict__["_own_reset_infos"] = value

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    @abstractmethod
    def reset(self) -> VecEnvObs:
        pass

    @abstractmethod
    def step_wait(self) -> VecEnvStepReturn:
        pass

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        return self.venv.seed(seed)

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        return self.venv.set_options(options)

    def close(self) -> None:
        return self.venv.close()

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.venv.render(mode=mode)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self.venv.get_images()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.venv.get_attr(attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        return self.venv.set_attr(attr_name, value, indices)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self.venv.env_is_wrapped(wrapper_class, indices=indices)

    def __getattr__(self, name: str) -> Any:
        """
        Find an attribute in the wrapped venv(s) if this wrapper does not have it.

        :param name: name of the attribute
        :return: the attribute of the first VecEnv below that has it
        """
        if name in ("venv", "class_attributes") or name.startswith("__"):
            # Not set yet (during unpickling or __init__): no recursion through self.venv
            raise AttributeError(f"'{type(self).__name__}' object has no attribute '{name}'")
        blocked_class = self.getattr_depth_check(name, already_found=False)
        if blocked_class is not None:
            own_class = f"{type(self).__module__}.{type(self).__name__}"
            raise AttributeError(
                f"Error: Recursive attribute lookup for {name} from {own_class} is "
                f"ambiguous and hides attribute from {blocked_class}"
            )
        return self.getattr_recursive(name)

    def _get_all_attributes(self) -> dict[str, Any]:
        """
        :return: all (inherited) instance and class attributes of this wrapper
        """
        all_attributes = self.__dict__.copy()
        all_attributes.update(self.class_attributes)
        return all_attributes

    def getattr_recursive(self, name: str) -> Any:
        """
        Look for an attribute in this wrapper, then in the wrapped VecEnvs.

        :param name: name of attribute to look for
        :return: attribute
        """
        if name in self._get_all_attributes():
            return getattr(self, name)
        if hasattr(self.venv, "getattr_recursive"):
            # The child is a wrapper: skip its own depth check, already done from the top
            return self.venv.getattr_recursive(name)
        return getattr(self.venv, name)

    def getattr_depth_check(self, name: str, already_found: bool) -> str | None:
        """
        See :meth:`VecEnv.getattr_depth_check`.

        :param name: name of attribute to check for
        :param already_found: whether this attribute has already been found in a wrapper
        :return: name of module whose attribute is being shadowed, if any.
        """
        all_attributes = self._get_all_attributes()
        found_here = name in all_attributes
        if found_here and already_found:
            return f"{type(self).__module__}.{type(self).__name__}"
        child_check = getattr(self.venv, "getattr_depth_check", None)
        if child_check is None:
            # A foreign VecEnv-like object: the end of the chain
            if (found_here or already_found) and hasattr(self.venv, name):
                return f"{type(self.venv).__module__}.{type(self.venv).__name__}"
            return None
        return child_check(name, already_found or found_here)


class CloudpickleWrapper:
    """
    Serialize its content with cloudpickle (multiprocessing alone would use pickle, which
    cannot send lambdas and closures to a subprocess).

    :param var: the variable you wish to wrap for pickling with cloudpickle
    """

    def __init__(self, var: Any):
        self.var = var

    def __getstate__(self) -> Any:
        return cloudpickle.dumps(self.var)

    def __setstate__(self, var: Any) -> None:
        self.var = cloudpickle.loads(var)
