"""Check that a custom environment follows the gymnasium API and suits Stable-Baselines3-style algorithms."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.vec_env.util import check_for_nested_spaces

__all__ = ["check_env"]


def _fail(message: str) -> None:
    """Raise the checker's error (an AssertionError, as SB3's checker raises, that survives ``python -O``)."""
    raise SbxFastInputError(message)


def _warn(message: str) -> None:
    warnings.warn(message, UserWarning, stacklevel=3)


def _is_numpy_array_space(space: spaces.Space) -> bool:
    """
    :param space: a space
    :return: False if the space is not one numpy array (Dict and Tuple spaces)
    """
    return not isinstance(space, (spaces.Dict, spaces.Tuple))


def _is_goal_env(env: gym.Env) -> bool:
    """
    :param env: an env
    :return: True if the env follows the goal-conditioned convention (it has ``compute_reward()``)
    """
    return hasattr(env.unwrapped, "compute_reward")


def _is_image_space_channels_first(observation_space: spaces.Box) -> bool:
    """Guess whether an image space has its channels first: the smallest dimension is the channel one."""
    smallest_dimension = int(np.argmin(observation_space.shape))
    if smallest_dimension == 1:
        _warn("Treating image space as channels-last, while second dimension was smallest of the three.")
    return smallest_dimension == 0


def _check_image_input(observation_space: spaces.Box, key: str = "") -> None:
    """Warn when a space that looks like an image does not suit a CNN policy (dtype, bounds, resolution)."""
    if observation_space.dtype != np.uint8:
        _warn(
            f"It seems that your observation {key} is an image but its `dtype` "
            f"is ({observation_space.dtype}) whereas it has to be `np.uint8`. "
            "If your observation is not an image, we recommend you to flatten the observation "
            "to have only a 1D vector"
        )
    if np.any(observation_space.low != 0) or np.any(observation_space.high != 255):
        _warn(
            f"It seems that your observation space {key} is an image but the "
            "upper and lower bounds are not in [0, 255]. "
            "Because the CNN policy normalize automatically the observation "
            "you may encounter issue if the values are not in that range."
        )
    non_channel_idx = -1 if _is_image_space_channels_first(observation_space) else 0
    if observation_space.shape[non_channel_idx] < 36 or observation_space.shape[1] < 36:
        _warn(
            "The minimal resolution for an image is 36x36 for the default `CnnPolicy`. "
            "You might need to use a custom features extractor."
        )


def _nonzero_start(space: spaces.Space) -> bool:
    """A Discrete or MultiDiscrete space whose values do not start at 0 (SB3 warns about both)."""
    return isinstance(space, (spaces.Discrete, spaces.MultiDiscrete)) and bool(np.any(np.asarray(space.start) != 0))


def _check_unsupported_spaces(env: gym.Env, observation_space: spaces.Space, action_space: spaces.Space) -> bool:
    """
    Warn about observation and action spaces the algorithms do not support.

    :return: True if the observation space is so unusual that the remaining checks are skipped
    """
    should_skip = False
    # Graph and Sequence spaces inside a Dict or a Tuple are reported as the top-level ones (as SB3 does).
    inner = ()
    if isinstance(observation_space, (spaces.Dict, spaces.Tuple)):
        inner = tuple(observation_space.spaces.values() if isinstance(observation_space, spaces.Dict) else observation_space)
    sequence_space = isinstance(observation_space, spaces.Sequence) or any(isinstance(s, spaces.Sequence) for s in inner)
    graph_space = isinstance(observation_space, spaces.Graph) or any(isinstance(s, spaces.Graph) for s in inner)
    if isinstance(observation_space, spaces.Dict):
        nested_dict = False
        for key, space in observation_space.spaces.items():
            if isinstance(space, spaces.Dict):
                nested_dict = True
            elif _nonzero_start(space):
                _warn(
                    f"{type(space).__name__} observation space (key '{key}') with a non-zero start ({space.start}) "
                    "is not supported. "
                    "You can use a wrapper or update your observation space."
                )
        if nested_dict:
            _warn(
                "Nested observation spaces are not supported (Dict spaces inside Dict space). "
                "You should flatten it to have only one level of keys. "
                "For example, `dict(space1=dict(space2=Box(), space3=Box()), spaces4=Discrete())` "
                "is not supported but `dict(space2=Box(), spaces3=Box(), spaces4=Discrete())` is."
            )

    if isinstance(observation_space, spaces.MultiDiscrete) and len(observation_space.nvec.shape) > 1:
        _warn(
            f"The MultiDiscrete observation space uses a multidimensional array {observation_space.nvec} "
            "which is not supported. Please convert it to a 1D array using a wrapper."
        )
        should_skip = True

    if isinstance(observation_space, spaces.Tuple):
        _warn(
            "The observation space is a Tuple, this is currently not supported. "
            "However, you can convert it to a Dict observation space "
            "(cf. https://gymnasium.farama.org/api/spaces/composite/#dict), which is supported."
        )
        should_skip = True

    if _nonzero_start(observation_space):
        _warn(
            f"{type(observation_space).__name__} observation space with a non-zero start ({observation_space.start}) "
            "is not supported. "
            "You can use a wrapper or update your observation space."
        )
        should_skip = True

    if sequence_space:
        _warn("Sequence observation space is not supported. You can pad your observation to have a fixed size instead.")
        should_skip = True

    if graph_space:
        _warn("Graph observation space is not supported. Note: the checks for returned values are skipped.")
        should_skip = True

    if type(observation_space).__name__ == "OneOf":  # gymnasium >= 1.0
        _warn("OneOf observation space is not supported. Note: the checks for returned values are skipped.")
        should_skip = True

    if isinstance(action_space, spaces.MultiDiscrete) and len(action_space.nvec.shape) > 1:
        _warn(
            f"The MultiDiscrete action space uses a multidimensional array {action_space.nvec} "
            "which is not supported. Please convert it to a 1D array using a wrapper."
        )

    if _nonzero_start(action_space):
        _warn(
            f"{type(action_space).__name__} action space with a non-zero start ({action_space.start}) is not supported. "
            "You can use a wrapper or update your action space."
        )

    if not _is_numpy_array_space(action_space):
        _warn(
            "The action space is not based off a numpy array. Typically this means it's either a Dict or Tuple space. "
            "This type of action space is currently not supported. You should try to flatten the "
            "action using a wrapper."
        )
    return should_skip


def _check_nan(env: gym.Env) -> None:
    """Warn if the env returns NaN or inf in its observations or rewards, over a few random steps."""

    def _has_invalid(value: Any) -> bool:
        if isinstance(value, dict):
            return any(_has_invalid(sub_value) for sub_value in value.values())
        if isinstance(value, tuple):
            return any(_has_invalid(sub_value) for sub_value in value)
        array = np.asarray(value)
        return bool(np.issubdtype(array.dtype, np.number) and not np.all(np.isfinite(array)))

    obs, _ = env.reset()
    if _has_invalid(obs):
        _warn("The observation returned by `reset()` contains NaN or inf values.")
        return
    for _ in range(10):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        if _has_invalid(obs):
            _warn("The observation returned by `step()` contains NaN or inf values.")
            return
        if _has_invalid(reward):
            _warn(f"The reward returned by `step()` is not finite: {reward}.")
            return
        if terminated or truncated:
            env.reset()


def _check_goal_env_obs(obs: dict, observation_space: spaces.Space, method_name: str) -> None:
    """
    Check that an env with ``compute_reward()`` (formerly a gym.GoalEnv) has at least the keys
    ``observation``, ``achieved_goal`` and ``desired_goal``.
    """
    if not isinstance(observation_space, spaces.Dict):
        _fail("Goal conditioned envs (previously gym.GoalEnv) require the observation space to be gymnasium.spaces.Dict")
    if len(observation_space.spaces) < 3:
        _fail(
            "A goal conditioned env must contain at least 3 observation keys: `observation`, `achieved_goal`, and "
            f"`desired_goal`. The current observation contains {len(observation_space.spaces)} keys: "
            f"{list(observation_space.spaces.keys())}"
        )
    for key in ["achieved_goal", "desired_goal"]:
        if key not in observation_space.spaces:
            _fail(
                f"The observation returned by the `{method_name}()` method of a goal-conditioned env requires the '{key}' "
                "key to be part of the observation dictionary. "
                f"Current keys are {list(observation_space.spaces.keys())}"
            )


def _check_goal_env_compute_reward(obs: dict[str, Any], env: gym.Env, reward: float, info: dict[str, Any]) -> None:
    """Check that the reward is the one of ``compute_reward()`` and that it is vectorized."""
    compute_reward = env.unwrapped.compute_reward  # type: ignore[attr-defined]
    achieved_goal, desired_goal = obs["achieved_goal"], obs["desired_goal"]
    if reward != compute_reward(achieved_goal, desired_goal, info):
        _fail("The reward was not computed with `compute_reward()`")

    achieved_goal, desired_goal = np.array(achieved_goal), np.array(desired_goal)
    batch_achieved_goals = np.array([achieved_goal, achieved_goal])
    batch_desired_goals = np.array([desired_goal, desired_goal])
    if len(achieved_goal.shape) == 0:
        batch_achieved_goals = batch_achieved_goals.reshape(2, 1)
        batch_desired_goals = batch_desired_goals.reshape(2, 1)
    batch_infos = np.array([info, info])
    rewards = np.asarray(compute_reward(batch_achieved_goals, batch_desired_goals, batch_infos))
    if rewards.shape != (2,):
        _fail(f"Unexpected shape for vectorized computation of reward: {rewards.shape} != (2,)")
    if rewards[0] != reward:
        _fail(f"Vectorized computation of reward differs from single computation: {rewards[0]} != {reward}")


def _check_obs(obs: tuple | dict | np.ndarray | int, observation_space: spaces.Space, method_name: str) -> None:
    """
    Check that an observation returned by the env belongs to its observation space,
    with a message that says how it does not (type, shape, dtype or bounds).
    """
    if not isinstance(observation_space, spaces.Tuple) and isinstance(obs, tuple):
        _fail(f"The observation returned by the `{method_name}()` method should be a single value, not a tuple")

    if isinstance(observation_space, spaces.Discrete):
        # gymnasium's Discrete.sample() returns a np.int64, so numpy integers are fine
        if not np.issubdtype(type(obs), np.integer):
            _fail(f"The observation returned by `{method_name}()` method must be an int, got {type(obs).__name__}")
    elif _is_numpy_array_space(observation_space) and not isinstance(obs, np.ndarray):
        _fail(
            f"The observation returned by `{method_name}()` method must be a numpy array, got {type(obs).__name__}. "
            "Return np.array(obs, dtype=observation_space.dtype)."
        )

    if isinstance(obs, np.ndarray):
        if observation_space.shape != obs.shape:
            _fail(
                f"The observation returned by the `{method_name}()` method does not match the shape "
                f"of the given observation space {observation_space}. "
                f"Expected: {observation_space.shape}, actual shape: {obs.shape}"
            )
        if not np.can_cast(obs.dtype, observation_space.dtype):
            _fail(
                f"The observation returned by the `{method_name}()` method does not match the data type (cannot cast) "
                f"of the given observation space {observation_space}. "
                f"Expected: {observation_space.dtype}, actual dtype: {obs.dtype}"
            )
        if isinstance(observation_space, spaces.Box):
            lower_bounds, upper_bounds = observation_space.low, observation_space.high
            invalid_indices = np.where(np.logical_or(obs < lower_bounds, obs > upper_bounds))
            if len(invalid_indices[0]) > 0:
                # All the invalid entries at once (every one listed, as SB3 does)
                message = (
                    f"The observation returned by the `{method_name}()` method does not match the bounds "
                    f"of the given observation space {observation_space}. \n"
                    f"{len(invalid_indices[0])} invalid indices: \n"
                )
                for index in zip(*invalid_indices, strict=True):
                    index_str = ",".join(map(str, index))
                    message += (
                        f"Expected: {lower_bounds[index]} <= obs[{index_str}] <= {upper_bounds[index]}, "
                        f"actual value: {obs[index]} \n"
                    )
                _fail(message)

    if not observation_space.contains(obs):
        _fail(
            f"The observation returned by the `{method_name}()` method does not match the given observation space "
            f"{observation_space}: {obs!r}"
        )


def _check_box_obs(observation_space: spaces.Box, key: str = "") -> None:
    """
    Check that a ``Box()`` observation space is correctly formatted: images big enough and of
    the right dtype, and a shape the default policies handle (warn the user if not).
    """
    if len(observation_space.shape) == 3:
        _check_image_input(observation_space, key)

    if len(observation_space.shape) not in [1, 3]:
        _warn(
            f"Your observation {key} has an unconventional shape (neither an image, nor a 1D vector). "
            "We recommend you to flatten the observation "
            "to have only a 1D vector or use a custom policy to properly process the data."
        )


def _check_structured_obs(obs: Any, observation_space: spaces.Space, method_name: str) -> None:
    """Check an observation of a Dict or Tuple space element by element, naming the faulty key."""
    if isinstance(observation_space, spaces.Dict):
        if not isinstance(obs, dict):
            _fail(f"The observation returned by `{method_name}()` must be a dictionary, got {type(obs).__name__}")
        if obs.keys() != observation_space.spaces.keys():
            _fail(
                f"The observation keys returned by `{method_name}()` must match the observation "
                f"space keys: {obs.keys()} != {observation_space.spaces.keys()}"
            )
        items = [(key, obs[key], observation_space.spaces[key]) for key in observation_space.spaces]
    elif isinstance(observation_space, spaces.Tuple):
        if not isinstance(obs, tuple):
            _fail(f"The observation returned by `{method_name}()` must be a tuple, got {type(obs).__name__}")
        if len(obs) != len(observation_space.spaces):
            _fail(
                f"The observation returned by `{method_name}()` has {len(obs)} elements, "
                f"the observation space has {len(observation_space.spaces)}"
            )
        items = [(index, obs[index], space) for index, space in enumerate(observation_space.spaces)]
    else:
        _check_obs(obs, observation_space, method_name)
        return
    for key, sub_obs, sub_space in items:
        try:
            _check_structured_obs(sub_obs, sub_space, method_name)
        except AssertionError as error:
            raise SbxFastInputError(f"Error while checking key={key}: {error}") from error


def _check_returned_values(env: gym.Env, observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """
    Check the returned values by the env when calling `.reset()` or `.step()` methods.
    """
    reset_returns = env.reset()
    if not isinstance(reset_returns, tuple):
        _fail("`reset()` must return a tuple (obs, info)")
    if len(reset_returns) != 2:
        _fail(f"`reset()` must return a tuple of size 2 (obs, info), not {len(reset_returns)}")
    obs, info = reset_returns
    if not isinstance(info, dict):
        _fail(f"The second element of the tuple return by `reset()` must be a dictionary not {info}")

    if _is_goal_env(env):
        _check_goal_env_obs(obs, observation_space, "reset")
    _check_structured_obs(obs, observation_space, "reset")

    action = action_space.sample()
    data = env.step(action)
    if len(data) != 5:
        _fail(
            "The `step()` method must return five values: "
            f"obs, reward, terminated, truncated, info. Actual: {len(data)} values returned."
        )
    obs, reward, terminated, truncated, info = data

    if _is_goal_env(env):
        _check_goal_env_obs(obs, observation_space, "step")
    _check_structured_obs(obs, observation_space, "step")

    # int is allowed: the reward is cast to float
    if not isinstance(reward, (float, int)):
        _fail(f"The reward returned by `step()` must be a float, got {type(reward).__name__}")
    if not isinstance(terminated, bool):
        _fail(f"The `terminated` signal must be a boolean, got {type(terminated).__name__}")
    if not isinstance(truncated, bool):
        _fail(f"The `truncated` signal must be a boolean, got {type(truncated).__name__}")
    if not isinstance(info, dict):
        _fail(f"The `info` returned by `step()` must be a python dictionary, got {type(info).__name__}")

    if _is_goal_env(env):
        _check_goal_env_compute_reward(obs, env, float(reward), info)


def _check_spaces(env: gym.Env) -> None:
    """
    Check that the observation and action spaces are defined and inherit from gymnasium.spaces.Space. For
    envs that follow the goal-conditioned standard (previously, the gym.GoalEnv interface) we check
    the observation space is gymnasium.spaces.Dict
    """
    gym_spaces = "cf. https://gymnasium.farama.org/api/spaces/"
    if not hasattr(env, "observation_space"):
        _fail(f"You must specify an observation space ({gym_spaces})")
    if not hasattr(env, "action_space"):
        _fail(f"You must specify an action space ({gym_spaces})")
    if not isinstance(env.observation_space, spaces.Space):
        _fail(f"The observation space must inherit from gymnasium.spaces ({gym_spaces}), got {env.observation_space!r}")
    if not isinstance(env.action_space, spaces.Space):
        _fail(f"The action space must inherit from gymnasium.spaces ({gym_spaces}), got {env.action_space!r}")
    if _is_goal_env(env) and not isinstance(env.observation_space, spaces.Dict):
        _fail("Goal conditioned envs (previously gym.GoalEnv) require the observation space to be gymnasium.spaces.Dict")


def _check_render(env: gym.Env, warn: bool = False) -> None:
    """
    Check the instantiated render mode (if any) by calling the `render()`/`close()`
    method of the environment.

    :param env: The environment to check
    :param warn: Whether to output additional warnings
    """
    render_modes = env.metadata.get("render_modes")
    if render_modes is None and warn:
        _warn(
            "No render modes was declared in the environment "
            "(env.metadata['render_modes'] is None or not defined), "
            "you may have trouble when calling `.render()`."
        )
    # Only the current render mode can be checked: others need a new env
    if env.render_mode:
        env.render()
    env.close()


def check_env(env: gym.Env, warn: bool = True, skip_render_check: bool = True) -> None:
    """
    Check that an environment follows Gym API.
    This is particularly useful when using a custom environment.
    Please take a look at https://gymnasium.farama.org/api/env/
    for more information about the API.

    It also optionally check that the environment is compatible with Stable-Baselines.
    A broken contract raises an ``AssertionError`` (``sbx_fast.common.errors.SbxFastInputError``)
    whose message says what is wrong, e.g. an observation whose shape, dtype or bounds do not
    match the observation space; what may only work badly is reported with warnings.

    :param env: The Gym environment that will be checked
    :param warn: Whether to output additional warnings
        mainly related to the interaction with Stable Baselines
    :param skip_render_check: Whether to skip the checks for the render method.
        True by default (useful for the CI)
    """
    if not isinstance(env, gym.Env):
        _fail(
            f"Your environment must inherit from the gymnasium.Env class, got {type(env).__name__} "
            "(cf. https://gymnasium.farama.org/api/env/). A VecEnv cannot be checked: check one of its envs."
        )

    _check_spaces(env)
    observation_space = env.observation_space
    action_space = env.action_space

    try:
        env.reset(seed=0)
    except TypeError as error:
        raise TypeError("The reset() method must accept a `seed` parameter") from error

    # A warning means that the environment may run but not work properly with the algorithms
    if warn:
        should_skip = _check_unsupported_spaces(env, observation_space, action_space)
        if should_skip:
            _warn(f"Your observation space {observation_space} is not supported: skipping the remaining checks.")
            return

        obs_spaces = observation_space.spaces if isinstance(observation_space, spaces.Dict) else {"": observation_space}
        for key, space in obs_spaces.items():
            if isinstance(space, spaces.Box):
                _check_box_obs(space, key)

        # Non-normalized action spaces lead to hard-to-debug issues
        if isinstance(action_space, spaces.Box) and (
            np.any(np.abs(action_space.low) != np.abs(action_space.high))
            or np.any(action_space.low != -1)
            or np.any(action_space.high != 1)
        ):
            _warn(
                "We recommend you to use a symmetric and normalized Box action space (range=[-1, 1]) "
                "cf. https://stable-baselines3.readthedocs.io/en/master/guide/rl_tips.html"
            )

        if isinstance(action_space, spaces.Box):
            if not np.all(np.isfinite(np.array([action_space.low, action_space.high]))):
                _fail("Continuous action space must have a finite lower and upper bound")
            if action_space.dtype != np.dtype(np.float32):
                _warn(f"Your action space has dtype {action_space.dtype}, we recommend using np.float32 to avoid cast errors.")

    _check_returned_values(env, observation_space, action_space)

    if not skip_render_check:
        _check_render(env, warn=warn)

    try:
        check_for_nested_spaces(env.observation_space)
        _check_nan(env)
    except NotImplementedError:
        pass
