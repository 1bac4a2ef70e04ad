#!/usr/bin/env python
"""Train the elastic robots with several configurations at once, one single-threaded process per run.

A run is (task, algo, seed, timesteps, hyperparameter overrides):

  task   trot (sbx_fast/ElasticQuadruped-v0), pronk (sbx_fast/ElasticQuadrupedPronk-v0) or neck
         (sbx_fast/TendonNeck-v0)
  algo   sac, crossq or tqc, with the defaults of ``DEFAULTS`` (those of examples/train_quadruped.py and
         examples/train_neck.py) and the run's overrides merged over them (``policy_kwargs`` replaced whole)

Every run trains with ``learn()`` (optionally stopped by ``--time-budget-s`` through a callback, the steps
reached are recorded), saves its model zip into ``--out-dir``, and evaluates the deterministic policy next
to a random policy on the same seeded episodes (``sbx_fast.envs.metrics``):

  quadruped  mean forward speed over 5 s episodes (``--quadruped-episodes``, default 5), fall fraction, return
  neck       success rate over ``--neck-episodes`` (default 50) episodes, time to target, continuity cost

The parent writes one JSON line per run (``--out-dir``/runs.jsonl) and a markdown table
(``--out-dir``/runs.md) with the exact command, the machine and the versions.

    python bench/train_robots.py --preset issue5 --jobs 14 --time-budget-s 540
    python bench/train_robots.py --tasks trot --algos sac,crossq --seeds 0,1 --timesteps 1500 --jobs 2
    python bench/train_robots.py --runs '[{"task": "trot", "algo": "sac", "seed": 0, "timesteps": 60000,
                                           "hparams": {"gamma": 0.99}}]'
    python bench/train_robots.py --preset issue5 --dry-run      # list the runs only
    python bench/train_robots.py --report bench/results/robots/runs.jsonl   # table only

Each process runs with OMP_NUM_THREADS=1, XLA_FLAGS="--xla_cpu_multi_thread_eigen=false
intra_op_parallelism_threads=1", JAX_PLATFORMS=cpu (unless set) and, when ``--jobs`` is at most the
number of usable cores, is pinned to a core of its own (``os.sched_setaffinity``).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import queue
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

TAG = "@@RUN "
ENV_IDS = {
    "trot": "sbx_fast/ElasticQuadruped-v0",
    "pronk": "sbx_fast/ElasticQuadrupedPronk-v0",
    "neck": "sbx_fast/TendonNeck-v0",
}
ALGOS = ("sac", "crossq", "tqc")

# the examples' hyperparameters; gamma 0.995 for the quadruped: a lunge forward that ends in a fall must
# lose to 5 s of trotting
_QUADRUPED = dict(
    learning_rate=1e-3,
    buffer_size=300_000,
    learning_starts=5_000,
    batch_size=256,
    gamma=0.995,
    policy_kwargs=dict(net_arch=[256, 256]),
)
_NECK = dict(learning_rate=1e-3, buffer_size=300_000, learning_starts=1_000, batch_size=256, gamma=0.95)
DEFAULTS: dict[str, dict[str, Any]] = {"trot": _QUADRUPED, "pronk": _QUADRUPED, "neck": _NECK}
# CrossQ's own critic is [1024, 1024]: [256, 256] keeps a run as cheap as SAC's on one core
_CROSSQ_NET = dict(net_arch=dict(pi=[256, 256], qf=[256, 256]))

# Steps per run of the issue-5 sweep, sized for about 500 s on one core: measured here (2 shared cores,
# per CPU second of the run's process, after compilation): SAC 89 env steps/s on the quadruped and 93 on the
# neck, CrossQ (critic [256, 256], policy_delay 3) 83, TQC 69; the learning_starts steps run at ~1000/s.
# --time-budget-s stops a run that is slower than that on the machine at hand.
STEPS = {"sac": 50_000, "crossq": 45_000, "tqc": 40_000}
NECK_STEPS = 45_000


def preset(name: str) -> list[dict[str, Any]]:
    """The named run lists (``issue5``: 14 runs, about 9 minutes each on one core; ``smoke``: 2 tiny runs)."""
    if name == "smoke":
        return [
            dict(task="trot", algo="sac", seed=0, timesteps=1500, hparams=dict(learning_starts=500)),
            dict(task="neck", algo="crossq", seed=0, timesteps=1500, hparams=dict(learning_starts=500)),
        ]
    if name != "issue5":
        raise ValueError(f"unknown preset {name!r}; presets are issue5 and smoke")
    sac, crossq, tqc = STEPS["sac"], STEPS["crossq"], STEPS["tqc"]
    runs = [dict(task="trot", algo="sac", seed=s, timesteps=sac) for s in range(4)]
    runs += [dict(task="trot", algo="crossq", seed=s, timesteps=crossq) for s in range(4)]
    runs += [
        dict(task="trot", algo="sac", seed=0, timesteps=sac, hparams=dict(gamma=0.99), name="trot-sac-gamma0.99-s0"),
        dict(task="trot", algo="sac", seed=0, timesteps=sac, hparams=dict(learning_rate=3e-4), name="trot-sac-lr3e-4-s0"),
        dict(task="trot", algo="tqc", seed=0, timesteps=tqc),
    ]
    runs += [dict(task="neck", algo="sac", seed=s, timesteps=NECK_STEPS) for s in range(3)]
    return runs


def normalize(run: dict[str, Any]) -> dict[str, Any]:
    """Check a run's fields and give it a name (unique within a sweep if the overrides are told apart)."""
    unknown = set(run) - {"task", "algo", "seed", "timesteps", "hparams", "name"}
    if unknown:
        raise ValueError(f"unknown run fields {sorted(unknown)} in {run}")
    if run.get("task") not in ENV_IDS or run.get("algo") not in ALGOS:
        raise ValueError(f"a run needs task in {sorted(ENV_IDS)} and algo in {list(ALGOS)}, got {run}")
    run = dict(run, seed=int(run.get("seed", 0)), timesteps=int(run.get("timesteps", 10_000)))
    run["hparams"] = dict(run.get("hparams") or {})
    if "name" not in run:
        extra = "".join(f"-{k}{v}" for k, v in sorted(run["hparams"].items()) if not isinstance(v, dict))
        run["name"] = f"{run['task']}-{run['algo']}{extra}-s{run['seed']}"
    return run


def hyperparameters(task: str, algo: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The constructor arguments of one run: the task's defaults, CrossQ's smaller critic, then the overrides."""
    kwargs = copy.deepcopy(DEFAULTS[task])
    if algo == "crossq":
        kwargs["policy_kwargs"] = copy.deepcopy(_CROSSQ_NET)
    kwargs.update(copy.deepcopy(overrides))
    return kwargs


# --- the worker: one run in this process ------------------------------------------------------------


def evaluate(task: str, env: Any, policy: Any, args: argparse.Namespace) -> dict[str, float]:
    from sbx_fast.envs.metrics import evaluate_neck, evaluate_quadruped

    if task == "neck":
        return evaluate_neck(env, policy, n_episodes=args.neck_episodes, seed=args.eval_seed).as_dict()
    return evaluate_quadruped(env, policy, n_episodes=args.quadruped_episodes, seed=args.eval_seed).as_dict()


def worker(run: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    import gymnasium as gym
    import numpy as np

    import sbx_fast
    import sbx_fast.envs  # noqa: F401  (registers the robots' ids)
    from sbx_fast.common.callbacks import BaseCallback

    task, algo = run["task"], run["algo"]
    kwargs = hyperparameters(task, algo, run["hparams"])
    cls = {"sac": sbx_fast.SAC, "crossq": sbx_fast.CrossQ, "tqc": sbx_fast.TQC}[algo]
    budget = args.time_budget_s

    class StopOnTime(BaseCallback):
        """Stops ``learn()`` once the training wall time exceeds the budget (checked every 50 steps)."""

        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.perf_counter()
            self.stopped = False
            self.c0 = time.process_time()
            # (env steps, training wall s, training CPU s of this process) every 250 steps
            self.progress: list[tuple[int, float, float]] = []

        def _on_training_start(self) -> None:
            self.t0, self.c0 = time.perf_counter(), time.process_time()

        def _on_step(self) -> bool:
            if self.num_timesteps % 250 == 0:
                now = (time.perf_counter() - self.t0, time.process_time() - self.c0)
                self.progress.append((self.num_timesteps, *now))
            if budget is not None and self.n_calls % 50 == 0 and time.perf_counter() - self.t0 > budget:
                self.stopped = True
                return False
            return True

    t_setup = time.perf_counter()
    model = cls("MlpPolicy", gym.make(ENV_IDS[task]), seed=run["seed"], verbose=0, **kwargs)
    setup_s = time.perf_counter() - t_setup
    callback = StopOnTime()
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=run["timesteps"], callback=callback)
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    steps = int(model.num_timesteps)
    os.makedirs(args.out_dir, exist_ok=True)
    model_path = os.path.join(args.out_dir, run["name"] + ".zip")
    model.save(model_path)

    eval_env = gym.make(ENV_IDS[task])
    t_eval = time.perf_counter()
    trained = evaluate(task, eval_env, lambda obs: model.predict(obs, deterministic=True)[0], args)
    eval_s = time.perf_counter() - t_eval
    rng = np.random.default_rng(0)
    shape = eval_env.action_space.shape
    random = evaluate(task, eval_env, lambda obs: rng.uniform(-1.0, 1.0, shape), args)
    learning_starts = int(kwargs.get("learning_starts", 100))
    # the rate while learning, after the first 250 learning steps (compilation), per wall and per CPU second
    # (on a machine shared with other work the CPU-second rate is what one free core would give)
    late = [p for p in callback.progress if p[0] >= learning_starts + 250]

    def rate(column: int) -> float:
        return (late[-1][0] - late[0][0]) / (late[-1][column] - late[0][column]) if len(late) >= 2 else math.nan

    return dict(
        run,
        env_id=ENV_IDS[task],
        kwargs=kwargs,
        steps_reached=steps,
        stopped_by_time_budget=callback.stopped,
        time_budget_s=budget,
        setup_s=setup_s,
        train_s=train_s,
        env_steps_per_s=steps / train_s if train_s > 0 else math.nan,
        train_cpu_s=train_cpu_s,
        learning_steps_per_s=rate(1),
        learning_steps_per_cpu_s=rate(2),
        progress=callback.progress,
        learning_starts=learning_starts,
        model_path=model_path,
        eval=trained,
        eval_s=eval_s,
        random=random,
    )


# --- the parent ----------------------------------------------------------------------------------------


def run_one(run: dict[str, Any], args: argparse.Namespace, cores: queue.Queue | None) -> dict[str, Any]:
    """One run in its own process, pinned to a core taken from ``cores`` (given back when it ends)."""
    core = cores.get() if cores is not None else None
    try:
        return _run_one(run, args, core)
    finally:
        if cores is not None:
            cores.put(core)


def _run_one(run: dict[str, Any], args: argparse.Namespace, core: int | None) -> dict[str, Any]:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", json.dumps(run), "--out-dir", args.out_dir]
    cmd += ["--neck-episodes", str(args.neck_episodes), "--quadruped-episodes", str(args.quadruped_episodes)]
    cmd += ["--eval-seed", str(args.eval_seed)]
    if args.time_budget_s is not None:
        cmd += ["--time-budget-s", str(args.time_budget_s)]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    env.setdefault("JAX_PLATFORMS", "cpu")
    if env["JAX_PLATFORMS"] == "cpu":
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    else:
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # several runs share one accelerator
    pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, preexec_fn=pin)
    for line in proc.stdout.splitlines():
        if line.startswith(TAG):
            record = json.loads(line[len(TAG) :])
            record.update(process_s=time.perf_counter() - t0, core=core, platform=env["JAX_PLATFORMS"])
            print("  " + summary(record), flush=True)
            return record
    print(f"  {run['name']} failed (rc {proc.returncode}):\n{proc.stderr[-3000:]}", file=sys.stderr, flush=True)
    return dict(run, failed=True, returncode=proc.returncode, stderr_tail=proc.stderr[-3000:], core=core)


def summary(r: dict[str, Any]) -> str:
    e, rnd = r["eval"], r["random"]
    head = (
        f"{r['name']:34s} {r['steps_reached']:7d} steps {r['env_steps_per_s']:6.1f} steps/s "
        f"({_f(r.get('learning_steps_per_s'), '.1f')} while learning, "
        f"{_f(r.get('learning_steps_per_cpu_s'), '.1f')} per CPU s)"
    )
    if r["task"] == "neck":
        return f"{head}  success {e['success_rate']:.0%} (random {rnd['success_rate']:.0%})"
    return f"{head}  speed {e['mean_speed']:+.3f} m/s falls {e['fall_fraction']:.0%} (random {rnd['mean_speed']:+.3f})"


def _f(x: float, fmt: str) -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def table(runs: list[dict[str, Any]], header: str) -> str:
    """The markdown report: one table per robot, trained policy next to the random policy."""
    lines = [header, ""]
    ok = [r for r in runs if not r.get("failed")]
    quad = [r for r in ok if r["task"] != "neck"]
    neck = [r for r in ok if r["task"] == "neck"]
    common = (
        "| run | algo | seed | overrides | steps reached | stopped by budget | train s | env steps/s "
        "| env steps/s while learning | per CPU s |"
    )
    if quad:
        lines += [
            "## Quadruped (trot / pronk): mean forward speed over 5 s episodes",
            "",
            common + " speed m/s | falls | return | random: speed m/s | falls | return |",
            "|---|---|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in quad:
            e, rnd = r["eval"], r["random"]
            lines.append(
                f"| {r['name']} | {r['algo']} | {r['seed']} | `{json.dumps(r['hparams'])}` | {r['steps_reached']} | "
                f"{'yes' if r['stopped_by_time_budget'] else 'no'} | {r['train_s']:.0f} | {r['env_steps_per_s']:.1f} | "
                f"{_f(r.get('learning_steps_per_s'), '.1f')} | {_f(r.get('learning_steps_per_cpu_s'), '.1f')} | "
                f"{e['mean_speed']:+.3f} | {e['fall_fraction']:.0%} | {e['mean_return']:.1f} | "
                f"{rnd['mean_speed']:+.3f} | {rnd['fall_fraction']:.0%} | {rnd['mean_return']:.1f} |"
            )
        lines.append("")
    if neck:
        lines += [
            "## Neck: success rate (10 mm and 5 degrees), time to target, continuity cost",
            "",
            common + " success | time to target s | continuity | random: success | time s | continuity |",
            "|---|---|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in neck:
            e, rnd = r["eval"], r["random"]
            lines.append(
                f"| {r['name']} | {r['algo']} | {r['seed']} | `{json.dumps(r['hparams'])}` | {r['steps_reached']} | "
                f"{'yes' if r['stopped_by_time_budget'] else 'no'} | {r['train_s']:.0f} | {r['env_steps_per_s']:.1f} | "
                f"{_f(r.get('learning_steps_per_s'), '.1f')} | {_f(r.get('learning_steps_per_cpu_s'), '.1f')} | "
                f"{e['success_rate']:.0%} | {_f(e['mean_time_to_target'], '.2f')} | {e['continuity_cost']:.1f} | "
                f"{rnd['success_rate']:.0%} | {_f(rnd['mean_time_to_target'], '.2f')} | {rnd['continuity_cost']:.1f} |"
            )
        lines.append("")
    failed = [r for r in runs if r.get("failed")]
    if failed:
        lines.append("Failed runs: " + ", ".join(f"{r['name']} (rc {r.get('returncode')})" for r in failed))
    return "\n".join(lines)


def machine_header(args: argparse.Namespace) -> str:
    import platform
    from importlib.metadata import PackageNotFoundError, version

    def v(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "missing"

    cmd = " ".join([os.path.basename(sys.executable), "bench/train_robots.py", *sys.argv[1:]])
    versions = ", ".join(f"{n} {v(n)}" for n in ("sbx_fast", "jax", "flax", "optax", "mujoco", "gymnasium"))
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    return (
        f"# Elastic robots: training sweep\n\nCommand: `{cmd}`  \n"
        f"Machine: {cpu}, {os.cpu_count()} CPUs ({len(usable_cores())} usable), load average at the start "
        f"{os.getloadavg()[0]:.1f}; JAX_PLATFORMS={os.environ.get('JAX_PLATFORMS', 'cpu')}, {args.jobs} runs at a "
        f"time, one thread each; Python {platform.python_version()}, {versions}.  \n"
        f"Evaluation: deterministic policy and a uniform random policy on the same seeded episodes (seeds from "
        f"{args.eval_seed}): quadruped {args.quadruped_episodes} episodes, neck {args.neck_episodes}. "
        "env steps/s = steps reached / training wall time (learning_starts included); 'while learning': after "
        "learning_starts + 250 steps, per wall second and per CPU second of the run's process."
    )


def usable_cores() -> list[int]:
    return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else list(range(os.cpu_count() or 1))


def run_list(args: argparse.Namespace) -> list[dict[str, Any]]:
    if args.runs:
        if os.path.exists(args.runs):
            with open(args.runs) as f:
                runs = json.load(f)
        else:
            runs = json.loads(args.runs)
    elif args.preset:
        runs = preset(args.preset)
    else:
        hparams = json.loads(args.hparams) if args.hparams else {}
        runs = [
            dict(task=t, algo=a, seed=int(s), timesteps=args.timesteps, hparams=hparams)
            for t in args.tasks.split(",")
            for a in args.algos.split(",")
            for s in args.seeds.split(",")
        ]
    runs = [normalize(r) for r in runs]
    if args.timesteps_scale != 1.0:
        runs = [dict(r, timesteps=int(r["timesteps"] * args.timesteps_scale)) for r in runs]
    names = [r["name"] for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"run names must be unique (they name the model zips): {names}")
    return runs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", help="a named run list: issue5 (14 runs, ~9 min each on one core) or smoke")
    p.add_argument("--runs", help="a JSON list of runs (or a file holding one); see the module docstring")
    p.add_argument("--tasks", default="trot", help="without --preset/--runs: comma-separated tasks (trot,pronk,neck)")
    p.add_argument("--algos", default="sac", help="without --preset/--runs: comma-separated algos (sac,crossq,tqc)")
    p.add_argument("--seeds", default="0", help="without --preset/--runs: comma-separated seeds")
    p.add_argument("--timesteps", type=int, default=10_000, help="without --preset/--runs: env steps per run")
    p.add_argument("--hparams", help="without --preset/--runs: JSON overrides, e.g. '{\"gamma\": 0.99}'")
    p.add_argument("--timesteps-scale", type=float, default=1.0, help="multiply every run's timesteps (default 1)")
    p.add_argument("--time-budget-s", type=float, default=None, help="stop each run's learn() after this many s")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each pinned to its own core (default 1)")
    p.add_argument("--out-dir", default="bench/results/robots", help="model zips, runs.jsonl and runs.md")
    p.add_argument("--neck-episodes", type=int, default=50)
    p.add_argument("--quadruped-episodes", type=int, default=5)
    p.add_argument("--eval-seed", type=int, default=100, help="seed of the first evaluation episode")
    p.add_argument("--dry-run", action="store_true", help="print the runs and their hyperparameters only")
    p.add_argument("--report", metavar="JSONL", help="only write the table of these runs")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        print(TAG + json.dumps(worker(json.loads(args.worker), args)), flush=True)
        return 0
    if args.report:
        with open(args.report) as f:
            runs = [json.loads(line) for line in f if line.strip()]
        text = table(runs, f"# Elastic robots: training sweep (runs of `{args.report}`)")
        print(text)
        with open(os.path.splitext(args.report)[0] + ".md", "w") as f:
            f.write(text + "\n")
        return 0

    todo = run_list(args)
    if args.dry_run:
        for r in todo:
            print(
                f"{r['name']:30s} {r['timesteps']:7d} steps  {json.dumps(hyperparameters(r['task'], r['algo'], r['hparams']))}"
            )
        return 0
    cores: queue.Queue | None = None
    usable = usable_cores()
    if args.jobs <= len(usable):
        cores = queue.Queue()
        for core in usable[: args.jobs]:
            cores.put(core)
    else:
        print(f"--jobs {args.jobs} > {len(usable)} usable cores: runs are not pinned", file=sys.stderr)
    header = machine_header(args)
    os.makedirs(args.out_dir, exist_ok=True)
    jsonl, md = os.path.join(args.out_dir, "runs.jsonl"), os.path.join(args.out_dir, "runs.md")
    print(f"{len(todo)} runs, {args.jobs} at a time -> {jsonl}", flush=True)
    runs = []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool, open(jsonl, "w") as f:
        futures = [pool.submit(run_one, r, args, cores) for r in todo]
        for fut in futures:
            record = fut.result()
            runs.append(record)
            f.write(json.dumps(record) + "\n")
            f.flush()
    text = table(runs, header)
    print("\n" + text)
    with open(md, "w") as f:
        f.write(text + "\n")
    return 1 if any(r.get("failed") for r in runs) else 0


if __name__ == "__main__":
    sys.exit(main())
