"""CMA-ES over oscillator parameters: the host form (Optuna, one episode a trial), the batched form (one compiled
call per generation) equal to the sequential evaluation, the optimizers improving a known objective, the CLI."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("optuna")
pytest.importorskip("cmaes")
jax = pytest.importorskip("jax")
jnp = jax.numpy

from sbx_fast.envs.jax_env import JaxEnv, State  # noqa: E402
from sbx_fast.envs.pendulum import Pendulum  # noqa: E402
from sbx_fast.optimize.batched import make_batch_evaluator  # noqa: E402
from sbx_fast.optimize.cmaes_batched import optimize_batched  # noqa: E402
from sbx_fast.optimize.host import optimize_host  # noqa: E402
from sbx_fast.optimize.objective import objective_of, run_episode  # noqa: E402
from sbx_fast.optimize.plot import best_so_far, plot_history  # noqa: E402
from sbx_fast.oscillators import JointSpaceOscillator, OscillatorPolicy  # noqa: E402

# --- a known objective: track a sinusoid; the optimum (return 0) is at TARGET ----------------------------

DT, STEPS = 0.05, 60
TARGET = {"omega": 4.0, "a_0": 0.6, "b_0": 0.1, "phi_0": 1.0}
TRACKER = JointSpaceOscillator(n_joints=1, variant="no_swing", omega_range=(1.0, 8.0))


def _target(t, xp=np):
    return TARGET["a_0"] * xp.sin(TARGET["omega"] * t + TARGET["phi_0"]) + TARGET["b_0"]


class TrackingEnv(gym.Env):
    """Reward ``-(a_t - target(t))^2``: an oscillator with TARGET's parameters scores 0, anything else less."""

    dt = DT
    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1), {}

    def step(self, action):
        reward = -float((np.asarray(action)[0] - _target(self.t * DT)) ** 2)
        self.t += 1
        return np.zeros(1), reward, False, self.t >= STEPS, {}


class TrackingJaxEnv(JaxEnv):
    dt, max_episode_steps = DT, STEPS
    observation_size, action_size = 1, 1

    def reset(self, rng):
        return State(pipeline_state=jnp.zeros((), jnp.int32), obs=jnp.zeros(1), reward=jnp.float32(0), done=jnp.float32(0))

    def step(self, state, action):
        t = state.pipeline_state
        reward = -((action[0] - _target(t * DT, jnp)) ** 2)
        done = (t + 1 >= STEPS).astype(jnp.float32)
        return state.replace(pipeline_state=t + 1, reward=reward.astype(jnp.float32), done=done)


def _center_value() -> float:
    center = TRACKER.bounds.mean(axis=1)
    return run_episode(TrackingEnv(), OscillatorPolicy(TRACKER, center, DT))[0]


def test_host_cmaes_improves_a_known_objective() -> None:
    assert run_episode(TrackingEnv(), OscillatorPolicy(TRACKER, TARGET, DT))[0] == pytest.approx(0.0, abs=1e-12)
    center = _center_value()
    result = optimize_host(TrackingEnv(), TRACKER, n_trials=80, seed=0, n_final_episodes=2)
    assert len(result.values) == 80 and len(result.study.trials) == 80
    assert result.best_value > 0.1 * center  # measured: -34 at the centre, -1.5 after 80 trials (seed 0)
    assert result.best_value >= max(c.mean for c in result.candidates)
    assert len(result.candidates) == 5
    policy = result.policy()
    assert run_episode(TrackingEnv(), policy)[0] == pytest.approx(result.best_value)
    with pytest.raises(ValueError, match=r"produces actions of shape \(3,\), TrackingEnv takes \(1,\)"):
        optimize_host(TrackingEnv(), JointSpaceOscillator(n_joints=3), n_trials=1)
    with pytest.raises(ValueError, match="n_trials"):
        optimize_host(TrackingEnv(), TRACKER, n_trials=0)


def test_batched_cmaes_improves_a_known_objective() -> None:
    center = _center_value()
    result = optimize_batched(TrackingJaxEnv(), TRACKER, n_trials=80, population_size=8, seed=0)
    assert len(result.values) == 80 and len(result.study.trials) == 80
    assert result.best_value > 0.1 * center  # measured: -0.97 (seed 0)
    # the batched value of the best agrees with the host episode of the same parameters
    assert run_episode(TrackingEnv(), result.policy())[0] == pytest.approx(result.best_value, rel=1e-4, abs=1e-5)


# --- the batched evaluation equals the sequential one -------------------------------------------------------


class _HangingPendulum(Pendulum):
    """Pendulum-v1 started hanging still (theta = pi), so that both forms start alike."""

    def reset(self, rng):
        state = super().reset(rng)
        th = jnp.array([jnp.pi, 0.0], jnp.float32)
        return state.replace(pipeline_state=th, obs=self._obs(th[0], th[1]))


class _HangingGym(gym.Wrapper):
    def reset(self, **kwargs):
        super().reset(**kwargs)
        self.env.unwrapped.state = np.array([np.pi, 0.0])
        return self.env.unwrapped._get_obs(), {}


def test_batched_evaluation_equals_the_sequential_one() -> None:
    steps = 100
    oscillator = JointSpaceOscillator(n_joints=1, low=-2.0, high=2.0)
    rng = np.random.default_rng(0)
    low, high = oscillator.bounds.T
    population = rng.uniform(low, high, (4, oscillator.n_params))
    evaluate = make_batch_evaluator(_HangingPendulum(), oscillator, n_episodes=2, n_steps=steps, dt=0.05)
    batched = np.asarray(evaluate(population, jax.random.key(0)))  # the whole population, one call
    env = _HangingGym(gym.make("Pendulum-v1", max_episode_steps=steps))
    sequential = [run_episode(env, OscillatorPolicy(oscillator, p, 0.05), seed=0)[0] for p in population]
    np.testing.assert_allclose(batched, sequential, rtol=2e-4)
    # a candidate's value does not depend on the others in its batch
    swapped = np.asarray(evaluate(population[::-1], jax.random.key(0)))
    np.testing.assert_allclose(swapped[::-1], batched, rtol=1e-6)


@pytest.mark.expensive
def test_batched_quadruped_evaluation_equals_the_sequential_and_the_cpu_one() -> None:
    """
    The MJX quadruped: a population in one call against its candidates one at a time (the same float32 code, to
    round-off), and against CPU MuJoCo for 10 control steps of trotting (float32 against float64: contacts made a
    substep apart drift the two apart, see tests/test_env_mjx_agreement.py). MJX compiles for minutes on a CPU.
    """
    pytest.importorskip("mujoco.mjx")
    from sbx_fast.envs.quadruped.gym_env import ElasticQuadrupedEnv
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX
    from sbx_fast.oscillators import TaskSpaceOscillator

    options = dict(episode_seconds=10 / 60, reset_noise_scale=0.0)
    oscillator = TaskSpaceOscillator()
    population = np.stack([oscillator.defaults, oscillator.defaults * [1.3, 1.0, 0.8, 1.1, 0.9]])
    evaluate = make_batch_evaluator(ElasticQuadrupedMJX(**options), oscillator)
    batched = np.asarray(evaluate(population, jax.random.key(0)))
    one_at_a_time = [float(evaluate(p[None], jax.random.key(0))[0]) for p in population]
    np.testing.assert_allclose(batched, one_at_a_time, rtol=1e-4, atol=1e-6)
    env = ElasticQuadrupedEnv(**options)
    objective = objective_of(env.task)
    cpu = [objective(run_episode(env, OscillatorPolicy(oscillator, p), seed=0)[0]) for p in population]
    np.testing.assert_allclose(batched[0], cpu[0], atol=1e-4)  # measured 2e-6
    np.testing.assert_allclose(batched, cpu, atol=1e-2)  # measured 3.5e-3 for the second (m/s)


# --- plot and CLI ------------------------------------------------------------------------------------------


def test_history_plot(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    values = np.array([0.1, -0.2, 0.3, np.nan, 0.25, 0.4])
    np.testing.assert_allclose(best_so_far(values), [0.1, 0.1, 0.3, 0.3, 0.3, 0.4])
    plot_history(values, tmp_path / "history.png", ylabel="speed", reference={"hand-tuned": 0.2})
    assert (tmp_path / "history.png").stat().st_size > 1000


def test_optimize_command(tmp_path, capsys) -> None:
    optuna = pytest.importorskip("optuna")
    pytest.importorskip("matplotlib")
    from sbx_fast.cli import main

    storage = f"sqlite:///{tmp_path / 'study.db'}"
    args = ["optimize", "--env", "Pendulum-v1", "--trials", "6", "--top-k", "2", "--final-episodes", "1"]
    args += ["--log-folder", str(tmp_path), "--storage", storage, "--no-progress-bar"]
    assert main(args) == 0
    folder = tmp_path / "optimize" / "Pendulum-v1_host_0"
    summary = json.loads((folder / "result.json").read_text())
    assert summary["trials"] == 6 and len(summary["reevaluation"]) == 2
    assert (folder / "history.png").exists()
    policy = OscillatorPolicy.load(folder / "policy.json")
    assert policy.oscillator.n_joints == 1 and math.isclose(policy.dt, 0.05)
    assert len(optuna.load_study(study_name=summary["study_name"], storage=storage).trials) == 6
    assert "trials/s" in capsys.readouterr().out
    assert main(["optimize", "--env", "Pendulum-v1", "--form", "batched", "--log-folder", str(tmp_path)]) == 2
    assert "MJX form" in capsys.readouterr().err
    assert main(["optimize", "--env", "Pendulum-v1", "--storage", f"sqlite:///{tmp_path}/no/such/dir.db"]) == 2
    assert "cannot open the Optuna storage" in capsys.readouterr().err
