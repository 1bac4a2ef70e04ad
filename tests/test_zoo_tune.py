"""``sbx-fast tune``: rl-zoo3's search spaces as data, a study in SQLite (the default) and two processes sharing
one study in a real PostgreSQL server (a throwaway cluster in a temporary folder on 127.0.0.1; .ci/run installs
Debian's postgresql, and on CI a missing server is a failure, not a skip).

The trials are tiny: SAC with learning_starts beyond the budget (no gradient step, so nothing but the networks'
set-up compiles) and one evaluation episode; what is tested is the tuning machinery, not learning.
"""

from __future__ import annotations

import contextlib
import glob
import io
import os
import shutil
import socket
import subprocess
import sys
import tempfile

import pytest

from sbx_fast.cli import main
from sbx_fast.zoo.config_file import read_hyperparameters
from sbx_fast.zoo.preprocess import preprocess_hyperparams
from sbx_fast.zoo.search_space import convert_params, load_search_space, sample_params

optuna = pytest.importorskip("optuna")

TINY = ["--algo", "sac", "--env", "Pendulum-v1", "-n", "100", "--n-evaluations", "1", "--eval-episodes", "1",
        "-params", "learning_starts:1000", "policy_kwargs:dict(net_arch=[32])", "--verbose", "0",
        "--sampler", "random", "--pruner", "none"]  # fmt: skip
# continuous parameters only: every trial's networks have the same shapes, so JAX compiles them once per process
SPACE = """sac:
  learning_rate: {type: float, low: 1.0e-4, high: 1.0e-3, log: true}
  tau: {type: float, low: 0.001, high: 0.08}
"""


@pytest.fixture
def tiny(tmp_path) -> list[str]:
    space = tmp_path / "space.yml"
    space.write_text(SPACE)
    return [*TINY, "--search-space", str(space), "-f", str(tmp_path)]


def test_search_spaces_convert_as_rl_zoo3():
    space = load_search_space("tqc")
    trial = optuna.trial.FixedTrial({"one_minus_gamma": 0.01, "batch_size_pow": 8, "learning_rate": 1e-3,
                                     "train_freq": 4, "tau": 0.02, "net_arch": "big", "n_quantiles": 5,
                                     "top_quantiles_to_drop_per_net": 2})  # fmt: skip
    hp = convert_params("tqc", sample_params(trial, space))
    assert hp == {"gamma": 0.99, "batch_size": 256, "learning_rate": 1e-3, "train_freq": 4, "gradient_steps": 4,
                  "tau": 0.02, "top_quantiles_to_drop_per_net": 2,
                  "policy_kwargs": {"net_arch": [400, 300], "n_quantiles": 5}}  # fmt: skip
    # a bound that depends on an earlier value: top_quantiles_to_drop_per_net <= min(n_quantiles - 1, 5)
    with pytest.warns(UserWarning, match=r"out of the range .*high=4"):
        sample_params(optuna.trial.FixedTrial({**trial.params, "top_quantiles_to_drop_per_net": 5}), space)
    ppo = convert_params("ppo", {"n_steps_pow": 6, "batch_size_pow": 5, "one_minus_gae_lambda": 0.05,
                                 "net_arch": "tiny", "activation_fn": "relu"})  # fmt: skip
    assert ppo == {"n_steps": 64, "batch_size": 32, "gae_lambda": 0.95,
                   "policy_kwargs": {"net_arch": {"pi": [64], "vf": [64]}, "activation_fn": "relu"}}  # fmt: skip
    dqn = convert_params("dqn", {"train_freq": 8, "subsample_steps": 3, "net_arch": "small"})
    assert dqn["gradient_steps"] == 2 and dqn["policy_kwargs"] == {"net_arch": [64, 64]}
    assert "noise_type" not in convert_params("td3", {"noise_type": None, "noise_std": 0.3})
    for algo in ("sac", "tqc", "droq", "crossq", "td3", "ddpg", "dqn", "ppo", "a2c"):
        assert load_search_space(algo)


def test_tune_in_sqlite_writes_a_ready_hyperparameter_file(tmp_path, tiny):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["tune", *tiny, "--n-trials", "2", "--n-jobs", "2"]) == 0
    assert "2 trials (2 complete, 0 pruned)" in out.getvalue()
    db = tmp_path / "sac" / "Pendulum-v1_tune.db"
    study = optuna.load_study(study_name="sac_Pendulum-v1", storage=f"sqlite:///{db}")
    assert sorted(t.number for t in study.trials) == [0, 1]
    assert all(len(t.intermediate_values) == 1 for t in study.trials)  # the evaluation reported for pruning
    folder = tmp_path / "sac" / "tune_Pendulum-v1_sac_Pendulum-v1"
    assert (folder / "history.png").stat().st_size > 0
    assert len((folder / "trials.csv").read_text().splitlines()) == 3
    best, _ = read_hyperparameters(str(folder / "best_hyperparams.yml"), "Pendulum-v1")
    assert best["learning_rate"] == study.best_trial.params["learning_rate"]
    assert best["learning_starts"] == 1000 and best["n_timesteps"] == 100
    settings = preprocess_hyperparams(best)
    assert settings.model_kwargs["policy_kwargs"] == {"net_arch": [32]}
    assert settings.model_kwargs["tau"] == study.best_trial.params["tau"]
    # a second run continues the same study, up to 3 trials in all
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["tune", *tiny, "--max-total-trials", "3"]) == 0
    assert len(optuna.load_study(study_name="sac_Pendulum-v1", storage=f"sqlite:///{db}").trials) == 3


def test_vectorized_tune_trains_each_generation_as_one_population(tmp_path, tiny):
    out = io.StringIO()
    vectorized = ["--vectorized", "4", "--n-trials", "4", "--verbose", "1", "--env-kwargs", "max_episode_steps:50"]
    with contextlib.redirect_stdout(out):  # the JAX Pendulum (50-step episodes): 4 trials, one compiled program
        assert main(["tune", *tiny, *vectorized]) == 0
    assert "4 trials in" in out.getvalue() and "1 program(s)" in out.getvalue()
    assert "4 trials (4 complete, 0 pruned)" in out.getvalue()
    db = tmp_path / "sac" / "Pendulum-v1_tune.db"
    study = optuna.load_study(study_name="sac_Pendulum-v1", storage=f"sqlite:///{db}")
    assert {t.user_attrs["generation"] for t in study.trials} == {0}
    folder = tmp_path / "sac" / "tune_Pendulum-v1_sac_Pendulum-v1"
    best, _ = read_hyperparameters(str(folder / "best_hyperparams.yml"), "Pendulum-v1")
    assert best["tau"] == study.best_trial.params["tau"] and best["n_timesteps"] == 100
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["tune", *tiny, "--env", "CartPole-v1", "--vectorized", "2"]) == 2
    assert "needs an env with a JAX form" in err.getvalue()


def _postgres_bin() -> str | None:
    found = shutil.which("initdb")
    if found:
        return os.path.dirname(os.path.realpath(found))
    candidates = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return os.path.dirname(candidates[-1]) if candidates else None


@pytest.fixture
def postgres_url():
    """A throwaway PostgreSQL cluster in a temporary folder, listening on 127.0.0.1 (stopped afterwards)."""
    bin_dir = _postgres_bin()
    if bin_dir is None:
        if os.environ.get("CI"):
            pytest.fail("PostgreSQL's initdb is missing: .ci/run installs Debian's postgresql package")
        pytest.skip("PostgreSQL's initdb/pg_ctl are not installed (Debian: apt-get install postgresql)")
    root = tempfile.mkdtemp(prefix="sbx_fast_pg_")
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses to run as root: the cluster belongs to the postgres user
        os.chmod(root, 0o755)
        shutil.chown(root, "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    data = os.path.join(root, "data")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run = lambda *cmd: subprocess.run([*as_user, *cmd], check=True, capture_output=True, timeout=60)  # noqa: E731
    try:
        run(os.path.join(bin_dir, "initdb"), "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8")
        options = f"-c listen_addresses=127.0.0.1 -p {port} -k {root} -c fsync=off"
        run(os.path.join(bin_dir, "pg_ctl"), "-D", data, "-o", options, "-l", os.path.join(root, "log"), "-w", "start")
    except subprocess.CalledProcessError as e:
        shutil.rmtree(root, ignore_errors=True)
        pytest.fail(f"could not start PostgreSQL: {e.stderr.decode()[-500:]}")
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*as_user, os.path.join(bin_dir, "pg_ctl"), "-D", data, "-m", "immediate", "stop"],
                       capture_output=True, timeout=60)  # fmt: skip
        shutil.rmtree(root, ignore_errors=True)


def test_two_processes_share_one_postgresql_study(postgres_url, tiny):
    pytest.importorskip("psycopg2")
    command = [sys.executable, "-m", "sbx_fast", "tune", *tiny, "--n-trials", "2",
               "--storage", postgres_url, "--study-name", "shared", "--no-optim-plots"]  # fmt: skip
    workers = [subprocess.Popen([*command, "--seed", str(seed)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True) for seed in (0, 100)]  # fmt: skip
    outputs = [w.communicate(timeout=240)[0] for w in workers]
    for worker, output in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, output[-3000:]
    study = optuna.load_study(study_name="shared", storage=postgres_url.replace("postgresql://", "postgresql+psycopg2://"))
    trials = study.get_trials()
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]  # none lost, none counted twice
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    by_worker: dict[str, list[int]] = {}
    for t in trials:
        by_worker.setdefault(t.user_attrs["worker"], []).append(t.number)
    assert sorted(len(numbers) for numbers in by_worker.values()) == [2, 2]  # each process ran its own two
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 4  # different seeds: different trials
    # both reports saw the shared study
    assert all("4 trials" in output or "3 trials" in output or "2 trials" in output for output in outputs)
