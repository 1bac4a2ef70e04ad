"""sbx_fast.feedback: the synthetic rater, the rating session (CMA-ES population 10 through Optuna's ask/tell,
stopped and resumed from SQLite), the Flask routes, and both runners (a simulated episode's true speed; the
oscillators on a simulated robot in the fixed-rate control loop until the rating).
tests/test_feedback_browser.py drives the page in headless Chromium."""

from __future__ import annotations

import time

import numpy as np
import pytest

optuna = pytest.importorskip("optuna")
pytest.importorskip("cmaes")

from sbx_fast.feedback.rater import RATINGS, SyntheticRater, rating_of_speed  # noqa: E402
from sbx_fast.feedback.runners import TrialMedia, TrialRunner  # noqa: E402
from sbx_fast.feedback.session import FeedbackSession, RatingError, StaleTrialError, run_with_rater  # noqa: E402
from sbx_fast.optimize.result import normalize  # noqa: E402
from sbx_fast.oscillators import TaskSpaceOscillator  # noqa: E402

OSCILLATOR = TaskSpaceOscillator()
TARGET = np.array([0.8, 0.3, 0.5, 0.7, 0.4])  # the toy's best parameters, in the unit cube of the bounds


class ToyRunner(TrialRunner):
    """A trial's "speed" peaks at TARGET (0.5 m/s there); no physics, so the tests run in milliseconds."""

    description = "toy"

    def __init__(self, video: str | None = None):
        self.video, self.started, self.stopped = video, [], 0

    def start(self, params, number):
        self.started.append(number)
        speed = 0.5 - 2.0 * float(np.sum((normalize(OSCILLATOR, params) - TARGET) ** 2))
        return TrialMedia(self.video, "watch", {"speed": speed, "fell": speed < -0.3})

    def stop(self):
        self.stopped += 1
        return {"seconds": 1.5}


def test_rating_of_speed_is_the_nearest_button_clipped():
    speeds = np.array([-1.0, -0.1, 0.05, 0.12, 0.2, 0.27, 0.35, 0.5, 0.6, 3.0])
    expected = np.clip(np.rint((speeds - 0.2) / 0.15), -2, 2)
    np.testing.assert_array_equal(rating_of_speed(speeds), expected)
    assert rating_of_speed(0.2) == 0 and rating_of_speed(0.44) == 2 and rating_of_speed(-5.0) == -2
    assert isinstance(rating_of_speed(0.3), int)
    with pytest.raises(ValueError, match="step"):
        rating_of_speed(0.1, step=0.0)


def test_synthetic_rater_is_noisy_ties_and_rates_falls_worst():
    rater = SyntheticRater(noise_std=0.05, seed=1)
    ratings = [rater(0.275) for _ in range(400)]  # halfway between 0 and +1 (0.2 and 0.35): noise decides
    assert set(ratings) <= set(RATINGS) and {0, 1} <= set(ratings)
    assert 0.35 < np.mean(np.array(ratings) == 1) < 0.65
    assert rater(0.6, fell=True) == -2
    assert SyntheticRater(noise_std=0.0)(0.35) == 1  # no noise: the mapping itself
    again = SyntheticRater(noise_std=0.05, seed=1)
    assert [again(0.275) for _ in range(400)] == ratings  # seeded
    with pytest.raises(ValueError, match="fall_rating"):
        SyntheticRater(fall_rating=3)


def test_session_tells_ratings_to_cmaes_with_population_10():
    runner = ToyRunner()
    session = FeedbackSession(runner, OSCILLATOR, seed=0)
    assert isinstance(session.study.sampler, optuna.samplers.CmaEsSampler)
    assert session.study.sampler._popsize == 10
    current = session.begin()
    assert session.begin() is current and runner.started == [0]  # the trial on show stays until rated
    assert OSCILLATOR.check_params(current.params) is not None
    with pytest.raises(RatingError, match="five buttons"):
        session.rate(0, 3)
    with pytest.raises(RatingError):
        session.rate(0, 1.5)
    with pytest.raises(StaleTrialError, match="not the one on show"):
        session.rate(1, 2)
    measured = session.rate(0, 2)
    assert measured["seconds"] == 1.5 and "speed" in measured and runner.stopped == 1
    with pytest.raises(StaleTrialError):
        session.rate(0, 2)  # a second click on the same trial
    (trial,) = session.study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert trial.value == 2.0 and trial.user_attrs["speed"] == pytest.approx(measured["speed"])
    state = session.state()
    assert state["trial"] == 1 and state["rated"] == 1 and state["best"]["trial"] == 0 and state["best"]["rating"] == 2
    assert list(state["params"]) == list(OSCILLATOR.param_names) and state["ratings"] == [2]


def test_best_is_the_latest_of_the_top_ratings():
    session = FeedbackSession(ToyRunner(), OSCILLATOR, seed=0)
    for rating in (1, 2, 0, 2, -1):
        session.rate(session.begin().number, rating)
    assert session.best()["trial"] == 3 and [h["rating"] for h in session.history()] == [1, 2, 0, 2, -1]


def test_synthetic_ratings_alone_take_cmaes_toward_the_fast_gait():
    session = FeedbackSession(ToyRunner(), OSCILLATOR, seed=0)
    history = run_with_rater(session, SyntheticRater(seed=0), 100)
    speeds = np.array([h["speed"] for h in history]).reshape(10, 10).mean(1)
    assert speeds[-2:].mean() > speeds[0] + 0.1, speeds  # the generations' true speed rose from ratings only


def test_rating_run_stops_and_resumes_from_sqlite(tmp_path):
    storage = f"sqlite:///{tmp_path / 'feedback.db'}"
    first = FeedbackSession(ToyRunner(), OSCILLATOR, storage=storage, study_name="run", seed=0)
    for rating in (0, 1, -2):
        first.rate(first.begin().number, rating)
    left_on_show = first.begin().number  # the app stops while trial 3 is on show, unrated
    first.close()
    runner = ToyRunner()
    second = FeedbackSession(runner, OSCILLATOR, storage=storage, study_name="run", seed=0)
    assert second.n_rated == 3 and [h["rating"] for h in second.history()] == [0, 1, -2]
    assert second.study.trials[left_on_show].state == optuna.trial.TrialState.FAIL
    assert second.begin().number == left_on_show + 1
    second.rate(left_on_show + 1, 2)
    assert second.n_rated == 4 and second.best()["trial"] == left_on_show + 1
    with pytest.raises(ValueError, match="another oscillator"):
        FeedbackSession(ToyRunner(), TaskSpaceOscillator(gait="pronk"), storage=storage, study_name="run")


def test_flask_routes(tmp_path):
    pytest.importorskip("flask")
    from sbx_fast.feedback.app import create_app

    video = tmp_path / "trial.mp4"
    video.write_bytes(bytes(range(256)) * 8)
    session = FeedbackSession(ToyRunner(str(video)), OSCILLATOR, seed=0)
    client = create_app(session).test_client()
    page = client.get("/")
    assert page.status_code == 200
    html = page.get_data(as_text=True)
    assert all(f'id="rate-{n}"' in html for n in ("m2", "m1", "0", "p1", "p2")) and 'src="/video/0"' in html
    part = client.get("/video/0", headers={"Range": "bytes=0-99"})
    assert part.status_code == 206 and part.mimetype == "video/mp4" and len(part.data) == 100
    assert client.get("/video/5").status_code == 404
    assert client.post("/api/rate", json={"trial": 0, "rating": 7}).status_code == 400
    assert client.post("/api/rate", data="rating=2").status_code == 400
    answer = client.post("/api/rate", json={"trial": 0, "rating": -1})
    assert answer.status_code == 200 and answer.json["trial"] == 1 and answer.json["best"]["rating"] == -1
    assert client.post("/api/rate", json={"trial": 0, "rating": 1}).status_code == 409
    assert client.get("/api/state").json["rated"] == 1


@pytest.fixture(scope="module")
def quadruped():
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("mujoco")
    import sbx_fast.envs  # noqa: F401

    return gym


def test_simulated_runner_measures_the_objectives_speed(quadruped):
    from sbx_fast.feedback.runners import SimulatedRunner
    from sbx_fast.optimize.objective import objective_of, run_episode
    from sbx_fast.oscillators import OscillatorPolicy

    env = quadruped.make("sbx_fast/ElasticQuadruped-v0", episode_seconds=1.0)
    runner = SimulatedRunner(env, seed=2)
    media = runner.start(runner.oscillator.defaults, 7)
    assert media.video is None and not media.truth["fell"] and media.truth["steps"] == 60
    policy = OscillatorPolicy.for_env(env)
    expected = objective_of(env.unwrapped.task)(run_episode(env, policy, seed=2 * 100_000 + 7)[0])
    assert media.truth["speed"] == pytest.approx(expected) and expected > 0.05  # the hand-tuned trot walks forward
    assert runner.stop()["speed"] == media.truth["speed"]


def test_robot_runner_runs_the_oscillators_in_the_control_loop_until_the_rating(quadruped):
    from sbx_fast.feedback.runners import RobotRunner, SimRobot

    env = quadruped.make("sbx_fast/ElasticQuadruped-v0", episode_seconds=30.0)
    robot = SimRobot(env, seed=0)
    runner = RobotRunner(robot, TaskSpaceOscillator(), rate_hz=60, max_trial_seconds=20)
    session = FeedbackSession(runner, runner.oscillator, seed=0, start="defaults")
    current = session.begin()
    assert current.media.video is None and runner.running
    time.sleep(1.0)
    measured = session.rate(current.number, 1)  # the click stops the loop
    assert not runner.running and 40 <= measured["ticks"] <= 75 and measured["steps"] == measured["ticks"]
    assert measured["seconds"] == pytest.approx(measured["ticks"] / 60, abs=0.05)
    assert session.study.trials[0].user_attrs["ticks"] == measured["ticks"]
    short = RobotRunner(robot, TaskSpaceOscillator(), rate_hz=60, max_trial_seconds=0.2)
    short.start(TaskSpaceOscillator().defaults, 0)
    time.sleep(0.6)
    assert not short.running and short.stop()["ticks"] <= 13  # nobody rated: the loop stopped by itself
    with pytest.raises(TypeError, match="read_observation"):
        RobotRunner(object(), TaskSpaceOscillator())
    session.close()


def test_cli_errors_are_one_line(tmp_path, capsys):
    pytest.importorskip("flask")
    from sbx_fast.cli import main

    assert main(["feedback", "--robot", "nomodule", "--log-folder", str(tmp_path)]) == 2
    assert "MODULE:FUNCTION" in capsys.readouterr().err
    assert main(["feedback", "--population-size", "1"]) == 2
    assert "population-size" in capsys.readouterr().err
    assert main(["feedback", "--robot", "math:nope", "--log-folder", str(tmp_path)]) == 2
    assert "nope" in capsys.readouterr().err
