"""The command line: ``sbx-fast train`` / ``enjoy`` in-process on tiny budgets (rl-zoo3's run folder
``LOG/sac/Pendulum-v1_1/``), user mistakes (exit 2), ``--help``."""

import contextlib
import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from sbx_fast.cli import CliError, main, parse_hyperparams

TINY = [
    "--timesteps", "300", "--eval-freq", "150", "--eval-episodes", "1", "--save-freq", "150", "--progress",
    "--hyperparams", "learning_starts=100", "batch_size=32", "policy_kwargs:dict(net_arch=[32, 32], activation_fn=nn.ReLU)",
]  # fmt: skip
RUN = os.path.join("sac", "Pendulum-v1_1")


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


def _return_of(text: str) -> float:
    match = re.search(r"^return\s+(-?[\d.]+) ± [\d.]+ over", text, re.MULTILINE)
    assert match is not None, text
    return float(match.group(1))


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, str]:
    """One tiny training run (progress bar and stdout logs on), shared by the tests below."""
    log_folder = str(tmp_path_factory.mktemp("logs"))
    status, out, err = _run(["train", "--log-folder", log_folder, *TINY])
    assert status == 0, err
    return log_folder, out


def test_train_writes_model_logs_and_evaluations(trained: tuple[str, str]) -> None:
    log_folder, _ = trained
    folder = os.path.join(log_folder, RUN)
    for name in ("Pendulum-v1.zip", "best_model.zip", "progress.csv", "log.txt", "evaluations.npz", "0.monitor.csv"):
        assert os.path.isfile(os.path.join(folder, name)), name
    for name in ("config.yml", "args.yml", "env_kwargs.yml", "versions.yml", "command.txt"):
        assert os.path.isfile(os.path.join(folder, "Pendulum-v1", name)), name
    evaluations = np.load(os.path.join(folder, "evaluations.npz"))
    assert list(evaluations["timesteps"]) == [150, 300]
    assert evaluations["results"].shape == (2, 1)
    with open(os.path.join(folder, "progress.csv")) as f:
        header = f.readline()
    assert "eval/mean_reward" in header and "train/actor_loss" in header


def test_train_prints_summary(trained: tuple[str, str]) -> None:
    log_folder, out = trained
    assert "== sbx-fast train: sac on Pendulum-v1, seed 0, 300 steps" in out
    assert np.isfinite(_return_of(out))
    assert re.search(r"^learn\(\)\s+\d+ env steps/s", out, re.MULTILINE)
    assert re.search(r"^wall time\s+[\d.]+ s", out, re.MULTILINE)
    assert os.path.join(log_folder, RUN, "Pendulum-v1.zip") in out
    assert "| train/" in out  # the stdout logger at verbose 1


def test_enjoy_loads_and_evaluates_the_latest_run(trained: tuple[str, str]) -> None:
    log_folder, train_out = trained
    # by default enjoy replays the episodes of train's summary, so the two returns agree exactly
    status, out, err = _run(["enjoy", "--log-folder", log_folder, "--eval-episodes", "1"])
    assert status == 0, err
    assert os.path.join(log_folder, RUN, "Pendulum-v1.zip") in out
    assert _return_of(out) == _return_of(train_out)


def test_enjoy_with_model_path_and_best_model(trained: tuple[str, str]) -> None:
    log_folder, _ = trained
    model = os.path.join(log_folder, RUN, "Pendulum-v1")  # ".zip" may be left out, as in SAC.load
    status, out, err = _run(["enjoy", "--model", model, "--eval-episodes", "1", "--stochastic"])
    assert status == 0, err
    assert "over 1 episodes (stochastic)" in out
    status, out, err = _run(["enjoy", "--model", model, "--eval-episodes", "1", "--seed", "1"])
    assert status == 0, err
    assert _return_of(out) != _return_of(trained[1])  # other initial states
    status, out, err = _run(["enjoy", "--log-folder", log_folder, "--load-best", "--eval-episodes", "1"])
    assert status == 0, err
    assert "best_model.zip" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--algo", "nope"], "algorithm 'nope' unknown: available are sac"),
        (["train", "--env", "NoSuchEnv-v0"], "unknown environment 'NoSuchEnv-v0'"),
        (["train", "--hyperparams", "policy_kwargs=dict(net_arch=[64, 64)"], "bad hyperparameter value"),
        (["train", "--hyperparams", "learning_rate"], "bad hyperparameter 'learning_rate': expected key:value"),
        (["train", "--hyperparams", "x=__import__('os').getcwd()"], "bad hyperparameter value"),
        (["train", "--hyperparams", "learning_rat=1e-3"], "unknown hyperparameter 'learning_rat' for SAC"),
        (["train", "--hyperparams", "gamma=1.5"], "invalid hyperparameters for SAC: gamma must be in [0, 1]"),
        (["train", "--timesteps", "0"], "-n/--n-timesteps must be >= 1"),
        (["enjoy", "--model", "no/such/model.zip"], "no model file 'no/such/model.zip'"),
        (["enjoy", "--algo", "nope"], "algorithm 'nope' unknown"),
    ],
)
def test_user_mistakes_exit_2_with_one_line(tmp_path, argv: list[str], message: str) -> None:
    status, out, err = _run([*argv, "--log-folder", str(tmp_path)])
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"sbx-fast {argv[0]}: error: ")
    assert message in err
    assert not os.listdir(tmp_path)  # nothing half-written


def test_enjoy_without_a_run_says_how_to_make_one(tmp_path) -> None:
    status, _, err = _run(["enjoy", "--log-folder", str(tmp_path), "--env", "MountainCarContinuous-v0"])
    assert status == 2
    assert "no saved sac model for MountainCarContinuous-v0" in err
    assert "sbx-fast train --algo sac --env MountainCarContinuous-v0" in err


def test_enjoy_of_a_foreign_file_exits_2(tmp_path) -> None:
    bogus = tmp_path / "model.zip"
    bogus.write_bytes(b"not a zip")
    status, _, err = _run(["enjoy", "--model", str(bogus)])
    assert status == 2
    assert err.startswith("sbx-fast enjoy: error: cannot load") and "Traceback" not in err


def test_parse_hyperparams() -> None:
    parsed = parse_hyperparams([
        "learning_rate=1e-3", "train_freq=(1, 'episode')",
        "policy_kwargs=dict(net_arch=dict(pi=[64], qf=[64, 64]), log_std_init=-3)",
        "ent_coef=auto_0.1", "use_sde=False", "buffer_size:5000", "target_entropy=-2.0", "x=[dict(a=1), tuple([1, 2])]",
    ])  # fmt: skip
    assert parsed == {
        "learning_rate": 1e-3,
        "train_freq": (1, "episode"),
        "policy_kwargs": {"net_arch": {"pi": [64], "qf": [64, 64]}, "log_std_init": -3},
        "ent_coef": "auto_0.1",
        "use_sde": False,
        "buffer_size": 5000,
        "target_entropy": -2.0,
        "x": [{"a": 1}, (1, 2)],
    }
    for bad in ("dict(**{'a': 1})", "dict(a=os)", "open('f')", "dict(a=[1, 2)", "[1, 2"):
        with pytest.raises(CliError):
            parse_hyperparams([f"k={bad}"])


def test_python_m_sbx_fast_help() -> None:
    result = subprocess.run([sys.executable, "-m", "sbx_fast", "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "train" in result.stdout and "enjoy" in result.stdout


def test_algorithms_register_by_being_exported(monkeypatch: pytest.MonkeyPatch) -> None:
    import sbx_fast
    from sbx_fast.cli import resolve_algo

    class TQC(sbx_fast.SAC):
        pass

    monkeypatch.setattr(sbx_fast, "TQC", TQC, raising=False)
    assert resolve_algo("tqc") is TQC
    assert resolve_algo("SAC") is sbx_fast.SAC


def _parameters(path: str) -> list[np.ndarray]:
    import jax

    from sbx_fast import SAC

    return [np.asarray(leaf) for leaf in jax.tree_util.tree_leaves(SAC.load(path).state)]


def test_a_run_reproduces_from_its_config_bit_for_bit(trained: tuple[str, str], tmp_path) -> None:
    log_folder, _ = trained
    params = os.path.join(log_folder, RUN, "Pendulum-v1")
    with open(os.path.join(params, "config.yml")) as f:
        config = f.read()
    assert "activation_fn=th.nn.ReLU" in config and "n_timesteps: 20000" in config  # the file's budget; -n in args.yml
    status, out, err = _run(["train", "--conf-file", os.path.join(params, "config.yml"), "-f", str(tmp_path),
                             "--verbose", "0"])  # fmt: skip
    assert status == 0, err
    assert "300 steps" in out  # args.yml's -n 300, seed 0, evaluation settings
    again = os.path.join(str(tmp_path), RUN)
    for original, copy in zip(_parameters(os.path.join(log_folder, RUN, "Pendulum-v1.zip")),
                              _parameters(os.path.join(again, "Pendulum-v1.zip")), strict=True):  # fmt: skip
        np.testing.assert_array_equal(original, copy)
    np.testing.assert_array_equal(np.load(os.path.join(log_folder, RUN, "evaluations.npz"))["results"],
                                  np.load(os.path.join(again, "evaluations.npz"))["results"])  # fmt: skip


def test_enjoy_runs_steps_and_checkpoints(trained: tuple[str, str]) -> None:
    log_folder, _ = trained
    assert os.path.isfile(os.path.join(log_folder, RUN, "rl_model_150_steps.zip"))
    status, out, err = _run(["enjoy", "-f", log_folder, "--algo", "sac", "--env", "Pendulum-v1", "-n", "450",
                             "--no-render", "--load-checkpoint", "150"])  # fmt: skip
    assert status == 0, err
    assert "rl_model_150_steps.zip" in out and out.count("Episode Reward:") == 2
    assert "over 2 episodes (deterministic)" in out
    status, out, err = _run(["enjoy", "-f", log_folder, "--load-last-checkpoint", "--no-render", "-n", "10"])
    assert status == 0 and "rl_model_300_steps.zip" in out and "no episode ended in 10 steps" in out
    status, _, err = _run(["enjoy", "-f", log_folder, "--load-checkpoint", "7", "--no-render"])
    assert status == 2 and "rl_model_7_steps.zip" in err


def test_record_video(trained: tuple[str, str], tmp_path) -> None:
    pytest.importorskip("imageio")
    pytest.importorskip("imageio_ffmpeg")
    log_folder, _ = trained
    status, out, err = _run(["record-video", "-f", log_folder, "-n", "30", "-o", str(tmp_path), "--load-best"])
    assert status == 0, err
    (video,) = tmp_path.glob("*.mp4")
    assert video.stat().st_size > 1000 and "30 frames at 30 fps" in out


def test_continue_training_a_trained_agent(trained: tuple[str, str], tmp_path) -> None:
    log_folder, _ = trained
    agent = os.path.join(log_folder, RUN, "Pendulum-v1.zip")
    # learning_starts overrides the saved one (rl-zoo3 passes the hyperparameters to load): no update to compile
    status, out, err = _run(["train", "-i", agent, "-n", "100", "--eval-freq", "-1", "--eval-episodes", "1",
                             "-f", str(tmp_path), "--verbose", "0", "-params", "learning_starts:10000"])  # fmt: skip
    assert status == 0, err
    assert "400 steps" in out  # the 300 it had, and 100 more


def test_normalized_runs_keep_and_reload_their_statistics(tmp_path) -> None:
    # rl-zoo3's own sac.yml, unchanged; no gradient step (learning_starts beyond the budget): what is tested is
    # VecNormalize's file, cheaply
    zoo_file = os.path.join(os.path.dirname(__file__), "data", "rlzoo", "sac.yml")
    argv = ["train", "--conf-file", zoo_file, "-n", "60", "--eval-freq", "30", "--eval-episodes", "1",
            "-f", str(tmp_path), "--verbose", "0", "--env-kwargs", "g:9.0", "-params", "learning_starts:1000",
            "normalize:dict(norm_reward=True)", "policy_kwargs:dict(net_arch=[8])"]  # fmt: skip
    status, out, err = _run(argv)
    assert status == 0, err
    stats = tmp_path / RUN / "Pendulum-v1" / "vecnormalize.zip"
    assert stats.is_file()
    from sbx_fast.common.vec_env import DummyVecEnv, VecNormalize

    loaded = VecNormalize.load(str(stats), DummyVecEnv([lambda: __import__("gymnasium").make("Pendulum-v1")]))
    assert loaded.obs_rms.count > 60 and loaded.gamma == 0.99  # the algorithm's gamma, as rl-zoo3 passes it
    assert (tmp_path / RUN / "Pendulum-v1" / "env_kwargs.yml").read_text() == "g: 9.0\n"
    config = (tmp_path / RUN / "Pendulum-v1" / "config.yml").read_text()
    assert "learning_rate: 0.001" in config and "n_timesteps: 20000" in config and "norm_reward: true" in config
    status, enjoyed, err = _run(["enjoy", "-f", str(tmp_path), "--eval-episodes", "1", "--no-render"])
    assert status == 0, err
    assert _return_of(enjoyed) == _return_of(out)  # the same normalized observations as train's final evaluation
