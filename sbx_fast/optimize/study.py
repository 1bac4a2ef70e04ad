"""What both optimizer forms do around their CMA-ES loop: check the run's options, find the env's objective
and control period, open the Optuna study that records the trials, show progress, and record the
re-evaluation. (``sbx_fast.feedback.session`` opens its study itself: it always resumes, and refuses a stored
study of another oscillator.)"""

from __future__ import annotations

from typing import Any

from sbx_fast.optimize.objective import Objective, objective_of
from sbx_fast.optimize.result import Candidate
from sbx_fast.oscillators.base import Oscillator

__all__ = ["STARTS", "check_run_options", "check_start", "objective_and_dt", "open_study", "record_reevaluation", "trials_bar"]

# Where CMA-ES may start: the search space's middle (no prior), or the oscillator's hand-tuned defaults.
STARTS = ("center", "defaults")


def check_run_options(n_trials: Any, start: str) -> None:
    """
    :param n_trials: trials to run
    :param start: where CMA-ES starts (one of ``STARTS``)
    :raises ValueError: when ``n_trials`` is not a positive integer or ``start`` is unknown
    """
    if int(n_trials) != n_trials or n_trials < 1:
        raise ValueError(f"n_trials must be a positive integer, got {n_trials}")
    check_start(start)


def check_start(start: str) -> None:
    """
    :param start: where CMA-ES starts
    :raises ValueError: unless it is one of ``STARTS``
    """
    if start not in STARTS:
        raise ValueError(f"start must be 'center' or 'defaults', got {start!r}")


def objective_and_dt(env: Any) -> tuple[Objective, float]:
    """
    The objective of an env's task and its control period.

    :param env: the env (unwrapped gymnasium env or JAX env), with ``task`` for the elastic robots
    :return: ``objective_of(env.task)``, and the period: the task's ``config.control_dt``, else ``env.dt``,
        else 1/60 s
    """
    task = getattr(env, "task", None)
    dt = float(getattr(getattr(task, "config", None), "control_dt", 0.0) or getattr(env, "dt", 1.0 / 60.0))
    return objective_of(task), dt


def open_study(
    storage: str | None, study_name: str | None, oscillator: Oscillator, objective: Objective, sampler: Any = None
) -> Any:
    """
    Create the maximizing Optuna study of a run (or resume the named one) and record what it searches.

    :param storage: Optuna storage URL (None: in memory)
    :param study_name: the study's name in the storage; a named study that exists is resumed
    :param oscillator: the oscillator searched (stored as the study's ``oscillator`` attribute)
    :param objective: what the values mean (stored as ``objective``)
    :param sampler: Optuna's sampler (None: Optuna's default; the batched form only adds finished trials)
    :return: the study
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        storage=storage,
        study_name=study_name,
        sampler=sampler,
        direction="maximize",
        load_if_exists=study_name is not None,
    )
    study.set_user_attr("objective", objective.name)
    study.set_user_attr("oscillator", oscillator.to_dict())
    return study


def trials_bar(total: int, show: bool) -> Any:
    """
    :param total: trials the bar counts to
    :param show: False: no bar
    :return: a tqdm bar of trials, or None
    """
    if not show:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="trials", unit="trial")


def record_reevaluation(study: Any, candidates: list[Candidate]) -> None:
    """
    Store the re-evaluated candidates in the study (its ``reevaluation`` attribute, best first).

    :param study: the run's study
    :param candidates: ``top_candidates``'s answer
    """
    study.set_user_attr("reevaluation", [{"trial": c.trial, "mean": c.mean, "std": c.std} for c in candidates])
