"""The options of ``sbx-fast train / enjoy / record-video / tune / plot``: rl-zoo3's names and meanings.

``--hyperparams`` / ``-params`` and ``--env-kwargs`` take rl-zoo3's ``key:value`` items (``key=value`` works too),
values parsed as literals (never evaluated, see literals.py). A few of sbx_fast's older spellings stay:
``--timesteps`` for ``-n/--n-timesteps``, ``--n-envs`` (overrides the file's n_envs).
"""

from __future__ import annotations

import argparse
import copy
from collections.abc import Sequence
from typing import Any

from sbx_fast.zoo.literals import parse_hyperparams

__all__ = ["KeyValues", "add_enjoy_arguments", "add_key_values", "add_train_arguments", "add_tune_arguments", "given_options"]

DEFAULT_ALGO = "sac"
DEFAULT_ENV = "Pendulum-v1"


class KeyValues(argparse.Action):
    """rl-zoo3's StoreDict: ``key:value`` items -> a dict (values parsed as literals, not evaluated)."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: str | None = None
    ) -> None:
        setattr(namespace, self.dest, parse_hyperparams(values))


def add_key_values(p: argparse.ArgumentParser, *flags: str, help: str) -> None:
    """
    Add an option of rl-zoo3's ``key:value`` items, a dict once parsed (None when not given).

    :param p: the parser
    :param flags: the option's names
    :param help: its help text
    """
    p.add_argument(*flags, nargs="+", action=KeyValues, default=None, metavar="KEY:VALUE", help=help)


def given_options(parser: argparse.ArgumentParser, argv: Sequence[str]) -> set[str]:
    """The destinations the command line sets explicitly (not by default).

    :param parser: the full parser.
    :param argv: the arguments.
    :return: the names of the options given.
    """
    quiet = copy.deepcopy(parser)
    stack = [quiet]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.dest != "help":
                action.default = argparse.SUPPRESS
                action.required = False
    try:
        namespace, _ = quiet.parse_known_args(list(argv))
    except SystemExit:
        return set()
    return set(vars(namespace))


def _common(p: argparse.ArgumentParser, algo_help: str) -> None:
    p.add_argument("--algo", default=DEFAULT_ALGO, help=algo_help)
    p.add_argument("--env", default=DEFAULT_ENV, help="gymnasium environment id (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed; -1 draws one (default: %(default)s)")
    p.add_argument("--device", default="auto", help="cpu, cuda/gpu or auto: JAX's platform (default: %(default)s)")
    p.add_argument("--verbose", type=int, default=1, help="0: summary only, 1: logs (default), 2: tracebacks too")
    p.add_argument("--gym-packages", nargs="+", default=[], help="modules to import first (they register envs)")
    add_key_values(p, "--env-kwargs", help="keyword arguments of the env's constructor")


def add_tune_arguments(p: argparse.ArgumentParser) -> None:
    """rl-zoo3's hyperparameter-optimization options (``sbx-fast tune``, and ``train -optimize``)."""
    g = p.add_argument_group("tuning (Optuna)")
    g.add_argument("--n-trials", type=int, default=500, help="trials of this process (default: %(default)s)")
    g.add_argument(
        "--max-total-trials",
        type=int,
        default=None,
        help="trials of the whole study, over all processes (counting running and pruned ones)",
    )
    g.add_argument("--n-jobs", type=int, default=1, help="parallel trials in this process (default: %(default)s)")
    g.add_argument("--sampler", default="tpe", choices=("tpe", "random", "cmaes"), help="(default: %(default)s)")
    g.add_argument("--pruner", default="median", choices=("median", "halving", "none"), help="(default: %(default)s)")
    g.add_argument("--n-startup-trials", type=int, default=10, help="random trials before the sampler and pruner act")
    g.add_argument(
        "--n-evaluations",
        type=int,
        default=None,
        help="evaluations per trial, reported for pruning (default: one per 100k steps, at least 1)",
    )
    g.add_argument(
        "--storage",
        default=None,
        help="Optuna storage URL: sqlite:///FILE (default: LOG_FOLDER/ALGO/ENV_tune.db), "
        "postgresql://USER@HOST/DB to share a study between machines, or FILE.log (journal)",
    )
    g.add_argument(
        "--vectorized",
        type=int,
        default=None,
        metavar="K",
        help="envs with a JAX form (Pendulum-v1, the MJX quadruped): ask K trials at a time and train them as one "
        "population, one compiled program per group of equal structural hyperparameters (no pruning)",
    )
    g.add_argument("--study-name", default=None, help="the study (default: ALGO_ENV)")
    g.add_argument("--no-optim-plots", action="store_true", help="do not save Optuna's plots")
    g.add_argument(
        "--search-space", default=None, help="a YAML file of search spaces overriding the shipped ones (zoo/search_spaces.yml)"
    )


def add_train_arguments(p: argparse.ArgumentParser, algo_help: str) -> None:
    """rl-zoo3's ``train.py`` options."""
    _common(p, algo_help)
    p.add_argument(
        "-n",
        "--n-timesteps",
        "--timesteps",
        dest="n_timesteps",
        type=int,
        default=-1,
        help="training steps (default: the hyperparameter file's n_timesteps)",
    )
    p.add_argument(
        "-conf",
        "--conf-file",
        default=None,
        help="an RL Zoo hyperparameter file (default: the shipped sbx_fast/zoo/hyperparams/ALGO.yml), "
        "or a run's config.yml to train that run again",
    )
    add_key_values(
        p,
        "-params",
        "--hyperparams",
        help="override hyperparameters, e.g. learning_rate:1e-3 train_freq:\"(1, 'episode')\" "
        'policy_kwargs:"dict(net_arch=[64, 64])"',
    )
    p.add_argument("--n-envs", type=int, default=None, help="override the file's n_envs")
    add_key_values(p, "--eval-env-kwargs", help="keyword arguments of the eval env (default: --env-kwargs)")
    p.add_argument("-f", "--log-folder", default="logs", help="where LOG_FOLDER/ALGO/ENV_N/ go (default: %(default)s)")
    p.add_argument("-tb", "--tensorboard-log", default="", help="tensorboard folder (default: none)")
    p.add_argument("-i", "--trained-agent", default="", help="a model .zip to continue training")
    p.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        help="evaluate every this many steps, <= 0: never (default: 25000, at most n_timesteps // 10)",
    )
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default: %(default)s)")
    p.add_argument("--n-eval-envs", type=int, default=1, help="envs of the evaluation (default: %(default)s)")
    p.add_argument("--save-freq", type=int, default=-1, help="checkpoint every this many steps (default: never)")
    p.add_argument("--save-replay-buffer", action="store_true", help="save the replay buffer with the model")
    p.add_argument("--log-interval", type=int, default=-1, help="episodes (off-policy) or rollouts between logs")
    p.add_argument("--vec-env", default="dummy", choices=("dummy", "subproc"), help="(default: %(default)s)")
    p.add_argument("-P", "--progress", action="store_true", help="show a progress bar")
    p.add_argument("-uuid", "--uuid", action="store_true", help="add a unique id to the run folder's name")
    p.add_argument(
        "-optimize", "--optimize-hyperparameters", action="store_true", help="tune instead of training (as sbx-fast tune)"
    )
    add_tune_arguments(p)


def add_enjoy_arguments(p: argparse.ArgumentParser, algo_help: str, video: bool = False) -> None:
    """rl-zoo3's ``enjoy.py`` / ``record_video.py`` options, plus ``--model PATH`` and ``--eval-episodes``."""
    _common(p, algo_help)
    p.set_defaults(algo=None, env=None, seed=None)
    p.add_argument(
        "-f", "--folder", "--log-folder", dest="folder", default="logs", help="where the runs are (default: %(default)s)"
    )
    p.add_argument("--model", default=None, help="a model zip (default: the run's, see --exp-id)")
    p.add_argument("--exp-id", type=int, default=0, help="run N of LOG_FOLDER/ALGO/ENV_N (default 0: the latest)")
    p.add_argument("-n", "--n-timesteps", type=int, default=1000, help="steps to run (default: %(default)s)")
    p.add_argument("--load-best", action="store_true", help="the run's best_model.zip")
    p.add_argument("--load-checkpoint", type=int, default=None, metavar="N", help="the checkpoint rl_model_N_steps.zip")
    p.add_argument("--load-last-checkpoint", action="store_true", help="the checkpoint with the most steps")
    p.add_argument("--deterministic", action="store_true", help="the policy's mode (the default, as rl-zoo3's)")
    p.add_argument("--stochastic", action="store_true", help="sample the actions")
    p.add_argument("--no-render", action="store_true", help="do not show the episodes")
    p.add_argument(
        "--allow-pickle",
        action="store_true",
        help="also load model files of sbx_fast 0.1, whose entries are pickled: unpickling runs code "
        "stored in the file, so only for files you trust (see SECURITY.md)",
    )
    if video:
        p.add_argument("-o", "--output-folder", default=None, help="where the video goes (default: RUN/videos)")
        p.add_argument("--fps", type=int, default=None, help="frames per second (default: the env's render_fps)")
    else:
        p.add_argument(
            "--eval-episodes",
            type=int,
            default=None,
            help="evaluate this many episodes (those of train's summary) instead of running -n steps",
        )
        p.add_argument("--render", action="store_true", help="show the episodes (needs a display; the default if any)")
        p.add_argument("--norm-reward", action="store_true", help="report VecNormalize's normalized rewards")
