#!/usr/bin/env python
"""The thesis's locomotion tables (chapter 6) in simulation, one subcommand per table, on the elastic quadruped
(``sbx_fast/ElasticQuadruped-v0`` / ``...Pronk-v0``, CPU MuJoCo) and gymnasium's MuJoCo tasks.

    trot        Table 6.4: RL from scratch (task-space actions, DroQ-style UTD 10), hand-tuned oscillators,
                CMA-ES-optimized oscillators, hand-tuned + RL, optimized + RL: speed, falls, mean R, continuity
    pronk       Table 6.5: the four oscillator arms of the pronk: reward, jump height, drift and rotation costs, R
    transfer    Table 6.2 + sim-to-sim: SAC and the oscillators trained on the nominal model, evaluated on
                perturbed ones (motor latency, friction, mass, all three): the speed kept
    robustness  Fig. 6.4's shape: noise on the first observation entry, sensor failures type I (0) / II (5),
                5 N random pushes with p = 5 % a step; SAC against the oscillators
    mujoco      Table 6.3: joint-space oscillators (full and the three ablations of eq. 6.2) optimized by CMA-ES
                on gymnasium's v5 Swimmer / Hopper / HalfCheetah / Walker2d / Ant (host form: one episode a trial)
    energy      Fig. 6.12: joint and motor velocity of the front-right knee and the energies along a trot,
                hand-tuned against optimized oscillators

Small here (a shared CPU), large on a GPU machine::

    nice -n 15 python bench/locomotion.py trot --budget 3000 --seeds 0,1,2 --trials 30
    python bench/locomotion.py trot --budget 100000 --seeds 0,1,2,3,4 --trials 250 --form batched --population 64

Each subcommand writes ``<out-dir>/locomotion_<table><suffix>.jsonl`` (one record per arm and seed, then the
summary rows) and ``.md`` (the table, the thesis's numbers beside ours, the command). Trained models and optimized
parameters are cached in ``--cache`` (keyed by table, arm, budget and seed) so that ``transfer`` and
``robustness`` reuse the same SAC and oscillators. Without Optuna (the GPU image) CMA-ES runs on ``cmaes``
directly, the same algorithm in the same normalized search space.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

TROT_ID, PRONK_ID = "sbx_fast/ElasticQuadruped-v0", "sbx_fast/ElasticQuadrupedPronk-v0"
FR_KNEE = 3  # JOINT_NAMES: fl_hip, fl_knee, fr_hip, fr_knee, ...

# --- the thesis's numbers ----------------------------------------------------------------------------------

THESIS_TROT = {  # Table 6.4 (real robot): speed (m/s), mean R
    "rl_scratch": (0.14, "1.4 +/- 0.1"),
    "hand_tuned": (0.15, "1.4 +/- 0.1"),
    "optimized": (0.26, "1.9 +/- 0.1"),
    "hand_tuned_rl": (0.19, "1.6 +/- 0.1"),
    "optimized_rl": (0.34, "2.0 +/- 0.3"),
}
THESIS_PRONK = {  # Table 6.5 (real robot): reward (10^3), max height (cm), failures, mean R
    "hand_tuned": ("1.0 +/- 0.1", 7.3, "1", "2.9 +/- 0.2"),
    "optimized": ("1.4 +/- 0.2", 9.3, "1", "3.3 +/- 0.2"),
    "hand_tuned_rl": ("1.4 +/- 0.1", 8.1, "0", "3.2 +/- 0.2"),
    "optimized_rl": ("1.6 +/- 0.1", 9.4, "0", "3.5 +/- 0.3"),
}
THESIS_TRANSFER = {"sac": ("0.81 +/- 0.02", "0.04 +/- 0.01"), "optimized": ("0.55 +/- 0.03", "0.36 +/- 0.01")}
THESIS_MUJOCO = {  # Table 6.3 (v4): neither, no_phase, no_swing, full
    "Ant": ("1167 +/- 3", "1173 +/- 3", "1239 +/- 8", "1235 +/- 6"),
    "HalfCheetah": ("2221 +/- 27", "2245 +/- 30", "2532 +/- 42", "2400 +/- 31"),
    "Hopper": ("929 +/- 9", "785 +/- 28", "986 +/- 7", "1241 +/- 30"),
    "Swimmer": ("-119 +/- 8", "-82 +/- 6", "356 +/- 0", "356 +/- 0"),
    "Walker2d": ("1484 +/- 36", "1482 +/- 34", "1140 +/- 32", "1508 +/- 27"),
}
TITLES = {
    "trot": "Table 6.4, fast trotting",
    "pronk": "Table 6.5, jumping in place",
    "transfer": "Table 6.2 and a sim-to-sim transfer",
    "robustness": "Fig. 6.4's robustness tests, on the quadruped",
    "mujoco": "Table 6.3, oscillator variants on MuJoCo tasks",
    "energy": "Fig. 6.12, velocities and energies along a trot",
}
ARM_NAMES = {
    "rl_scratch": "RL from scratch (task space)",
    "hand_tuned": "oscillators, hand-tuned",
    "optimized": "oscillators, CMA-ES",
    "hand_tuned_rl": "hand-tuned + RL",
    "optimized_rl": "optimized + RL",
    "sac": "SAC (joint space)",
}
PERTURBATIONS = {  # sim-to-sim: the randomization knobs, fixed at one value
    "nominal": {},
    "latency": {"action_latency": 2},
    "friction": {"randomization": {"friction": (0.5, 0.5)}},
    "mass": {"randomization": {"mass": (1.3, 1.3)}},
    "all": {"action_latency": 2, "randomization": {"friction": (0.5, 0.5), "mass": (1.3, 1.3)}},
}


# --- records -------------------------------------------------------------------------------------------------


class Report:
    """The jsonl records and the markdown lines of one table."""

    def __init__(self, args: argparse.Namespace, table: str):
        os.makedirs(args.out_dir, exist_ok=True)
        self.stem = os.path.join(args.out_dir, f"locomotion_{table}{args.suffix}")
        self.jsonl = self.stem + ".jsonl"
        open(self.jsonl, "w").close()
        self.lines = [
            f"# {TITLES[table]} in simulation (bench/locomotion.py {table})",
            "",
            f"Command: `python bench/locomotion.py {' '.join(sys.argv[1:])}`  ",
            f"Machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores; "
            f"{time.strftime('%Y-%m-%d %H:%M')}",
            "",
        ]

    def record(self, **values: Any) -> None:
        line = json.dumps(values, default=float)
        print(line, flush=True)
        with open(self.jsonl, "a") as f:
            f.write(line + "\n")

    def write(self, *lines: str) -> None:
        self.lines += list(lines)
        with open(self.stem + ".md", "w") as f:
            f.write("\n".join(self.lines) + "\n")
        print("\n".join(lines))


def mean_se(values: Any, digits: int = 2) -> str:
    """``mean +/- standard error`` over seeds (the thesis's format)."""
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return "n/a"
    se = v.std(ddof=1) / math.sqrt(v.size) if v.size > 1 else 0.0
    return f"{v.mean():.{digits}f} +/- {se:.{digits}f}"


# --- envs, wrappers, episodes ---------------------------------------------------------------------------------


def make_env(task: str = "trot", **kwargs: Any) -> Any:
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401

    return gym.make(TROT_ID if task == "trot" else PRONK_ID, **kwargs)


def oscillator_policy(env: Any, params: Any = None) -> Any:
    from sbx_fast.oscillators import OscillatorPolicy

    return OscillatorPolicy.for_env(env, params=params)


def rl_env(env: Any, arm: str, params: Any = None) -> Any:
    """The env an RL arm learns in: foot offsets on the oscillators (eq. 6.5), or task-space actions from scratch."""
    from sbx_fast.oscillators.residual import oscillators_plus_rl

    policy = oscillator_policy(env, params)
    if arm == "rl_scratch":  # feet held at their nominal point: the agent's action is the foot position itself
        zero = policy.oscillator.defaults.copy()
        names = policy.oscillator.param_names
        for name in ("dx_len", "dz_clear", "dz_pen"):
            if name in names:
                zero[names.index(name)] = 0.0
        policy.params = zero
        return oscillators_plus_rl(env, policy, offset_scale=(0.06, 0.04))
    return oscillators_plus_rl(env, policy)


class FirstEntryPerturbation:
    """Fig. 6.4's sensor faults on the first observation entry: Gaussian noise, or a failure reading a constant."""

    def __init__(self, env: Any, noise_std: float = 0.0, failure: float | None = None, seed: int = 0):
        self.env, self.noise_std, self.failure = env, noise_std, failure
        self.rng = np.random.default_rng(seed)
        self.action_space, self.observation_space, self.unwrapped = env.action_space, env.observation_space, env.unwrapped

    def _perturb(self, obs: np.ndarray) -> np.ndarray:
        obs = np.array(obs, copy=True)
        if self.failure is not None:
            obs[0] = self.failure
        elif self.noise_std > 0:
            obs[0] += self.rng.normal(0.0, self.noise_std)
        return obs

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        return self._perturb(obs), info

    def step(self, action: Any) -> tuple:
        obs, *rest = self.env.step(action)
        return (self._perturb(obs), *rest)


class RandomPush(FirstEntryPerturbation):
    """A horizontal push of ``force`` N in a random direction on the trunk, for one control step, with probability ``p``."""

    def __init__(self, env: Any, force: float = 5.0, p: float = 0.05, seed: int = 0):
        super().__init__(env, seed=seed)
        self.force, self.p = force, p

    def step(self, action: Any) -> tuple:
        data = self.unwrapped.data
        if self.rng.random() < self.p:
            angle = self.rng.uniform(0.0, 2 * math.pi)
            data.xfrc_applied[1, :2] = self.force * np.array([math.cos(angle), math.sin(angle)])
        out = self.env.step(action)
        data.xfrc_applied[1, :] = 0.0
        return out


def run_episodes(env: Any, policy: Callable[[Any], Any], n_episodes: int, seed: int) -> dict[str, float]:
    """
    Run whole episodes and measure what the tables report (means over the episodes).

    :param env: the quadruped env, possibly wrapped (a residual wrapper's ``info["env_action"]`` is the motor action)
    :param policy: observation -> action; a ``reset()`` method is called at each episode's start
    :param n_episodes: episodes
    :param seed: the first episode's seed
    """
    from sbx_fast.common.continuity import continuity_cost
    from sbx_fast.envs.metrics import spring_use_ratio

    rows: dict[str, list[float]] = {
        k: [] for k in ("speed", "fell", "reward", "R", "continuity", "height", "drift", "rotation")
    }
    base = env.unwrapped
    for episode in range(n_episodes):
        if hasattr(policy, "reset"):
            policy.reset()
        obs, _ = env.reset(seed=seed + episode)
        x0, z0 = float(base.data.qpos[0]), float(base.data.qpos[2])
        qd, thd, actions, heights, total, drift, rotation = [], [], [], [], 0.0, 0.0, 0.0
        done, terminated = False, False
        while not done:
            action = np.asarray(policy(obs))
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            total += float(reward)
            drift += info.get("drift_cost", 0.0)
            rotation += info.get("rotation_cost", 0.0)
            qd.append(info["joint_velocity"])
            thd.append(info["motor_velocity"])
            actions.append(np.clip(info.get("env_action", action), -1.0, 1.0))
            heights.append(info["trunk_height"])
        duration = len(actions) / base.task.config.control_frequency
        rows["speed"].append((info["x_position"] - x0) / duration)
        rows["fell"].append(float(terminated))
        rows["reward"].append(total)
        rows["R"].append(float(np.nanmean(spring_use_ratio(np.array(qd), np.array(thd)))))
        rows["continuity"].append(continuity_cost(np.array(actions)))
        rows["height"].append(100.0 * (max(heights) - z0))
        rows["drift"].append(drift)
        rows["rotation"].append(rotation)
    return {k: float(np.nanmean(v)) for k, v in rows.items()}


# --- optimizing and training (cached) ------------------------------------------------------------------------


def _cmaes_loop(oscillator: Any, evaluate: Callable[[np.ndarray], np.ndarray], trials: int, population: int | None,
                seed: int, start: str) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """CMA-ES on ``cmaes`` alone (no Optuna): normalized [0, 1] space, sigma 1/6, as both library forms."""
    from cmaes import CMA

    from sbx_fast.optimize.cmaes_batched import default_population_size
    from sbx_fast.optimize.result import denormalize, normalize

    n = oscillator.n_params
    size = population or default_population_size(n)
    mean = np.full(n, 0.5) if start == "center" else np.clip(normalize(oscillator, oscillator.defaults), 0, 1)
    cma = CMA(mean=mean, sigma=1 / 6, bounds=np.tile([0.0, 1.0], (n, 1)), population_size=size, seed=seed)
    params, values = [], []
    for _ in range(math.ceil(trials / size)):
        unit = np.stack([cma.ask() for _ in range(size)])
        rows = denormalize(oscillator, unit)
        v = np.nan_to_num(np.asarray(evaluate(rows), np.float64), nan=-1e9)
        cma.tell([(u, -x) for u, x in zip(unit, v, strict=True)])
        params.append(rows)
        values.append(v)
    params_all, values_all = np.concatenate(params), np.concatenate(values)
    return params_all[int(np.argmax(values_all))], values_all


def optimize(args: argparse.Namespace, env: Any, oscillator: Any, seed: int, key: str) -> tuple[np.ndarray, list]:
    """CMA-ES over the oscillator's parameters (host or batched form); cached. :return: best params, history."""
    path = os.path.join(args.cache, f"{key}_{args.form}_{args.trials}_{seed}.json")
    if os.path.exists(path):
        with open(path) as f:
            saved = json.load(f)
        return np.array(saved["params"]), saved["history"]
    start = time.perf_counter()
    try:
        import optuna  # noqa: F401

        have_optuna = True
    except ImportError:
        have_optuna = False
    if args.form == "host":
        if have_optuna:
            from sbx_fast.optimize.host import optimize_host

            result = optimize_host(env, oscillator, n_trials=args.trials, seed=seed, top_k=min(5, args.trials),
                                   n_final_episodes=3, start=args.start, population_size=args.population)  # fmt: skip
            best, history = result.best_params, result.values.tolist()
        else:
            from sbx_fast.optimize.objective import objective_of, run_episode
            from sbx_fast.oscillators import OscillatorPolicy

            dt = float(getattr(getattr(env.unwrapped, "task", None), "config", None).control_dt) if hasattr(
                env.unwrapped, "task") else float(env.unwrapped.dt)  # fmt: skip
            objective = objective_of(getattr(env.unwrapped, "task", None))
            counter = iter(range(10**9))

            def evaluate(rows: np.ndarray) -> np.ndarray:
                policy = OscillatorPolicy(oscillator, rows[0], dt)
                out = []
                for row in rows:
                    policy.params = row
                    out.append(objective(run_episode(env, policy, seed=seed * 100_000 + next(counter))[0]))
                return np.array(out)

            best, history = _cmaes_loop(oscillator, evaluate, args.trials, args.population, seed, args.start)
            history = history.tolist()
    else:
        import jax

        from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

        mjx_env = ElasticQuadrupedMJX(task=env.unwrapped.task.task)
        if have_optuna:
            from sbx_fast.optimize.cmaes_batched import optimize_batched

            result = optimize_batched(mjx_env, oscillator, n_trials=args.trials, population_size=args.population,
                                      seed=seed, top_k=min(5, args.trials), n_final_episodes=3, start=args.start)  # fmt: skip
            best, history = result.best_params, result.values.tolist()
        else:
            from sbx_fast.optimize.batched import make_batch_evaluator

            batch = make_batch_evaluator(mjx_env, oscillator)
            keys = iter(jax.random.split(jax.random.key(seed), 10**4))
            best, values = _cmaes_loop(oscillator, lambda rows: np.asarray(batch(rows, next(keys))), args.trials,
                                       args.population, seed, args.start)  # fmt: skip
            history = values.tolist()
    print(f"  CMA-ES {key} seed {seed}: {len(history)} trials in {time.perf_counter() - start:.0f} s, "
          f"best trial {max(history):.3f}", flush=True)  # fmt: skip
    os.makedirs(args.cache, exist_ok=True)
    with open(path, "w") as f:
        json.dump({"params": np.asarray(best).tolist(), "history": history}, f)
    return np.asarray(best), history


def train(args: argparse.Namespace, env: Any, algo: str, key: str, seed: int) -> Any:
    """An RL agent trained for ``--budget`` env steps (DroQ at ``--gradient-steps`` per step, or SAC at UTD 1); cached."""
    import sbx_fast

    cls = getattr(sbx_fast, {"droq": "DroQ", "sac": "SAC", "crossq": "CrossQ"}[algo])
    path = os.path.join(args.cache, f"{key}_{algo}_{args.budget}_{seed}.zip")
    if os.path.exists(path):
        return cls.load(path, env=env)
    extra: dict[str, Any] = {}
    if algo == "droq":
        extra = {"gradient_steps": args.gradient_steps, "policy_delay": args.gradient_steps}
    model = cls("MlpPolicy", env, seed=seed, learning_starts=min(1000, args.budget // 5), verbose=0, **extra)
    start = time.perf_counter()
    model.learn(args.budget)
    print(f"  {algo} {key} seed {seed}: {args.budget} steps in {time.perf_counter() - start:.0f} s", flush=True)
    os.makedirs(args.cache, exist_ok=True)
    model.save(path)
    return model


def deterministic(model: Any) -> Callable[[Any], Any]:
    return lambda obs: model.predict(obs, deterministic=True)[0]


def quadruped_arms(args: argparse.Namespace, task: str, seed: int, arms: list[str]) -> dict[str, Any]:
    """Every arm's ``(eval_env, policy)`` for one seed; the optimized parameters come from CMA-ES with that seed."""
    from sbx_fast.oscillators import OscillatorPolicy

    out: dict[str, Any] = {}
    optimized = None
    if any(a.startswith("optimized") for a in arms):
        env = make_env(task)
        oscillator = OscillatorPolicy.for_env(env).oscillator
        optimized, history = optimize(args, env, oscillator, seed, f"{task}_oscillators")
        out["_history"] = history
    for arm in arms:
        env = make_env(task)
        if arm in ("hand_tuned", "optimized"):
            out[arm] = (env, oscillator_policy(env, optimized if arm == "optimized" else None))
        elif arm == "sac":
            out[arm] = (env, deterministic(train(args, env, "sac", f"{task}_joint", seed)))
        else:
            wrapped = rl_env(env, arm, optimized if arm == "optimized_rl" else None)
            out[arm] = (wrapped, deterministic(train(args, wrapped, args.algo, f"{task}_{arm}", seed)))
    if optimized is not None:
        out["_optimized"] = optimized
    return out


def quadruped_seed(args: argparse.Namespace, task: str, arms: list[str], seed: int) -> dict[str, Any]:
    """One seed of a quadruped table: every arm built (optimized, trained) and evaluated."""
    built = quadruped_arms(args, task, seed, arms)
    metrics = {arm: run_episodes(*built[arm], args.episodes, 100 + 1000 * seed) for arm in arms}
    return {"seed": seed, "history": built.get("_history", []), "metrics": metrics}


def map_seeds(args: argparse.Namespace, fn: Callable[..., Any], *fixed: Any) -> list[Any]:
    """``fn(args, *fixed, seed)`` for every seed, in ``--jobs`` processes (spawned: each its own JAX)."""
    seeds = _seeds(args)
    if args.jobs <= 1 or len(seeds) == 1:
        return [fn(args, *fixed, seed) for seed in seeds]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # processes share one GPU
    with ProcessPoolExecutor(min(args.jobs, len(seeds)), mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(fn, *([[args] * len(seeds)] + [[f] * len(seeds) for f in fixed] + [seeds])))


def _seeds(args: argparse.Namespace) -> list[int]:
    return [int(s) for s in args.seeds.split(",")]


def _plot_history(histories: list[list[float]], path: str, ylabel: str, reference: dict[str, float]) -> None:
    try:
        import matplotlib  # noqa: F401

        from sbx_fast.optimize.plot import plot_history
    except ImportError:
        print("no matplotlib: the history plot is skipped")
        return
    plot_history(histories[0], path, ylabel=ylabel, title=f"CMA-ES history (seed {0}, {len(histories[0])} trials)",
                 reference=reference)  # fmt: skip


# --- the tables ----------------------------------------------------------------------------------------------


def table_trot(args: argparse.Namespace) -> None:
    report = Report(args, "trot")
    arms = ["rl_scratch", "hand_tuned", "optimized", "hand_tuned_rl", "optimized_rl"]
    arms = [a for a in arms if args.arms is None or a in args.arms.split(",")]
    results: dict[str, list[dict]] = {a: [] for a in arms}
    histories = []
    for out in map_seeds(args, quadruped_seed, "trot", arms):
        histories.append(out["history"])
        for arm, m in out["metrics"].items():
            results[arm].append(m)
            report.record(table="6.4", arm=arm, seed=out["seed"], budget=args.budget, trials=args.trials, **m)
    rows = ["| arm | speed (m/s) | falls / episode | mean R | continuity cost | thesis speed (robot) | thesis mean R |",
            "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for arm in arms:
        r = results[arm]
        summary = {k: [x[k] for x in r] for k in r[0]}
        report.record(table="6.4", arm=arm, summary=True, **{k: float(np.mean(v)) for k, v in summary.items()})
        t = THESIS_TROT[arm]
        rows.append(f"| {ARM_NAMES[arm]} | {mean_se(summary['speed'])} | {np.mean(summary['fell']):.2f} | "
                    f"{mean_se(summary['R'])} | {mean_se(summary['continuity'], 3)} | {t[0]} | {t[1]} |")  # fmt: skip
    hand = float(np.mean([x["speed"] for x in results["hand_tuned"]]))
    _plot_history(histories, report.stem + "_history.png", "mean forward speed (m/s)", {"hand-tuned": hand})
    report.write(f"{len(_seeds(args))} seeds, {args.episodes} episodes of 5 s each; RL arms: {args.algo} "
                 f"(UTD {args.gradient_steps}), {args.budget} env steps each; CMA-ES: {args.trials} trials, "
                 f"{args.form} form, start {args.start}. Thesis: the real robot.", "", *rows, "",
                 f"Optimization history (seed 0): `{os.path.basename(report.stem)}_history.png`")  # fmt: skip


def table_pronk(args: argparse.Namespace) -> None:
    report = Report(args, "pronk")
    arms = ["hand_tuned", "optimized", "hand_tuned_rl", "optimized_rl"]
    arms = [a for a in arms if args.arms is None or a in args.arms.split(",")]
    results: dict[str, list[dict]] = {a: [] for a in arms}
    histories = []
    for out in map_seeds(args, quadruped_seed, "pronk", arms):
        histories.append(out["history"])
        for arm, m in out["metrics"].items():
            results[arm].append(m)
            report.record(table="6.5", arm=arm, seed=out["seed"], budget=args.budget, trials=args.trials, **m)
    rows = ["| arm | reward | max height (cm) | drift cost | angular vel. cost | falls / episode | mean R | "
            "thesis reward (10^3) | thesis height (cm) | thesis failures (of 5) | thesis mean R |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for arm in arms:
        s = {k: [x[k] for x in results[arm]] for k in results[arm][0]}
        report.record(table="6.5", arm=arm, summary=True, **{k: float(np.mean(v)) for k, v in s.items()})
        t = THESIS_PRONK[arm]
        rows.append(f"| {ARM_NAMES[arm]} | {mean_se(s['reward'], 1)} | {mean_se(s['height'], 1)} | "
                    f"{mean_se(s['drift'], 2)} | {mean_se(s['rotation'], 1)} | {np.mean(s['fell']):.2f} | "
                    f"{mean_se(s['R'])} | {t[0]} | {t[1]} | {t[2]} | {t[3]} |")  # fmt: skip
    hand = float(np.mean([x["reward"] for x in results["hand_tuned"]]))
    _plot_history(histories, report.stem + "_history.png", "episode reward", {"hand-tuned": hand})
    report.write(f"{len(_seeds(args))} seeds, {args.episodes} episodes of 5 s; RL arms: {args.algo} (UTD "
                 f"{args.gradient_steps}), {args.budget} env steps; CMA-ES {args.trials} trials ({args.form}). "
                 "Height: the trunk's highest point above its start. The thesis's reward scale is its robot's.",
                 "", *rows)  # fmt: skip


def table_transfer(args: argparse.Namespace) -> None:
    report = Report(args, "transfer")
    arms = ["sac", "hand_tuned", "optimized"]
    results: dict[tuple[str, str], list[dict]] = {}
    for seed in _seeds(args):
        built = quadruped_arms(args, "trot", seed, arms)
        for arm in arms:
            _, policy = built[arm]
            for name, options in PERTURBATIONS.items():
                m = run_episodes(make_env("trot", **options), policy, args.episodes, 100 + 1000 * seed)
                results.setdefault((arm, name), []).append(m)
                report.record(table="6.2", arm=arm, perturbation=name, seed=seed, budget=args.budget, **m)
    names = list(PERTURBATIONS)
    rows = ["| arm | " + " | ".join(f"{n} (m/s)" for n in names) + " | kept, all (%) | continuity cost | "
            "thesis sim | thesis real |", "| --- " * (len(names) + 5) + "|"]  # fmt: skip
    for arm in arms:
        speeds = {n: [x["speed"] for x in results[(arm, n)]] for n in names}
        kept = 100 * np.mean(speeds["all"]) / np.mean(speeds["nominal"]) if np.mean(speeds["nominal"]) > 0 else float("nan")
        cont = np.mean([x["continuity"] for x in results[(arm, "nominal")]])
        t = THESIS_TRANSFER.get(arm, ("-", "-"))
        report.record(table="6.2", arm=arm, summary=True, kept_percent=kept,
                      **{f"speed_{n}": float(np.mean(v)) for n, v in speeds.items()})  # fmt: skip
        rows.append(f"| {ARM_NAMES[arm]} | " + " | ".join(mean_se(speeds[n]) for n in names) +
                    f" | {kept:.0f} | {cont:.3f} | {t[0]} | {t[1]} |")  # fmt: skip
    described = "; ".join(f"{n}: {o}" for n, o in PERTURBATIONS.items() if o)
    report.write(f"Trained / optimized on the nominal model, evaluated on perturbed ones ({described}). "
                 f"SAC: {args.budget} env steps (UTD 1, joint-space actions); CMA-ES {args.trials} trials; "
                 f"{len(_seeds(args))} seeds, {args.episodes} episodes. The thesis's 'real' column is the robot.",
                 "", *rows)  # fmt: skip


def table_robustness(args: argparse.Namespace) -> None:
    report = Report(args, "robustness")
    arms = ["sac", "hand_tuned", "optimized"]
    noise = [float(x) for x in args.noise.split(",")]
    conditions: dict[str, Callable[[Any, int], Any]] = {"none": lambda e, s: e}
    for std in noise:
        conditions[f"noise {std:g}"] = lambda e, s, std=std: FirstEntryPerturbation(e, noise_std=std, seed=s)
    conditions["failure I (0)"] = lambda e, s: FirstEntryPerturbation(e, failure=0.0, seed=s)
    conditions["failure II (5)"] = lambda e, s: FirstEntryPerturbation(e, failure=5.0, seed=s)
    conditions["push 5 N, p=5%"] = lambda e, s: RandomPush(e, 5.0, 0.05, seed=s)
    results: dict[tuple[str, str], list[float]] = {}
    for seed in _seeds(args):
        built = quadruped_arms(args, "trot", seed, arms)
        for arm in arms:
            env, policy = built[arm]
            for name, wrap in conditions.items():
                m = run_episodes(wrap(env, seed), policy, args.episodes, 100 + 1000 * seed)
                results.setdefault((arm, name), []).append(m["speed"])
                report.record(table="fig6.4", arm=arm, condition=name, seed=seed, budget=args.budget, **m)
    rows = ["| condition | " + " | ".join(f"{ARM_NAMES[a]} (m/s, % of own nominal)" for a in arms) + " |",
            "| --- " * (len(arms) + 1) + "|"]  # fmt: skip
    for name in conditions:
        cells = []
        for arm in arms:
            nominal = np.mean(results[(arm, "none")])
            pct = 100 * np.mean(results[(arm, name)]) / nominal if nominal > 0 else float("nan")
            cells.append(f"{mean_se(results[(arm, name)])} ({pct:.0f} %)")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    report.write("Observation entry 0 (the front-left hip angle) perturbed; pushes on the trunk, horizontal, for one "
                 f"control step. SAC: {args.budget} env steps; CMA-ES {args.trials} trials; {len(_seeds(args))} "
                 f"seeds, {args.episodes} episodes. Thesis (Fig. 6.4, MuJoCo tasks): SAC degrades under noise and "
                 "failures, the open-loop oscillators do not (they read no sensor), both suffer from pushes.",
                 "", *rows)  # fmt: skip


def table_mujoco(args: argparse.Namespace) -> None:
    import gymnasium as gym

    from sbx_fast.oscillators import JointSpaceOscillator

    report = Report(args, "mujoco")
    variants = ["neither", "no_phase", "no_swing", "full"]
    envs = args.envs.split(",")
    rows = ["| env | " + " | ".join(f"{v} (ours, v5)" for v in variants) + " | " +
            " | ".join(f"{v} (thesis, v4)" for v in variants) + " |", "| --- " * 9 + "|"]  # fmt: skip
    for env_id in envs:
        scores: dict[str, list[float]] = {v: [] for v in variants}
        for seed in _seeds(args):
            for variant in variants:
                env = gym.make(env_id)
                space = env.action_space
                oscillator = JointSpaceOscillator(n_joints=int(np.prod(space.shape)), variant=variant,
                                                  low=float(space.low.min()), high=float(space.high.max()))  # fmt: skip
                best, history = optimize(args, env, oscillator, seed, f"{env_id}_{variant}")
                from sbx_fast.optimize.objective import run_episode
                from sbx_fast.oscillators import OscillatorPolicy

                policy = OscillatorPolicy(oscillator, best, float(env.unwrapped.dt))
                returns = [run_episode(env, policy, seed=10_000 + e)[0] for e in range(args.episodes)]
                scores[variant].append(float(np.mean(returns)))
                report.record(table="6.3", env=env_id, variant=variant, seed=seed, trials=args.trials,
                              mean_return=float(np.mean(returns)), best_trial=max(history))  # fmt: skip
        thesis = THESIS_MUJOCO.get(env_id.split("-")[0], ("-",) * 4)
        rows.append(f"| {env_id} | " + " | ".join(mean_se(scores[v], 0) for v in variants) + " | " +
                    " | ".join(thesis) + " |")  # fmt: skip
    report.write(f"CMA-ES, host form (one gymnasium episode a trial: no MJX model of these tasks is in sbx_fast), "
                 f"{args.trials} trials, start {args.start}; score: mean return of {args.episodes} fresh episodes "
                 f"of the best candidate, mean +/- s.e. over {len(_seeds(args))} seeds. Thesis: v4 tasks, its own "
                 "budget.", "", *rows)  # fmt: skip


def figure_energy(args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sbx_fast.envs.metrics import record_quadruped
    from sbx_fast.oscillators import OscillatorPolicy

    report = Report(args, "energy")
    env = make_env("trot")
    optimized, _ = optimize(args, env, OscillatorPolicy.for_env(env).oscillator, _seeds(args)[0], "trot_oscillators")
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    steps = int(2 * env.unwrapped.task.config.control_frequency)
    for col, (name, params) in enumerate((("hand-tuned", None), ("optimized", optimized))):
        traj = record_quadruped(env, oscillator_policy(env, params), seed=100, max_steps=steps)
        r = traj.spring_use_ratio
        report.record(figure="6.12", arm=name, R_fr_knee=float(r[FR_KNEE]), mean_R=traj.mean_spring_use_ratio,
                      spring_max=float(traj.spring.max()), kinetic_max=float(traj.kinetic.max()))  # fmt: skip
        ax = axes[0, col]
        qd, thd = traj.joint_velocities[:, FR_KNEE], traj.motor_velocities[:, FR_KNEE]
        ax.plot(traj.time, qd, label="joint velocity q_dot")
        ax.plot(traj.time, thd, label="motor velocity theta_dot")
        ax.axhline(np.abs(qd).max(), color="C0", linestyle=":")
        ax.axhline(np.abs(thd).max(), color="C1", linestyle=":")
        ax.set_title(f"{name}: front-right knee, R = {r[FR_KNEE]:.2f} (mean R {traj.mean_spring_use_ratio:.2f})")
        ax.set_ylabel("rad/s")
        ax.legend(loc="lower right", fontsize=8)
        ax = axes[1, col]
        ax.plot(traj.time, traj.spring, label="spring potential")
        ax.plot(traj.time, traj.kinetic, label="translational kinetic")
        ax.plot(traj.time, traj.gravitational - traj.gravitational.min(), label="gravitational (minus its minimum)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("J")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(report.stem + ".png", dpi=110)
    report.write(f"2 s of trot (seed 100), hand-tuned against CMA-ES-optimized ({args.trials} trials, {args.form}): "
                 f"`{os.path.basename(report.stem)}.png`")  # fmt: skip


SUBCOMMANDS = {
    "trot": table_trot,
    "pronk": table_pronk,
    "transfer": table_transfer,
    "robustness": table_robustness,
    "mujoco": table_mujoco,
    "energy": figure_energy,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("table", choices=list(SUBCOMMANDS), help="which table to run")
    parser.add_argument("--budget", type=int, default=3000, help="env steps of every RL arm (default: %(default)s)")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default: %(default)s)")
    parser.add_argument("--trials", type=int, default=30, help="CMA-ES trials per optimization (default: %(default)s)")
    parser.add_argument("--population", type=int, default=None, help="CMA-ES population (default: 4 + 3 ln n)")
    parser.add_argument(
        "--form",
        choices=("host", "batched"),
        default="host",
        help="CMA-ES form on the quadruped: host (gymnasium episodes) or batched (MJX); mujoco: host",
    )
    parser.add_argument(
        "--start",
        choices=("defaults", "center"),
        default="defaults",
        help="CMA-ES's starting mean: the hand-tuned parameters or the search space's centre",
    )
    parser.add_argument("--episodes", type=int, default=5, help="evaluation episodes per arm and seed")
    parser.add_argument("--algo", choices=("droq", "sac", "crossq"), default="droq", help="the RL arms' algorithm")
    parser.add_argument("--gradient-steps", type=int, default=10, help="DroQ's gradient steps per env step")
    parser.add_argument("--noise", default="0.1,0.5,1,2", help="robustness: noise std on observation entry 0")
    parser.add_argument("--envs", default="Swimmer-v5,Hopper-v5,HalfCheetah-v5,Walker2d-v5,Ant-v5", help="mujoco: tasks")
    parser.add_argument("--out-dir", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--arms", default=None, help="trot, pronk: only these arms (comma-separated; default: all)")
    parser.add_argument("--jobs", type=int, default=1, help="trot, pronk: seeds run in this many processes")
    parser.add_argument("--suffix", default="", help="appended to the output names (e.g. _gpu)")
    parser.add_argument("--cache", default="/tmp/locomotion_cache", help="trained models and optimized parameters")
    args = parser.parse_args()
    if args.budget < 10 or args.trials < 2 or args.episodes < 1:
        parser.error("--budget must be at least 10 env steps, --trials at least 2, --episodes at least 1")
    try:
        _seeds(args)
    except ValueError:
        parser.error(f"--seeds must be comma-separated integers, got {args.seeds!r}")
    SUBCOMMANDS[args.table](args)


if __name__ == "__main__":
    main()
