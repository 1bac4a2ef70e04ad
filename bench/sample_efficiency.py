#!/usr/bin/env python
"""Sample efficiency of the SAC family: evaluation return against env steps (and against training wall time).

Configurations (batch 256, net_arch [256, 256] for actor and critic, learning_starts 1000, train_freq 1,
everything else at each algorithm's defaults):

  sac_utd1     SAC, gradient_steps 1
  sac_utd20    SAC, gradient_steps 20
  droq_utd20   DroQ (its defaults: gradient_steps 20, policy_delay 20, dropout 0.01, layer norm, mean actor loss)
  crossq_utd1  CrossQ (policy_delay 3, BatchRenorm, no target network), critic net_arch [256, 256] instead of
               its default [1024, 1024] so that it costs what the others cost on a small machine
  tqc_utd1     TQC (25 quantiles, 2 critics, 2 dropped per net)

Each run is its own process (one thread, pinned when ``--jobs`` > 1) that trains with ``learn()`` and, every
``--eval-freq`` env steps, evaluates the deterministic policy on a separately seeded env (``--eval-episodes``
episodes). Evaluation time is left out of the wall time. Runs go to a JSON-lines file, one line per run; the
parent then writes a markdown table (final return, mean and spread over seeds; env steps each configuration
needed to reach SAC (UTD 1)'s final mean return; training wall time) and, if matplotlib is installed, a PNG
per env with the mean and min-max band over seeds against env steps and against wall time.

    python bench/sample_efficiency.py --envs Pendulum-v1 --steps 5000 --seeds 0,1,2 --jobs 2
    python bench/sample_efficiency.py --envs HalfCheetah-v5 --steps 20000 --eval-freq 2000
    python bench/sample_efficiency.py --report bench/results/sample_efficiency_pendulum.jsonl   # table + plot only

Runs that reuse results: ``--append`` keeps the lines already in ``--out`` and runs only the missing
(config, env, seed) triples. JAX_PLATFORMS chooses the device (cpu unless set). Needs only sbx_fast
(+ matplotlib for the plot, + gymnasium[mujoco] for the MuJoCo envs).

Subcommand ``population``: trials per hour of ``sbx_fast.train_population`` (K SAC configurations in one compiled
program on the JAX Pendulum, differing in learning_rate, gamma and tau, the continuous parameters of the RL Zoo's
SAC search space) against the same configurations trained one after the other with ``learn()`` (what a tuner
running trial after trial gets), every wall time counting the models' construction and compilation; then whether
each member's learning curve (its training episodes' returns) and final parameters match its run alone (same
seed). No Optuna needed. ``--budget-s`` stops the sequential runs early (trials per hour from those done)::

    python bench/sample_efficiency.py population --k 4 --steps 400 --learning-starts 100 --net 32,32 --batch 32
    python bench/sample_efficiency.py population --k 16 --steps 6000    # the GPU measurement
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

TAG = "@@RUN "
NET_ARCH = [256, 256]
LEARNING_STARTS = 1000
CONFIGS = ("sac_utd1", "sac_utd20", "droq_utd20", "crossq_utd1", "tqc_utd1")
REFERENCE = "sac_utd1"


def make_model(config: str, env: Any, seed: int) -> Any:
    """The model of one configuration (see the module docstring)."""
    import sbx_fast

    common = dict(learning_starts=LEARNING_STARTS, batch_size=256, train_freq=1, seed=seed, verbose=0)
    net = dict(net_arch=NET_ARCH)
    table: dict[str, tuple[Any, dict[str, Any]]] = {
        "sac_utd1": (sbx_fast.SAC, dict(gradient_steps=1, policy_kwargs=net)),
        "sac_utd20": (sbx_fast.SAC, dict(gradient_steps=20, policy_kwargs=net)),
        "droq_utd20": (sbx_fast.DroQ, dict(policy_kwargs=net)),
        "crossq_utd1": (sbx_fast.CrossQ, dict(gradient_steps=1, policy_kwargs=net)),
        "tqc_utd1": (sbx_fast.TQC, dict(gradient_steps=1, policy_kwargs=net)),
    }
    cls, kwargs = table[config]
    return cls("MlpPolicy", env, **common, **kwargs)


def worker(config: str, env_id: str, seed: int, steps: int, eval_freq: int, eval_episodes: int) -> dict[str, Any]:
    """Train one run, evaluating every ``eval_freq`` env steps; returns its learning curve."""
    import gymnasium as gym

    from sbx_fast.common.callbacks import BaseCallback
    from sbx_fast.common.evaluation import evaluate_policy

    eval_env = gym.make(env_id)
    eval_env.reset(seed=10_000 + seed)
    curve: list[dict[str, float]] = []

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.train_s = 0.0
            self.t_last = time.perf_counter()

        def _on_training_start(self) -> None:
            self.t_last = time.perf_counter()

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_freq == 0:
                self.train_s += time.perf_counter() - self.t_last
                mean, std = evaluate_policy(self.model, eval_env, n_eval_episodes=eval_episodes, deterministic=True)
                curve.append(dict(steps=self.num_timesteps, ret=float(mean), ret_std=float(std), train_s=self.train_s))
                self.t_last = time.perf_counter()
            return True

    model = make_model(config, gym.make(env_id), seed)
    model.learn(total_timesteps=steps, callback=Evaluate())
    return dict(config=config, env=env_id, seed=seed, steps=steps, curve=curve)


def run_one(config: str, env_id: str, seed: int, args: argparse.Namespace, cores: queue.Queue | None) -> dict[str, Any] | None:
    """One run in its own process, pinned to a core taken from ``cores`` (given back when it ends)."""
    core = cores.get() if cores is not None else None
    try:
        return _run_one(config, env_id, seed, args, core)
    finally:
        if cores is not None:
            cores.put(core)


def _run_one(config: str, env_id: str, seed: int, args: argparse.Namespace, core: int | None) -> dict[str, Any] | None:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", config, env_id, str(seed)]
    cmd += ["--steps", str(args.steps), "--eval-freq", str(args.eval_freq), "--eval-episodes", str(args.eval_episodes)]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.setdefault("JAX_PLATFORMS", "cpu")
    if env["JAX_PLATFORMS"] == "cpu":
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    else:
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # several runs share one GPU
    pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, preexec_fn=pin)
    for line in proc.stdout.splitlines():
        if line.startswith(TAG):
            record = json.loads(line[len(TAG) :])
            record["process_s"] = time.perf_counter() - t0
            record["platform"] = env["JAX_PLATFORMS"]
            print(
                f"  {config:12s} {env_id:16s} seed {seed}: final {record['curve'][-1]['ret']:8.1f} "
                f"({record['curve'][-1]['train_s']:.0f} s training)",
                flush=True,
            )
            return record
    print(f"  {config} {env_id} seed {seed} failed:\n{proc.stderr[-3000:]}", file=sys.stderr, flush=True)
    return None


def steps_to_reach(curve: list[dict[str, float]], target: float) -> int | None:
    """First evaluated env step count whose return is at least ``target``."""
    return next((int(p["steps"]) for p in curve if p["ret"] >= target), None)


def report(runs: list[dict[str, Any]], header: str) -> str:
    """Markdown table: per env and configuration, final return over seeds, steps to SAC (UTD 1)'s final return."""
    lines = [header, ""]
    lines.append(
        "| env | config | seeds | final return (mean ± std) | min .. max | env steps to reach "
        "SAC UTD 1's final mean (median over seeds) | training wall time [s] (mean) |"
    )
    lines.append("| --- | --- | --- | --- | --- | --- | --- |")
    for env_id in sorted({r["env"] for r in runs}):
        by_config = {c: [r for r in runs if r["env"] == env_id and r["config"] == c] for c in CONFIGS}
        ref = by_config.get(REFERENCE) or []
        target = statistics.mean(r["curve"][-1]["ret"] for r in ref) if ref else None
        for config, rs in by_config.items():
            if not rs:
                continue
            finals = [r["curve"][-1]["ret"] for r in rs]
            spread = statistics.stdev(finals) if len(finals) > 1 else 0.0
            reach = [steps_to_reach(r["curve"], target) for r in rs] if target is not None else []
            reached = sorted(s for s in reach if s is not None)
            if not reach:
                reach_cell = "-"
            elif len(reached) * 2 > len(reach):  # a median exists among the seeds that reached it
                reach_cell = f"{statistics.median(reach if len(reached) == len(reach) else reached):.0f}"
                reach_cell += f" ({len(reached)}/{len(reach)} seeds reached it)"
            else:
                reach_cell = f"not reached by most seeds ({len(reached)}/{len(reach)})"
            wall = statistics.mean(r["curve"][-1]["train_s"] for r in rs)
            lines.append(
                f"| {env_id} | {config} | {len(rs)} | {statistics.mean(finals):.1f} ± {spread:.1f} | "
                f"{min(finals):.1f} .. {max(finals):.1f} | {reach_cell} | {wall:.0f} |"
            )
    if any(REFERENCE not in {r["config"] for r in runs if r["env"] == e} for e in {r["env"] for r in runs}):
        lines.append("\n(no SAC UTD 1 runs for some env: its steps-to-reach column is empty)")
    return "\n".join(lines)


def plot(runs: list[dict[str, Any]], path_prefix: str) -> list[str]:
    """One PNG per env (``<prefix>.png`` if there is one env): mean and min-max band over seeds against env steps
    and against training wall time."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError:
        print("matplotlib is not installed: no plot", file=sys.stderr)
        return []
    written = []
    for env_id in sorted({r["env"] for r in runs}):
        fig, (ax_steps, ax_wall) = plt.subplots(1, 2, figsize=(12, 4.5))
        for config in CONFIGS:
            rs = [r for r in runs if r["env"] == env_id and r["config"] == config]
            if not rs:
                continue
            n = min(len(r["curve"]) for r in rs)
            steps = np.array([p["steps"] for p in rs[0]["curve"][:n]])
            rets = np.array([[p["ret"] for p in r["curve"][:n]] for r in rs])
            walls = np.array([[p["train_s"] for p in r["curve"][:n]] for r in rs]).mean(axis=0)
            label = f"{config} ({len(rs)} seeds)"
            (line,) = ax_steps.plot(steps, rets.mean(axis=0), label=label)
            ax_steps.fill_between(steps, rets.min(axis=0), rets.max(axis=0), alpha=0.2, color=line.get_color())
            ax_wall.plot(walls, rets.mean(axis=0), label=label, color=line.get_color())
            ax_wall.fill_between(walls, rets.min(axis=0), rets.max(axis=0), alpha=0.2, color=line.get_color())
        ax_steps.set_xlabel("env steps")
        ax_wall.set_xlabel("training wall time [s] (mean over seeds)")
        for ax in (ax_steps, ax_wall):
            ax.set_ylabel("evaluation return (deterministic)")
            ax.grid(alpha=0.3)
        ax_steps.legend(fontsize=8)
        fig.suptitle(f"sbx_fast SAC family on {env_id}: mean and min-max over seeds")
        fig.tight_layout()
        n_envs = len({r["env"] for r in runs})
        path = f"{path_prefix}.png" if n_envs == 1 else f"{path_prefix}_{env_id.split('-')[0].lower()}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def machine_header(args: argparse.Namespace) -> str:
    import platform
    from importlib.metadata import version

    cmd = " ".join([os.path.basename(sys.executable), "bench/sample_efficiency.py", *sys.argv[1:]])
    versions = ", ".join(f"{n} {version(n)}" for n in ("jax", "flax", "optax", "gymnasium"))
    return (
        f"# Sample efficiency of the SAC family\n\nCommand: `{cmd}`  \n"
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"JAX_PLATFORMS={os.environ.get('JAX_PLATFORMS', 'cpu')}, {args.jobs} runs at a time (one thread each); "
        f"{versions}.  \nEvaluation: {args.eval_episodes} deterministic episodes every {args.eval_freq} env steps; "
        f"net_arch {NET_ARCH}, batch 256, learning_starts {LEARNING_STARTS}, train_freq 1."
    )


# ----------------------------------------------------------------------------- subcommand population


def population_configs(k: int, seed: int) -> list[dict[str, float]]:
    """K SAC configurations: the RL Zoo's Pendulum values first, then log-uniform draws of learning_rate, gamma
    (as 1 - gamma) and tau over the RL Zoo's SAC search space (zoo/search_spaces.yml)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    configs = [dict(learning_rate=1e-3, gamma=0.99, tau=0.005)]
    while len(configs) < k:
        lr, one_minus_gamma, tau = np.exp(rng.uniform(np.log([1e-4, 1e-4, 1e-3]), np.log([2e-3, 0.03, 0.08])))
        configs.append(dict(learning_rate=float(lr), gamma=float(1.0 - one_minus_gamma), tau=float(tau)))
    return configs[:k]


def _flat_state(model: Any) -> Any:
    import jax
    import numpy as np

    leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(model.state)]  # parameters, optimizer moments
    return np.concatenate([x.astype(np.float64).ravel() for x in leaves if np.issubdtype(x.dtype, np.floating)])


def curve_agreement(together: Any, alone: Any, rtol: float = 1e-3) -> dict[str, float]:
    """How closely a member's episode returns follow its run alone: episodes equal (``rtol``) from the first on,
    the largest relative difference, and each one's mean over its last 10 episodes.

    :param together: the member's returns.
    :param alone: the run alone's returns.
    :param rtol: the relative tolerance of "equal".
    """
    import numpy as np

    n = min(len(together), len(alone))
    a, b = np.asarray(together[:n], np.float64), np.asarray(alone[:n], np.float64)
    rel = np.abs(a - b) / np.maximum(np.abs(b), 1e-6)
    differ = np.flatnonzero(rel > rtol)
    return dict(
        episodes=n,
        equal_from_start=int(differ[0]) if len(differ) else n,
        max_rel_diff=float(rel.max()) if n else 0.0,
        last10_together=float(a[-10:].mean()) if n else float("nan"),
        last10_alone=float(b[-10:].mean()) if n else float("nan"),
    )


def population_main(argv: list[str]) -> int:
    """``population``: trials per hour of one population against sequential runs, and the members' agreement."""
    p = argparse.ArgumentParser(prog="sample_efficiency.py population", description=population_main.__doc__)
    p.add_argument("--k", type=int, default=16, help="configurations (default 16)")
    p.add_argument("--steps", type=int, default=6000, help="env steps per configuration (default 6000)")
    p.add_argument("--learning-starts", type=int, default=LEARNING_STARTS, help=f"(default {LEARNING_STARTS})")
    p.add_argument("--net", default=",".join(map(str, NET_ARCH)), help="net_arch of actor and critic (default 256,256)")
    p.add_argument("--batch", type=int, default=256, help="batch_size (default 256)")
    p.add_argument("--n-envs", type=int, default=1, help="worlds per configuration (default 1)")
    p.add_argument("--chunk", type=int, default=500, help="vec-env steps per compiled chunk (default 500)")
    p.add_argument("--seed", type=int, default=0, help="every member's seed, and the draw of the configurations")
    p.add_argument("--sequential", type=int, default=None, help="configurations also run alone (default: all K)")
    p.add_argument("--budget-s", type=float, default=0.0, help="start no sequential run after this many seconds (0: none)")
    p.add_argument("--out", default=None, help="JSON file of the results (default bench/results/population_<platform>.json)")
    args = p.parse_args(argv)
    import jax
    import numpy as np

    from sbx_fast import SAC, train_population, train_seeds
    from sbx_fast.envs.pendulum import Pendulum

    t_start = time.perf_counter()
    configs = population_configs(args.k, args.seed)
    shared = dict(
        learning_starts=args.learning_starts, batch_size=args.batch, train_freq=1, gradient_steps=1,
        buffer_size=args.steps, policy_kwargs=dict(net_arch=[int(n) for n in args.net.split(",")]),
    )  # fmt: skip
    device = f"{jax.default_backend()}: {jax.devices()[0].device_kind}"
    print(f"population of {args.k} SAC configurations on the JAX Pendulum, {args.steps} steps each, {device}", flush=True)
    start = time.perf_counter()
    result = train_population(
        SAC, Pendulum(), configs, args.steps, seed=args.seed, n_envs=args.n_envs, chunk_steps=args.chunk, **shared
    )  # fmt: skip
    jax.block_until_ready([m.state for m in result.models])
    together_s = time.perf_counter() - start
    chunks = result.chunk_seconds[0]
    print(f"  together: {together_s:.1f} s ({len(result.groups)} program(s), traced {result.traced[0]}; models "
          f"{result.wall_time - sum(result.group_seconds):.1f} s, first chunk {chunks[0]:.1f} s, "
          f"the other {len(chunks) - 1} {sum(chunks[1:]):.1f} s)", flush=True)  # fmt: skip
    # The noise floor: train_seeds (K copies of configuration 0, one seed) vmaps the same update; its member 0 drifts
    # from a run alone as member 0 of the population does when the traced hyperparameters add no error of their own.
    start = time.perf_counter()
    seeds = train_seeds(
        SAC, Pendulum(), [args.seed] * args.k, args.steps, n_envs=args.n_envs, chunk_steps=args.chunk, **shared,
        **configs[0],
    )  # fmt: skip
    floor_s = time.perf_counter() - start
    vs_seeds = float(np.max(np.abs(_flat_state(seeds.models[0]) - _flat_state(result.models[0]))))
    print(f"  train_seeds, {args.k} x configuration 0: {floor_s:.1f} s; its member 0 vs the population's: largest "
          f"parameter difference {vs_seeds:.3g} (0: bitwise equal)", flush=True)  # fmt: skip
    n_alone = args.k if args.sequential is None else min(args.sequential, args.k)
    alone_s, agreement = [], []
    seq_start = time.perf_counter()
    for i in range(n_alone):
        spent = time.perf_counter() - seq_start
        if args.budget_s and alone_s and spent + spent / len(alone_s) > args.budget_s:
            print(f"  budget: {len(alone_s)} of {n_alone} sequential runs done", flush=True)
            break
        start = time.perf_counter()
        model = SAC(
            "MlpPolicy", Pendulum(), n_envs=args.n_envs, seed=args.seed, stats_window_size=args.steps, **shared,
            **configs[i],
        )  # fmt: skip
        model.device_chunk_steps = args.chunk
        model.learn(args.steps)
        jax.block_until_ready(model.state)
        alone_s.append(time.perf_counter() - start)
        member = result.models[i]
        together_params, alone_params = _flat_state(member), _flat_state(model)
        rel_norm = np.linalg.norm(together_params - alone_params) / np.linalg.norm(alone_params)
        agree = curve_agreement(result.curves[i]["ep_returns"], [e["r"] for e in model.ep_info_buffer])
        agree.update(config=i, params_rel_norm_diff=float(rel_norm))
        agreement.append(agree)
        print(f"  alone {i:2d}: {alone_s[-1]:5.1f} s; episodes equal from the start {agree['equal_from_start']}/"
              f"{agree['episodes']}, last 10 mean {agree['last10_together']:8.1f} together vs "
              f"{agree['last10_alone']:8.1f} alone; parameters differ by {rel_norm:.1e} (relative norm)",
              flush=True)  # fmt: skip
    per_hour_together = args.k / together_s * 3600
    per_hour_alone = len(alone_s) / sum(alone_s) * 3600 if alone_s else float("nan")
    summary = dict(
        device=device, k=args.k, steps=args.steps, shared={**shared, "n_envs": args.n_envs, "chunk": args.chunk},
        configs=configs, together_s=together_s, alone_s=alone_s, trials_per_hour_together=per_hour_together,
        trials_per_hour_alone=per_hour_alone, speedup=per_hour_together / per_hour_alone, agreement=agreement,
        final_returns=result.final_returns(10), train_seeds_s=floor_s, member0_vs_train_seeds=vs_seeds,
        command=" ".join(["python bench/sample_efficiency.py population", *argv]),
        total_s=time.perf_counter() - t_start,
    )  # fmt: skip
    out = args.out or os.path.join("bench", "results", f"population_{jax.default_backend()}.json")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w") as f:
        json.dump(summary, f, indent=1)
    print(f"\n| {device} | trials/hour | seconds per trial |\n| --- | --- | --- |\n"
          f"| {args.k} together (one program) | {per_hour_together:,.0f} | {together_s / args.k:.2f} |\n"
          f"| alone, one after the other ({len(alone_s)} run) | {per_hour_alone:,.0f} | "
          f"{sum(alone_s) / max(len(alone_s), 1):.2f} |\n\nspeedup {summary['speedup']:.2f}x; "
          f"members equal to their run alone for {min((a['equal_from_start'] for a in agreement), default=0)}+ episodes "
          f"(all {len(agreement)} compared); results in {out} ({summary['total_s']:.0f} s in all)")  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["population"]:
        return population_main(argv[1:])
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--configs", default=",".join(CONFIGS), help=f"subset of {','.join(CONFIGS)}")
    p.add_argument("--envs", default="Pendulum-v1", help="comma-separated gymnasium ids (default Pendulum-v1)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    p.add_argument("--steps", type=int, default=5000, help="env steps per run (default 5000)")
    p.add_argument("--eval-freq", type=int, default=500, help="env steps between evaluations (default 500)")
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each pinned to its own core (default 1)")
    p.add_argument("--out", default="bench/results/sample_efficiency.jsonl", help="JSON lines of the runs")
    p.add_argument("--append", action="store_true", help="keep the runs already in --out; run only missing ones")
    p.add_argument("--report", metavar="JSONL", help="only write the table and plot of these runs")
    p.add_argument("--worker", nargs=3, metavar=("CONFIG", "ENV", "SEED"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker:
        config, env_id, seed = args.worker
        result = worker(config, env_id, int(seed), args.steps, args.eval_freq, args.eval_episodes)
        print(TAG + json.dumps(result), flush=True)
        return 0

    if args.report:
        with open(args.report) as f:
            runs = [json.loads(line) for line in f if line.strip()]
        out_prefix = os.path.splitext(args.report)[0]
        headers = [r["header"] for r in runs if "header" in r]  # the header of the command that made the runs
        header = headers[-1] if headers else f"# Sample efficiency of the SAC family (runs of `{args.report}`)"
    else:
        runs = []
        if args.append and os.path.exists(args.out):
            with open(args.out) as f:
                runs = [json.loads(line) for line in f if line.strip()]
        done = {(r["config"], r["env"], r["seed"]) for r in runs}
        todo = [
            (c, e, int(s))
            for e in args.envs.split(",")
            for s in args.seeds.split(",")
            for c in args.configs.split(",")
            if (c, e, int(s)) not in done
        ]
        usable = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        cores: queue.Queue | None = None
        if args.jobs > 1 and len(usable) >= args.jobs:
            cores = queue.Queue()
            for core in usable[: args.jobs]:
                cores.put(core)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with ThreadPoolExecutor(max_workers=args.jobs) as pool, open(args.out, "a" if args.append else "w") as f:
            futures = [pool.submit(run_one, c, e, s, args, cores) for c, e, s in todo]
            header = machine_header(args)
            for fut in futures:
                record = fut.result()
                if record is not None:
                    record["header"] = header
                    runs.append(record)
                    f.write(json.dumps(record) + "\n")
                    f.flush()
        out_prefix = os.path.splitext(args.out)[0]
    table = report(runs, header)
    print("\n" + table)
    with open(out_prefix + ".md", "w") as f:
        f.write(table + "\n")
    for path in plot(runs, out_prefix):
        print("plot:", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
