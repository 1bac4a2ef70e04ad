"""ResidualAction (the composed action, its clipping, the base action in the observation, the reset hook) and
LowPassAction (the Butterworth filter against its analytic response, and scipy under -m bench), with the env
checkers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common.env_checker import check_env
from sbx_fast.envs.lowpass import LowPassAction, butterworth2, filter_init, filter_step, frequency_response
from sbx_fast.envs.residual import BASE_ACTION_KEY, ResidualAction, clipped_sum


class RecordingEnv(gym.Env):
    """A 1-D point whose observation is its position; it records the actions it receives."""

    def __init__(self, dict_obs: bool = False):
        self.action_space = spaces.Box(np.array([-1.0, -2.0], np.float32), np.array([1.0, 2.0], np.float32))
        box = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": box}) if dict_obs else box
        self.dict_obs = dict_obs
        self.received: list[np.ndarray] = []
        self.x = np.zeros(3, np.float32)

    def _obs(self):
        return {"observation": self.x.copy()} if self.dict_obs else self.x.copy()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-1, 1, size=3).astype(np.float32)
        return self._obs(), {}

    def step(self, action):
        assert self.action_space.contains(np.asarray(action, np.float32)), action
        self.received.append(np.array(action))
        self.x = (self.x + np.concatenate([action, [0.0]])).astype(np.float32)
        return self._obs(), float(-np.abs(self.x).sum()), False, False, {}


def proportional(obs, env):
    """A base controller driving the first two coordinates to zero, out of bounds on purpose when far."""
    x = obs["observation"] if isinstance(obs, dict) else obs
    return -3.0 * np.asarray(x[:2], dtype=np.float64)


def test_clipped_sum_is_the_clipped_scaled_sum():
    base, delta = np.array([0.5, -1.5, 3.0]), np.array([1.0, -1.0, 0.2])
    out = clipped_sum(base, delta, np.array([0.4, 1.0, 2.0]), -2.0, 2.0)
    np.testing.assert_allclose(out, [0.9, -2.0, 2.0])


def test_the_env_receives_base_plus_scaled_delta_clipped_to_its_bounds():
    env = ResidualAction(RecordingEnv(), proportional, delta_scale=np.array([0.5, 1.0]))
    obs, info = env.reset(seed=3)
    x = obs[:3].astype(np.float64)
    base = np.clip(-3.0 * x[:2], [-1.0, -2.0], [1.0, 2.0])
    np.testing.assert_allclose(obs[3:], base, rtol=1e-6)
    np.testing.assert_allclose(info[BASE_ACTION_KEY], base)
    delta = np.array([1.0, -0.25], np.float32)
    obs2, _, _, _, info = env.step(delta)
    expected = np.clip(base + np.array([0.5, -0.25]), [-1.0, -2.0], [1.0, 2.0])
    np.testing.assert_allclose(env.unwrapped.received[-1], expected, rtol=1e-6)
    np.testing.assert_allclose(info["env_action"], expected)
    np.testing.assert_allclose(info[BASE_ACTION_KEY], base)
    # the next observation carries the base action for the new state
    np.testing.assert_allclose(obs2[3:], np.clip(-3.0 * obs2[:2].astype(np.float64), [-1, -2], [1, 2]), rtol=1e-6)


def test_zero_delta_runs_the_base_controller_alone():
    plain, wrapped = RecordingEnv(), ResidualAction(RecordingEnv(), proportional)
    obs, _ = plain.reset(seed=1)
    wrapped.reset(seed=1)
    for _ in range(5):
        action = np.clip(proportional(obs, plain), plain.action_space.low, plain.action_space.high)
        obs, *_ = plain.step(action.astype(np.float32))
        wrapped.step(np.zeros(2, np.float32))
    np.testing.assert_allclose(np.array(wrapped.unwrapped.received), np.array(plain.received), rtol=1e-6)


def test_dict_observation_gets_a_base_action_entry_and_custom_compose_is_used():
    calls = []

    class Base:
        def __call__(self, obs, env):
            return np.array([0.25, 0.5])

        def reset(self, obs, env):
            calls.append(obs["observation"].copy())

    env = ResidualAction(RecordingEnv(dict_obs=True), Base(), compose=lambda base, delta: base * delta)
    assert set(env.observation_space.spaces) == {"observation", BASE_ACTION_KEY}
    obs, _ = env.reset(seed=0)
    assert len(calls) == 1
    np.testing.assert_allclose(obs[BASE_ACTION_KEY], [0.25, 0.5])
    env.step(np.array([-1.0, 1.0], np.float32))
    np.testing.assert_allclose(env.unwrapped.received[-1], [-0.25, 0.5])


@pytest.mark.parametrize("dict_obs", [False, True])
def test_passes_the_env_checkers(dict_obs: bool):
    from gymnasium.utils.env_checker import check_env as gymnasium_check_env

    env = ResidualAction(RecordingEnv(dict_obs=dict_obs), proportional)
    check_env(env)
    gymnasium_check_env(env, skip_render_check=True)


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="bounded Box"):
        ResidualAction(gym.make("CartPole-v1"), proportional)
    with pytest.raises(ValueError, match="delta_scale"):
        ResidualAction(RecordingEnv(), proportional, delta_scale=np.ones(3))
    with pytest.raises(TypeError, match="callable"):
        ResidualAction(RecordingEnv(), None)  # type: ignore[arg-type]
    env = ResidualAction(RecordingEnv(), lambda obs, env: np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        env.reset(seed=0)


# --- the low-pass action filter ----------------------------------------------------------------------


def test_butterworth_gain_is_one_at_dc_half_power_at_the_cutoff_and_zero_at_nyquist():
    coefficients = butterworth2(2.0, 30.0)
    gain = np.abs(frequency_response(coefficients, np.array([0.0, 2.0, 15.0]), 30.0))
    np.testing.assert_allclose(gain, [1.0, 1.0 / np.sqrt(2.0), 0.0], atol=1e-12)
    # maximally flat: monotone decreasing between DC and Nyquist
    assert np.all(np.diff(np.abs(frequency_response(coefficients, np.linspace(0, 15, 200), 30.0))) <= 1e-12)


def test_the_filter_passes_a_slow_sine_and_attenuates_a_fast_one_as_its_response_says():
    coefficients, fs = butterworth2(2.0, 30.0), 30.0
    t = np.arange(3000) / fs
    for f in (0.5, 2.0, 6.0):
        state, out = filter_init(coefficients, np.zeros(1)), []
        for x in np.sin(2 * np.pi * f * t):
            y, state = filter_step(coefficients, state, np.array([x]))
            out.append(y[0])
        steady, phase = np.array(out[1500:]), np.exp(-2j * np.pi * f * t[1500:])  # a whole number of periods
        amplitude = 2.0 * np.abs(np.mean(steady * phase))
        np.testing.assert_allclose(amplitude, np.abs(frequency_response(coefficients, f, fs)), rtol=1e-6)


def test_the_step_response_settles_with_the_butterworth_overshoot_and_starts_at_rest():
    coefficients = butterworth2(2.0, 30.0)
    state = filter_init(coefficients, np.array([0.3]))
    y, state = filter_step(coefficients, state, np.array([0.3]))
    np.testing.assert_allclose(y, 0.3)  # at rest on a constant input, the output stays there
    state, out = filter_init(coefficients, np.zeros(1)), []
    for _ in range(200):
        y, state = filter_step(coefficients, state, np.ones(1))
        out.append(y[0])
    out = np.array(out)
    # a second-order Butterworth overshoots a step by exp(-pi) = 4.3% (analog); the digital one is close
    assert 0.03 < out.max() - 1.0 < 0.06 and abs(out[-1] - 1.0) < 1e-9


@pytest.mark.bench
def test_the_coefficients_and_output_match_scipy():
    signal = pytest.importorskip("scipy.signal")
    for cutoff, fs in [(2.0, 30.0), (5.0, 60.0), (0.3, 10.0)]:
        coefficients = butterworth2(cutoff, fs)
        b, a = signal.butter(2, cutoff, fs=fs)
        np.testing.assert_allclose(coefficients.b, b, rtol=1e-12)
        np.testing.assert_allclose((1.0, *coefficients.a), a, rtol=1e-12, atol=1e-15)
        x = np.random.default_rng(0).standard_normal(500)
        state, out = filter_init(coefficients, np.zeros(())), []
        for value in x:
            y, state = filter_step(coefficients, state, value)
            out.append(y)
        np.testing.assert_allclose(out, signal.lfilter(b, a, x), atol=1e-12)


def test_the_low_pass_wrapper_filters_what_the_env_receives():
    env = LowPassAction(RecordingEnv(), cutoff_hz=2.0, sample_hz=30.0)
    env.reset(seed=0)
    coefficients, state = butterworth2(2.0, 30.0), np.zeros((2, 2))
    rng = np.random.default_rng(1)
    for _ in range(20):
        action = rng.uniform(-0.5, 0.5, size=2).astype(np.float32)
        _, _, _, _, info = env.step(action)
        expected, state = filter_step(coefficients, state, action.astype(np.float64))
        np.testing.assert_allclose(env.unwrapped.received[-1], expected, rtol=1e-6)
        np.testing.assert_allclose(info["filtered_action"], expected, rtol=1e-6)
    env.reset(seed=0)  # the filter restarts at rest
    env.step(np.zeros(2, np.float32))
    np.testing.assert_allclose(env.unwrapped.received[-1], 0.0)
    check_env(env)
    with pytest.raises(ValueError, match="Nyquist"):
        LowPassAction(RecordingEnv(), cutoff_hz=20.0, sample_hz=30.0)
    with pytest.raises(ValueError, match="sample_hz"):
        LowPassAction(RecordingEnv())
