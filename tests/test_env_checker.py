"""check_env: SB3's checks, with errors that say what is wrong."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.env_checker import check_env


class BoxEnv(gym.Env):
    """A well-formed env; the ``obs_fn`` returns its observation, to break it in tests."""

    def __init__(self, obs_fn=None, observation_space=None, action_space=None, reward=1.0):
        self.observation_space = observation_space or spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = action_space or spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.obs_fn = obs_fn or (lambda: np.zeros(3, dtype=np.float32))
        self.reward = reward

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.obs_fn(), {}

    def step(self, action):
        return self.obs_fn(), self.reward, False, False, {}


def _no_warnings(env: gym.Env) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_valid_envs_pass():
    _no_warnings(BoxEnv())
    _no_warnings(gym.make("CartPole-v1"))
    dict_env = BoxEnv(
        obs_fn=lambda: {"a": np.zeros(3, np.float32), "b": 1},
        observation_space=spaces.Dict({"a": spaces.Box(-1.0, 1.0, (3,), np.float32), "b": spaces.Discrete(3)}),
    )
    _no_warnings(dict_env)


@pytest.mark.parametrize(
    ("obs_fn", "match"),
    [
        (lambda: np.zeros(4, dtype=np.float32), "does not match the shape"),
        (lambda: np.zeros(3, dtype=np.float64), "does not match the data type"),
        (lambda: np.array([0.0, 2.0, -3.0], dtype=np.float32), "2 invalid indices"),
        (lambda: [0.0, 0.0, 0.0], "must be a numpy array"),
        (lambda: (np.zeros(3, np.float32), {}), "not a tuple"),
    ],
)
def test_mismatched_observation_raises_clear_error(obs_fn, match):
    with pytest.raises(AssertionError, match=match):
        check_env(BoxEnv(obs_fn=obs_fn))


def test_mismatched_step_observation():
    calls = []

    def obs_fn():
        calls.append(1)
        return np.zeros(3 if len(calls) <= 2 else 5, dtype=np.float32)

    with pytest.raises(AssertionError, match=r"`step\(\)` method does not match the shape"):
        check_env(BoxEnv(obs_fn=obs_fn))


def test_dict_observation_errors_name_the_key():
    space = spaces.Dict({"a": spaces.Box(-1.0, 1.0, (3,), np.float32), "b": spaces.Discrete(3)})
    with pytest.raises(AssertionError, match="key=b.*must be an int"):
        check_env(BoxEnv(obs_fn=lambda: {"a": np.zeros(3, np.float32), "b": 1.5}, observation_space=space))
    with pytest.raises(AssertionError, match="keys returned by `reset\\(\\)` must match"):
        check_env(BoxEnv(obs_fn=lambda: {"a": np.zeros(3, np.float32)}, observation_space=space))
    with pytest.raises(AssertionError, match="must be a dictionary"):
        check_env(BoxEnv(obs_fn=lambda: np.zeros(3, np.float32), observation_space=space))


def test_api_errors():
    with pytest.raises(AssertionError, match="must inherit from the gymnasium.Env"):
        check_env(object())
    with pytest.raises(AssertionError, match="reward returned by `step\\(\\)` must be a float"):
        check_env(BoxEnv(reward="1"))

    class OldResetEnv(BoxEnv):
        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self.obs_fn()

    with pytest.raises(AssertionError, match="must return a tuple"):
        check_env(OldResetEnv())

    class NoSeedEnv(BoxEnv):
        def reset(self):
            return self.obs_fn(), {}

    with pytest.raises(TypeError, match="seed"):
        check_env(NoSeedEnv())

    class FourValuesEnv(BoxEnv):
        def step(self, action):
            return self.obs_fn(), 1.0, False, {}

    with pytest.raises(AssertionError, match="five values"):
        check_env(FourValuesEnv())

    with pytest.raises(AssertionError, match="finite lower and upper bound"), pytest.warns(UserWarning, match="symmetric"):
        check_env(BoxEnv(action_space=spaces.Box(-np.inf, np.inf, (2,), np.float32)))

    env = BoxEnv()
    env.observation_space = "not a space"
    with pytest.raises(AssertionError, match="observation space must inherit"):
        check_env(env)


def test_warnings():
    with pytest.warns(UserWarning, match="symmetric and normalized Box action space"):
        check_env(gym.make("Pendulum-v1"))
    with pytest.warns(UserWarning, match="unconventional shape"):
        check_env(BoxEnv(obs_fn=lambda: np.zeros((2, 2), np.float32), observation_space=spaces.Box(-1, 1, (2, 2), np.float32)))
    with pytest.warns(UserWarning, match="reward returned by `step\\(\\)` is not finite"):
        check_env(BoxEnv(reward=float("nan")))
    # A NaN observation is outside any Box: an error, not a warning
    with pytest.raises(AssertionError, match="does not match the given observation space"):
        check_env(
            BoxEnv(obs_fn=lambda: np.array([np.nan, 0, 0], np.float32), observation_space=spaces.Box(-np.inf, np.inf, (3,)))
        )
    with pytest.warns(UserWarning, match="Tuple"):
        check_env(BoxEnv(observation_space=spaces.Tuple((spaces.Discrete(2),)), obs_fn=lambda: (1,)))
    # warn=False stays quiet about what SB3 algorithms merely dislike
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(BoxEnv(action_space=spaces.Box(-2.0, 2.0, (2,), np.float32)), warn=False)


def test_goal_env_checks():
    class GoalEnv(BoxEnv):
        def __init__(self, consistent: bool = True):
            space = spaces.Box(-1.0, 1.0, (2,), np.float32)
            super().__init__(
                obs_fn=lambda: {k: np.zeros(2, np.float32) for k in ("observation", "achieved_goal", "desired_goal")},
                observation_space=spaces.Dict({"observation": space, "achieved_goal": space, "desired_goal": space}),
                reward=-0.0 if consistent else 3.0,
            )

        def compute_reward(self, achieved_goal, desired_goal, info):
            return -np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)

    check_env(GoalEnv())
    with pytest.raises(AssertionError, match="compute_reward"):
        check_env(GoalEnv(consistent=False))
