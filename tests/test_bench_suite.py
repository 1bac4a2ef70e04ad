"""bench/suite.py (issue 7): the argument-name table, the statistics, the report and plots on synthetic runs, and
one sbx_fast-only run of a few hundred steps. Needs neither torch nor SB3 / SBX."""

import contextlib
import importlib.util
import io
import json
import os

import pytest

from sbx_fast.cli import main as cli_main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load_suite():
    spec = importlib.util.spec_from_file_location("bench_suite", os.path.join(ROOT, "bench", "suite.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


suite = _load_suite()


def test_table_covers_every_algorithm_and_library():
    for algo in suite.ALGOS:
        assert set(suite.ARG_TABLE[algo]) == set(suite.LIBS)
        for lib, entry in suite.ARG_TABLE[algo].items():
            if entry is None:
                assert (algo, lib) in suite.NO_ALGO_REASON
            else:
                module, cls, names = entry
                assert module in ("sbx_fast", "stable_baselines3", "sb3_contrib", "sbx") and cls[0].isupper()


def test_translate_droq_to_sbx_sac():
    hp = suite.canonical_hp("droq", "Pendulum-v1", suite.parse_args(["--preset", "cpu"]))
    module, cls, kwargs = suite.translate("droq", "sbx", hp)
    assert (module, cls) == ("sbx", "SAC")
    assert kwargs["policy_kwargs"] == dict(net_arch=[256, 256], dropout_rate=0.01, layer_norm=True)
    assert kwargs["gradient_steps"] == 20 and kwargs["policy_delay"] == 20 and kwargs["learning_rate"] == 1e-3
    assert "actor_q_reduction" not in kwargs  # SBX always takes the min
    module, cls, ours = suite.translate("droq", "sbx_fast", hp)
    assert (module, cls) == ("sbx_fast", "DroQ") and ours["actor_q_reduction"] == "min"
    assert ours["policy_kwargs"] == kwargs["policy_kwargs"]
    with pytest.raises(suite.Unsupported, match="no DroQ"):
        suite.translate("droq", "sb3", hp)
    with pytest.raises(suite.Unsupported, match="always uses 'min'"):
        suite.translate("droq", "sbx", dict(hp, actor_q_reduction="mean"))


def test_translate_same_arguments_everywhere():
    args = suite.parse_args(["--preset", "gpu"])
    for algo in ("sac", "tqc", "crossq", "ppo"):
        hp = suite.canonical_hp(algo, "HalfCheetah-v5", args)
        translated = [suite.translate(algo, lib, hp)[2] for lib in suite.LIBS]
        assert all(t == translated[0] for t in translated), algo
        assert "net_arch" in translated[0]["policy_kwargs"] and "net_arch" not in translated[0]
    assert suite.translate("tqc", "sb3", suite.canonical_hp("tqc", "Pendulum-v1", args))[:2] == ("sb3_contrib", "TQC")
    table = suite.mapping_table_md({"droq": suite.canonical_hp("droq", "Pendulum-v1", args)})
    assert "`sbx.SAC(" in table and "no DroQ" in table


def test_translate_the_high_utd_rows():
    """SAC + SimbaPolicy and SAC + one reset halfway through the run, for sbx_fast and SBX alike (SB3 has neither)."""
    args = suite.parse_args(["--preset", "cpu"])
    simba = suite.canonical_hp("sac_simba", "Pendulum-v1", args)
    resets = suite.canonical_hp("sac_resets", "Pendulum-v1", args)
    assert resets["param_resets"] == [(args.learning_starts + args.steps) // 2]
    for algo, hp, name, value in (
        ("sac_simba", simba, "policy", "SimbaPolicy"),
        ("sac_resets", resets, "param_resets", resets["param_resets"]),
    ):
        (ours_module, ours_cls, ours), (sbx_module, sbx_cls, theirs) = (
            suite.translate(algo, lib, hp) for lib in ("sbx_fast", "sbx")
        )
        assert (ours_module, ours_cls, sbx_module, sbx_cls) == ("sbx_fast", "SAC", "sbx", "SAC")
        assert ours == theirs and ours[name] == value
    with pytest.raises(suite.Unsupported, match="SimbaPolicy"):
        suite.translate("sac_simba", "sb3", simba)


def test_plan_alternates_and_leaves_out_what_a_library_lacks():
    args = suite.parse_args(["--preset", "cpu", "--algos", "sac,droq", "--seeds", "0,1,2"])
    specs = suite.plan(args)
    sac = [s["runner"] for s in specs if s["algo"] == "sac"]
    assert sac[:3] == ["sbx_fast", "sbx", "sb3-cpu"] and sac[3:6] == ["sbx", "sb3-cpu", "sbx_fast"]
    assert {s["runner"] for s in specs if s["algo"] == "droq"} == {"sbx_fast", "sbx"}
    gpu = suite.parse_args(["--preset", "gpu", "--algos", "sac"])
    names = [s["runner"] for s in suite.plan(gpu) if s["env"] == "Pendulum-v1"]
    assert set(names) == {"sbx_fast", "sbx", "sbx_fast-cpu", "sbx-cpu", "sb3-cpu", "sb3-cuda", "sb3c-cpu", "sb3c-cuda"}
    pools = {s["runner"]: s["pool"] for s in suite.plan(gpu)}
    assert pools["sbx_fast"] == pools["sb3-cuda"] == "gpu" and pools["sb3-cpu"] == pools["sbx_fast-cpu"] == "cpu"
    assert [suite.runner_label(n) for n in ("sbx_fast-cpu", "sb3c-cuda", "sbx")] == [
        "sbx_fast (cpu)",
        "SB3+compile (cuda)",
        "SBX",
    ]


def test_her_and_oscillator_presets_plan_what_the_old_scripts_ran():
    """her_cost (bench/her_cost.py before) and oscillators (bench/oscillators.py before) as presets of the suite."""
    args = suite.parse_args(["--preset", "her_cost"])
    (spec,) = suite.plan(args)
    assert spec["mode"] == "her" and spec["n_envs"] == 2 and spec["chunks"] == 5 and spec["chunk_steps"] == 1000
    members = [(m["runner"], m["buffer"]) for m in spec["members"]]
    assert members == [("sbx_fast", "her"), ("sbx_fast", "plain"), ("sb3-cpu", "her"), ("sb3-cpu", "plain")]
    assert len({suite._key({**spec, **m}) for m in spec["members"]}) == 4  # --append tells the models apart
    (only_ours,) = suite.plan(suite.parse_args(["--preset", "her_cost", "--libs", "sbx_fast", "--chunk-steps", "400"]))
    assert {m["runner"] for m in only_ours["members"]} == {"sbx_fast"} and only_ours["chunk_steps"] == 400
    args = suite.parse_args(["--preset", "oscillators", "--populations", "64,512", "--jax-platform", "cuda"])
    host, batched = suite.plan(args)
    assert (host["label"], host["device"], host["pool"], host["host_trials"]) == ("host", "cpu", "cpu", 10)
    assert (batched["label"], batched["device"], batched["pool"]) == ("batched", "cuda", "gpu")
    assert batched["populations"] == [64, 512]
    assert [s["label"] for s in suite.plan(suite.parse_args(["--preset", "oscillators", "--parts", "batched"]))] == ["batched"]
    with pytest.raises(SystemExit), contextlib.redirect_stderr(io.StringIO()):
        suite.parse_args(["--preset", "oscillators", "--parts", "robot"])


def test_her_and_oscillator_reports_on_synthetic_records(tmp_path):
    base = dict(env=suite.HER_ENV, algo="dqn", seed=0, mode="her", status="ok", versions={}, device="cpu")
    per_step = {("sbx_fast", "HerReplayBuffer"): 2.5e-3, ("sbx_fast", "DictReplayBuffer"): 2.0e-3,
                ("sb3-cpu", "HerReplayBuffer"): 9.0e-3, ("sb3-cpu", "DictReplayBuffer"): 8.0e-3}  # fmt: skip
    results = [
        dict(base, runner=runner, lib=runner.split("-")[0], buffer=buffer, label=f"dqn, {buffer}",
             metrics=dict(s_per_grad_step=t))
        for (runner, buffer), t in per_step.items()
    ]  # fmt: skip
    args = suite.parse_args(["--preset", "her_cost", "--out-dir", str(tmp_path)])
    suite.write_outputs(args, suite.machine_info(), "python bench/suite.py --preset her_cost", results, plots=True)
    text = (tmp_path / "suite_her_cost.md").read_text()
    assert "| sbx_fast | HerReplayBuffer | 2.500 | 500 us |" in text and "| SB3 (cpu) | DictReplayBuffer | 8.000 |  |" in text
    assert "| SB3 (cpu) | HerReplayBuffer | 9.000 | 1000 us |" in text and "Hyperparameters" not in text
    osc = dict(env="sbx_fast/ElasticQuadruped-v0", algo="oscillators", seed=0, mode="oscillators", status="ok",
               runner="sbx_fast", lib="sbx_fast", device="cpu", versions={})  # fmt: skip
    results = [
        dict(osc, label="host", metrics=dict(form="host", population=1, trials=10, trials_per_second=1.1, seconds=9.0,
                                             device="cpu (x86_64, 1 process)")),
        dict(osc, label="batched", metrics=dict(form="batched", population=32, trials_per_second=2.2, call_seconds=14.5,
                                                compile_seconds=117.0, cmaes_ask_tell_seconds=0.0056, device="cpu (cpu)")),
    ]  # fmt: skip
    args = suite.parse_args(["--preset", "oscillators", "--out-dir", str(tmp_path)])
    suite.write_outputs(args, suite.machine_info(), "python bench/suite.py --preset oscillators", results, plots=True)
    text = (tmp_path / "suite_oscillators.md").read_text()
    assert "| host | 1 | 1.10 | 9.00 | - | - | cpu (x86_64, 1 process) |" in text
    assert "| batched | 32 | 2.20 | 14.5 | 117 | 0.006 | cpu (cpu) |" in text
    lines = (tmp_path / "suite_oscillators.jsonl").read_text().splitlines()
    assert json.loads(lines[1])["metrics"]["cmaes_ask_tell_seconds"] == 0.0056  # the old records' fields, kept


def test_core_slots_are_disjoint(monkeypatch):
    monkeypatch.setattr(suite, "usable_cores", lambda: list(range(16)))
    args = suite.parse_args(["--preset", "gpu"])
    slots = suite.core_slots(args, {"gpu", "cpu"})
    used = [c for pool in slots.values() for s in pool for c in s]
    assert len(used) == len(set(used)) and len(slots["gpu"]) == 1 and len(slots["cpu"]) == 6
    monkeypatch.setattr(suite, "usable_cores", lambda: [0, 1])
    slots = suite.core_slots(suite.parse_args(["--preset", "gpu"]), {"gpu", "cpu"})
    assert len(slots["cpu"]) == 1


def test_mean_ci():
    m, s, lo, hi = suite.mean_ci([1.0, 3.0])
    assert m == 2.0 and s == pytest.approx(2**0.5) and hi - m == pytest.approx(12.706)
    assert suite.mean_ci([5.0]) == (5.0, 0.0, 5.0, 5.0)


def test_continuity_cost_skips_episode_boundaries():
    import numpy as np
    from gymnasium import spaces

    space = spaces.Box(-1.0, 1.0, shape=(2,))
    acts = [(np.array([[0.0, 0.0]]), False), (np.array([[1.0, 0.0]]), True), (np.array([[-1.0, 0.0]]), False)]
    assert suite.continuity_cost(acts, space) == pytest.approx(100 * ((1 / 2) ** 2) / 2)  # the 2nd pair crosses a reset
    assert suite.continuity_cost(acts[:1], space) is None


def _record(runner, algo, seed, rate, ret):
    metrics = dict(
        steady_env_steps_per_s=rate,
        steady_grad_steps_per_s=rate,
        time_to_first_update_s=3.0,
        first_update_step_s=2.0,
        learn_wall_s=10.0,
        peak_rss_mb=500.0,
        predict_p50_us=50.0,
        predict_p99_us=90.0,
        final_return=ret,
    )
    curve = [dict(steps=500, ret=ret - 100, train_s=1.0), dict(steps=1000, ret=ret, train_s=2.0 + seed)]
    lib = "sb3" if runner.startswith("sb3") else runner
    return dict(runner=runner, lib=lib, device="cpu", algo=algo, env="Pendulum-v1", seed=seed, status="ok",
                metrics=metrics, curve=curve, versions={"x": "1"}, backend={})  # fmt: skip


def test_report_and_plots_on_synthetic_runs(tmp_path):
    rates = {"sbx_fast": 1000.0, "sbx_fast-cpu": 2000.0, "sbx": 500.0, "sb3-cpu": 100.0, "sb3-cuda": 50.0}
    results = [_record(r, "sac", s, rate, -200.0 - s) for s in range(3) for r, rate in rates.items()]
    results.append(dict(runner="sb3-cpu", lib="sb3", device="cpu", algo="tqc", env="Pendulum-v1", seed=0,
                        status="failed", reason="boom"))  # fmt: skip
    args = suite.parse_args(["--preset", "cpu", "--out-dir", str(tmp_path), "--name", "synthetic", "--algos", "sac,tqc"])
    written = suite.write_outputs(args, suite.machine_info(), "python bench/suite.py --test", results, plots=True)
    text = (tmp_path / "suite_synthetic.md").read_text()
    assert "| sbx_fast / SB3 (cpu) | sbx_fast / SB3 (cuda) | sbx_fast / SB3 best | sbx_fast / SBX |" in text
    assert "| 10.00x | 20.00x | 10.00x | 2.00x | higher |" in text  # env steps/s ratios
    assert "| sbx_fast / SB3 best | sbx_fast / SBX | sbx_fast best / SB3 best |" in text
    assert "| 10.00x | 2.00x | 20.00x |" in text  # headline: sbx_fast on its best device (cpu) vs SB3 on its best
    assert "CIs overlap" in text and "boom" in text and "command: `python bench/suite.py --test`" in text
    assert "matmul precision" in text and "XLA_PYTHON_CLIENT_PREALLOCATE=false" in text
    lines = (tmp_path / "suite_synthetic.jsonl").read_text().splitlines()
    assert len(lines) == len(results) and json.loads(lines[0])["runner"] == "sbx_fast"
    if importlib.util.find_spec("matplotlib") is not None:
        pngs = [p for p in written if p.endswith(".png")]
        assert len(pngs) == 2 and all(os.path.getsize(p) > 1000 for p in pngs)
    # --report redraws the same tables from the raw runs
    (tmp_path / "suite_synthetic.md").unlink()
    with contextlib.redirect_stdout(io.StringIO()):
        assert suite.main(["--report", str(tmp_path / "suite_synthetic.jsonl")]) == 0
    assert "| 10.00x | 20.00x | 10.00x | 2.00x | higher |" in (tmp_path / "suite_synthetic.md").read_text()


@pytest.mark.expensive  # ~40 s: it trains every row of the suite once
def test_smoke_run_sbx_fast_only(tmp_path):
    """The parent and one worker process for real: SAC on Pendulum, 250 steps, tiny nets (well under 30 s)."""
    argv = ["--preset", "smoke", "--libs", "sbx_fast", "--algos", "sac", "--steps", "250", "--learning-starts", "100",
            "--eval-freq", "0", "--eval-episodes", "1", "--predict-calls", "20", "--predict-warmup", "5", "--skip", "10",
            "--out-dir", str(tmp_path), "--name", "t"]  # fmt: skip
    with contextlib.redirect_stdout(io.StringIO()):
        assert suite.main(argv) == 0
    record = json.loads((tmp_path / "suite_t.jsonl").read_text().splitlines()[0])
    assert record["status"] == "ok", record
    m = record["metrics"]
    assert m["steady_env_steps_per_s"] > 0 and m["time_to_first_update_s"] > 0 and m["peak_rss_mb"] > 0
    assert m["predict_p99_us"] >= m["predict_p50_us"] > 0 and "final_return" in m and m["continuity_cost"] >= 0
    assert "### sac on Pendulum-v1" in (tmp_path / "suite_t.md").read_text()


def test_cli_bench_without_the_extra(monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "torch" else real(name, *a))
    assert cli_main(["bench", "--preset", "smoke"]) == 2
    err = capsys.readouterr().err
    assert "bench extra" in err and "torch" in err and "sbx_fast[bench]" in err


def test_cli_help_lists_bench(capsys):
    with pytest.raises(SystemExit):
        cli_main(["--help"])
    assert "bench" in capsys.readouterr().out


def test_results_md_is_what_the_records_give():
    """bench/RESULTS.md is regenerated from the committed raw records (python bench/results.py --write)."""
    spec = importlib.util.spec_from_file_location("bench_results", os.path.join(ROOT, "bench", "results.py"))
    results = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results)
    with open(os.path.join(ROOT, "bench", "RESULTS.md")) as f:
        assert f.read() == results.results_md(), "bench/RESULTS.md is stale: python bench/results.py --write"
    readme = results.readme_md().splitlines()
    assert readme[0] == "## Results" and len(readme) <= 25
    with open(os.path.join(ROOT, "README.md")) as f:
        lines = f.read().splitlines()
    start = lines.index("## Results")
    end = next(i for i in range(start + 1, len(lines)) if lines[i].startswith("## "))
    section = lines[start:end]
    while section and not section[-1]:
        section.pop()
    assert section == readme, "README.md's Results section: python bench/results.py --readme"
    for path in {s.path for s in results.SOURCES.values()}:
        assert os.path.exists(os.path.join(ROOT, "bench", "results", path)), path
