"""A rating run: the Optuna study whose CMA-ES proposes the oscillators' parameters, the trial on show, and
the rating that ends it.

The study lives in an Optuna storage (``sqlite:///feedback.db``, PostgreSQL, ...): stop the app at any time
and start it again with the same ``storage`` and ``study_name`` to go on where it was (Optuna's
``CmaEsSampler`` rebuilds its state from the stored trials). A trial that was on show when the app stopped
was never rated: it is marked failed, which CMA-ES ignores, and a new one is asked for.

Each rated trial keeps, as user attributes, what the runner measured but the person never saw (the true
forward speed of a simulated trial, whether it fell): the ground truth of thesis Fig. 6.16's right panel.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sbx_fast.feedback.rater import RATINGS
from sbx_fast.feedback.runners import TrialMedia, TrialRunner
from sbx_fast.optimize.host import make_sampler
from sbx_fast.optimize.result import distributions
from sbx_fast.oscillators.base import Oscillator

__all__ = ["FeedbackSession", "RatingError", "StaleTrialError", "CurrentTrial", "run_with_rater"]


class RatingError(ValueError):
    """A rating that is not one of the five buttons' values."""


class StaleTrialError(ValueError):
    """A rating for a trial that is not the one on show (a second click, or another browser tab)."""


@dataclass
class CurrentTrial:
    """
    The trial on show.

    :param number: its number in the study
    :param params: its parameter vector
    :param media: what the runner made of it (the video of a simulated trial)
    :param trial: Optuna's trial object (ask/tell)
    """

    number: int
    params: np.ndarray
    media: TrialMedia
    trial: Any


class FeedbackSession:
    """
    CMA-ES over an oscillator's parameters with a person's ratings as the objective (maximized).

    :param runner: runs each trial (``SimulatedRunner`` or ``RobotRunner``)
    :param oscillator: the oscillator whose parameters are searched (the runner's)
    :param storage: Optuna storage URL (``sqlite:///feedback.db``); None keeps the study in memory
    :param study_name: the study's name in the storage (created, or resumed if it exists)
    :param seed: seed of CMA-ES
    :param population_size: CMA-ES's population (the thesis: 10)
    :param start: where CMA-ES starts: ``"center"`` of the search space or the hand-tuned ``"defaults"``
    """

    def __init__(
        self,
        runner: TrialRunner,
        oscillator: Oscillator,
        storage: str | None = None,
        study_name: str = "feedback",
        seed: int = 0,
        population_size: int = 10,
        start: str = "center",
    ) -> None:
        import optuna

        if int(population_size) != population_size or population_size < 2:
            raise ValueError(f"population_size must be an integer >= 2 (the thesis: 10), got {population_size}")
        self.runner, self.oscillator = runner, oscillator
        self.population_size = int(population_size)
        self._space = distributions(oscillator)
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.study = optuna.create_study(
            storage=storage,
            study_name=study_name,
            sampler=make_sampler(oscillator, seed, start, self.population_size),
            direction="maximize",
            load_if_exists=True,
        )
        stored = self.study.user_attrs.get("oscillator")
        if stored is not None and stored != oscillator.to_dict():
            raise ValueError(
                f"study {study_name!r} in {storage} searched another oscillator ({stored}); give a new --study-name "
                "or the same oscillator options"
            )
        self.study.set_user_attr("oscillator", oscillator.to_dict())
        self.study.set_user_attr("objective", "human rating (-2..2)")
        self._fail_unrated()
        self._lock = threading.RLock()
        self.current: CurrentTrial | None = None

    def _fail_unrated(self) -> None:
        """Trials left on show by a previous run were never rated: fail them (CMA-ES ignores failed trials)."""
        import optuna

        for t in self.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
            self.study.tell(t.number, state=optuna.trial.TrialState.FAIL)

    @property
    def n_rated(self) -> int:
        """Trials rated so far (this run and the ones resumed)."""
        return len(self._rated())

    def _rated(self) -> list[Any]:
        import optuna

        return self.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))

    def begin(self) -> CurrentTrial:
        """The trial on show: the current one, or a new one asked from CMA-ES and started on the runner."""
        with self._lock:
            if self.current is None:
                trial = self.study.ask(self._space)
                params = self.oscillator.check_params(trial.params)
                try:
                    media = self.runner.start(params, trial.number)
                except BaseException:
                    self.study.tell(trial, state=_failed())
                    raise
                self.current = CurrentTrial(trial.number, params, media, trial)
            return self.current

    def rate(self, number: int, rating: int) -> dict[str, Any]:
        """
        End the trial on show with a rating and tell it to CMA-ES (the next trial starts with ``begin``).

        :param number: the trial the rating is for (the one on show)
        :param rating: the button: an integer in [-2, 2]
        :return: what the runner measured during the trial (not seen by the rater)
        :raises RatingError: when the rating is not one of -2, -1, 0, 1, 2
        :raises StaleTrialError: when ``number`` is not the trial on show
        """
        if isinstance(rating, bool) or not isinstance(rating, (int, np.integer)) or int(rating) not in RATINGS:
            raise RatingError(f"a rating is one of {RATINGS} (the five buttons), got {rating!r}")
        with self._lock:
            current = self.current
            if current is None or int(number) != current.number:
                on_show = None if current is None else current.number
                raise StaleTrialError(f"trial {number} is not the one on show (trial {on_show}): reload the page")
            measured = {**current.media.truth, **self.runner.stop()}
            for key, value in measured.items():
                current.trial.set_user_attr(key, value)
            self.study.tell(current.trial, float(rating))
            self.current = None
            return measured

    def best(self) -> dict[str, Any] | None:
        """The best-rated trial so far (the latest of those that tie): number, rating and named parameters."""
        rated = self._rated()
        if not rated:
            return None
        top = max(rated, key=lambda t: (t.value, t.number))
        params = self.oscillator.check_params(top.params)
        return {"trial": top.number, "rating": int(top.value), "params": self._named(params)}

    def history(self) -> list[dict[str, Any]]:
        """Every rated trial in order: number, rating, and what the runner measured."""
        return [{"trial": t.number, "rating": int(t.value), **t.user_attrs} for t in sorted(self._rated(), key=_number)]

    def state(self) -> dict[str, Any]:
        """Everything the page shows, JSON-ready (the trial on show is started if there is none)."""
        with self._lock:
            current = self.begin()
            rated = self.n_rated
            return {
                "trial": current.number,
                "rated": rated,
                "generation": rated // self.population_size,
                "population_size": self.population_size,
                "params": self._named(current.params),
                "video": current.media.video is not None,
                "message": current.media.message,
                "best": self.best(),
                "ratings": [h["rating"] for h in self.history()],
                "study": self.study.study_name,
                "runner": self.runner.description,
            }

    def _named(self, params: np.ndarray) -> dict[str, float]:
        return {name: round(float(v), 6) for name, v in zip(self.oscillator.param_names, params, strict=True)}

    def close(self) -> None:
        """Stop a trial still running on the runner and release it (the trial stays unrated)."""
        with self._lock:
            if self.current is not None:
                self.runner.stop()
            self.runner.close()


def run_with_rater(
    session: FeedbackSession, rater: Callable[[float, bool], int], n_trials: int, callback: Callable | None = None
) -> list[dict[str, Any]]:
    """
    Rate ``n_trials`` trials without a person: ``rater(true forward speed, fell)`` gives each rating.

    :param session: the session (its runner must measure ``speed`` and ``fell``: ``SimulatedRunner``)
    :param rater: e.g. a ``SyntheticRater``
    :param n_trials: trials to rate
    :param callback: called as ``callback(trial_number, rating, measured)`` after each trial
    :return: the session's history (every rated trial)
    """
    for _ in range(int(n_trials)):
        current = session.begin()
        truth = current.media.truth
        if "speed" not in truth:
            raise ValueError("run_with_rater needs a runner that measures the true speed (SimulatedRunner)")
        rating = int(rater(truth["speed"], bool(truth.get("fell", False))))
        measured = session.rate(current.number, rating)
        if callback is not None:
            callback(current.number, rating, measured)
    return session.history()


def _number(trial: Any) -> int:
    return trial.number


def _failed() -> Any:
    import optuna

    return optuna.trial.TrialState.FAIL
