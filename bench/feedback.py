#!/usr/bin/env python
"""Learning a gait from ratings alone, with a synthetic rater in place of the person (thesis 6.3, Fig. 6.16).

Each repetition is a rating run of ``sbx_fast.feedback``: CMA-ES (Optuna's ``CmaEsSampler``, population 10)
over the task-space trot's 5 parameters of ``sbx_fast/ElasticQuadruped-v0``; a trial is a 3 s episode (the
operator clicks within seconds), rated by ``SyntheticRater`` from its true forward speed (Gaussian noise of
0.05 m/s, five buttons 0.15 m/s apart, 0 at 0.2 m/s, a fall is -2): the rater never tells CMA-ES the speed,
only the button. The curves are the ratings (Fig. 6.16 left) and the true speed of each trial (right).

Whether it walks forward: after the trials, the best-rated trial (the latest of those that tie) is
re-evaluated over 5 full 5 s episodes and compared with the hand-tuned oscillators on the same episodes
(0.29 m/s: ``bench/results/oscillators_trot_host.json``); the generation means are compared with the
hand-tuned trot's speed over a 3 s trial.

    python bench/feedback.py --repetitions 5 --trials 100 --out bench/results/feedback_synthetic.jsonl \
        --plot bench/results/feedback_synthetic.png

Records (JSON lines): one ``trial`` record per rated trial, one ``repetition`` summary each, one ``summary``.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

ENV_ID = "sbx_fast/ElasticQuadruped-v0"
EVAL_SEED = 3_000_000


def _record(out: str | None, **values: Any) -> None:
    line = json.dumps(values)
    if values.get("kind") != "trial":
        print(line, flush=True)
    if out:
        with open(out, "a") as f:
            f.write(line + "\n")


def _eval_speed(env: Any, policy: Any, params: np.ndarray, episodes: int) -> np.ndarray:
    from sbx_fast.optimize.objective import objective_of, run_episode

    objective = objective_of(env.unwrapped.task)
    policy.params = params
    return np.array([objective(run_episode(env, policy, EVAL_SEED + e)[0]) for e in range(episodes)])


def repetition(rep: int, args: argparse.Namespace, out: str | None) -> dict[str, Any]:
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.feedback.rater import SyntheticRater
    from sbx_fast.feedback.runners import SimulatedRunner
    from sbx_fast.feedback.session import FeedbackSession, run_with_rater
    from sbx_fast.oscillators import OscillatorPolicy

    runner = SimulatedRunner(gym.make(ENV_ID, episode_seconds=args.trial_seconds), seed=rep)
    rater = SyntheticRater(noise_std=args.noise, seed=rep)
    session = FeedbackSession(
        runner, runner.oscillator, study_name=f"synthetic_{rep}", seed=rep, population_size=args.population
    )
    start = time.perf_counter()

    def log(number: int, rating: int, measured: dict[str, Any]) -> None:
        _record(out, kind="trial", repetition=rep, trial=number, rating=rating, speed=measured["speed"], fell=measured["fell"])

    history = run_with_rater(session, rater, args.trials, log)
    seconds = time.perf_counter() - start
    speeds = np.array([h["speed"] for h in history])
    ratings = np.array([h["rating"] for h in history])
    best = session.best()
    eval_env = gym.make(ENV_ID)
    policy = OscillatorPolicy.for_env(eval_env)
    oscillator = policy.oscillator
    best_speed = _eval_speed(eval_env, policy, oscillator.check_params(best["params"]), args.eval_episodes)
    generations = speeds[: len(speeds) // args.population * args.population].reshape(-1, args.population)
    summary = {
        "kind": "repetition",
        "repetition": rep,
        "trials": len(history),
        "seconds": seconds,
        "best_trial": best["trial"],
        "best_rating": best["rating"],
        "best_params": best["params"],
        "best_speed_5s": float(best_speed.mean()),
        "best_speed_5s_std": float(best_speed.std()),
        "generation_mean_speed": generations.mean(1).tolist(),
        "generation_mean_rating": ratings[: generations.size].reshape(generations.shape).mean(1).tolist(),
    }
    _record(out, **summary)
    session.close()
    eval_env.close()
    return {**summary, "speeds": speeds, "ratings": ratings}


def plot(results: list[dict[str, Any]], hand_tuned_trial: float, path: str, population: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.8))
    jitter = np.random.default_rng(0)
    for r in results:
        x = np.arange(1, len(r["ratings"]) + 1)
        left.plot(x, r["ratings"] + jitter.uniform(-0.12, 0.12, len(x)), ".", alpha=0.25, ms=4)  # ties made visible
        right.plot(x, r["speeds"], ".", alpha=0.25, ms=4)
    for ax, key in ((left, "ratings"), (right, "speeds")):
        curves = np.array([r[key][: len(results[0][key]) // population * population] for r in results], dtype=np.float64)
        gen = curves.reshape(len(results), -1, population).mean(2)
        centers = np.arange(gen.shape[1]) * population + (population + 1) / 2
        ax.plot(centers, gen.mean(0), "k-o", ms=4, label=f"generation mean ({len(results)} repetitions)")
        ax.fill_between(centers, gen.min(0), gen.max(0), color="k", alpha=0.12, label="min-max over repetitions")
        ax.set_xlabel("trial")
    right.axhline(hand_tuned_trial, color="tab:red", ls="--", label=f"hand-tuned trot ({hand_tuned_trial:.2f} m/s)")
    left.set_ylabel("rating (synthetic rater)")
    left.set_yticks([-2, -1, 0, 1, 2])
    right.set_ylabel("true forward speed (m/s), not seen by CMA-ES")
    left.set_title("learning from ratings only")
    right.set_title("ground truth")
    left.legend(loc="lower right", fontsize=8)
    right.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def replot(records: str, path: str) -> None:
    """The plot again from a records file."""
    with open(records) as f:
        rows = [json.loads(line) for line in f if line.strip()]
    summary = [r for r in rows if r["kind"] == "summary"][-1]
    results = []
    for rep in range(summary["repetitions"]):
        trials = sorted((r for r in rows if r["kind"] == "trial" and r["repetition"] == rep), key=lambda r: r["trial"])
        results.append({"ratings": np.array([t["rating"] for t in trials]), "speeds": np.array([t["speed"] for t in trials])})
    plot(results, summary["hand_tuned_speed_trial"], path, summary["population"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repetitions", type=int, default=5)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--population", type=int, default=10)
    parser.add_argument("--trial-seconds", type=float, default=3.0)
    parser.add_argument("--noise", type=float, default=0.05, help="the rater's perception noise (m/s)")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", default=None, help="JSON lines file (appended)")
    parser.add_argument("--plot", default=None, help="PNG of the learning curves")
    parser.add_argument("--report", default=None, help="only redo the --plot from this file's records")
    args = parser.parse_args()
    if args.report:
        replot(args.report, args.plot or args.report.replace(".jsonl", ".png"))
        return

    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.optimize.objective import objective_of, run_episode
    from sbx_fast.oscillators import OscillatorPolicy

    env = gym.make(ENV_ID)
    policy = OscillatorPolicy.for_env(env)
    hand_tuned = _eval_speed(env, policy, policy.oscillator.defaults, args.eval_episodes)
    trial_env = gym.make(ENV_ID, episode_seconds=args.trial_seconds)
    policy = OscillatorPolicy.for_env(trial_env)
    objective = objective_of(trial_env.unwrapped.task)
    hand_tuned_trial = float(np.mean([objective(run_episode(trial_env, policy, s)[0]) for s in range(10)]))
    results = [repetition(rep, args, args.out) for rep in range(args.repetitions)]
    best = np.array([r["best_speed_5s"] for r in results])
    last = np.array([r["generation_mean_speed"][-1] for r in results])
    first_above = [next((i for i, v in enumerate(r["generation_mean_speed"]) if v > hand_tuned_trial), None) for r in results]
    _record(
        args.out,
        kind="summary",
        repetitions=args.repetitions,
        trials=args.trials,
        population=args.population,
        trial_seconds=args.trial_seconds,
        noise=args.noise,
        hand_tuned_speed_5s=float(hand_tuned.mean()),
        hand_tuned_speed_trial=hand_tuned_trial,
        best_speed_5s=best.tolist(),
        walks_forward_above_hand_tuned=int((best > hand_tuned.mean()).sum()),
        last_generation_mean_speed=last.tolist(),
        first_generation_above_hand_tuned=first_above,
        seconds=float(sum(r["seconds"] for r in results)),
    )
    if args.plot:
        plot(results, hand_tuned_trial, args.plot, args.population)


if __name__ == "__main__":
    main()
