#!/usr/bin/env python
"""Where PPO's iteration time goes on the MJX quadruped: a profiler trace of one training epoch of sbx_fast's device
driver and of Brax's ``ppo.train``, with the hyperparameters and sizes of ``bench/mjx_training.py`` (its ``gpu``
preset unless ``--quick``), each library in its own subprocess.

Training runs 4 phases of ``--window`` iterations (the same for both libraries; Brax's epoch is one phase). The
window: after a first phase that compiles and a second one untraced, the next ``--window`` iterations (Brax: its
third training epoch, from the progress callback after epoch 2 to the one after epoch 3; sbx_fast: a third
``learn(per_phase * rollout, reset_num_timesteps=False)`` up to ``block_until_ready``).
For each trace it prints the window's wall time and, per device stream and host thread, the number of events, their
summed time and the time any event was running (the union of their intervals), then the largest device ops. A
device stream's busy fraction (union / window) tells launch gaps and host synchronizations from device work; the
event counts per iteration tell how many kernels each library launches.

    JAX_PLATFORMS=cuda python bench/ppo_mjx_trace.py --out $OUT/ppo_mjx_trace.md     # one GPU, ~2 minutes
    python bench/ppo_mjx_trace.py --quick                                           # harness check on a CPU
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mjx_training as mt  # noqa: E402  (bench/ is not a package)

TAG = "@@TRACE "


def _union(intervals: list[tuple[float, float]]) -> float:
    """Total length covered by a set of (start, end) intervals."""
    total, end_seen = 0.0, float("-inf")
    for start, end in sorted(intervals):
        if end <= end_seen:
            continue
        total += end - max(start, end_seen)
        end_seen = end
    return total


def summarize_trace(trace_dir: str, top: int) -> dict[str, Any]:
    """Per thread: events, summed and union time, span (ms); the largest ops of the busiest device thread."""
    paths = sorted(pathlib.Path(trace_dir).rglob("perfetto_trace.json.gz"))
    if not paths:
        return {"error": f"no perfetto_trace.json.gz under {trace_dir}"}
    with gzip.open(paths[-1]) as f:
        data = json.load(f)
    events = data["traceEvents"] if isinstance(data, dict) else data
    threads = {(e.get("pid"), e.get("tid")): e["args"]["name"] for e in events if e.get("name") == "thread_name"}
    procs = {e.get("pid"): e["args"]["name"] for e in events if e.get("name") == "process_name"}
    per_thread: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
    per_op: dict[str, dict[str, list[float]]] = collections.defaultdict(lambda: collections.defaultdict(lambda: [0.0, 0]))
    for e in events:
        if e.get("ph") != "X" or e.get("name", "").startswith("$"):  # "$..." are Python frames
            continue
        pid = e.get("pid")
        thread = f"{procs.get(pid, pid)}/{threads.get((pid, e.get('tid')), e.get('tid'))}"
        start, dur = float(e.get("ts", 0.0)), float(e.get("dur", 0.0))
        per_thread[thread].append((start, start + dur))
        op = per_op[thread][e.get("name", "?")]
        op[0] += dur
        op[1] += 1
    rows = []
    for thread, iv in per_thread.items():
        rows.append(
            dict(
                thread=thread,
                events=len(iv),
                sum_ms=sum(b - a for a, b in iv) / 1e3,
                union_ms=_union(iv) / 1e3,
                span_ms=(max(b for _, b in iv) - min(a for a, _ in iv)) / 1e3,
            )
        )
    rows.sort(key=lambda r: -r["union_ms"])
    device_rows = [r for r in rows if "GPU" in r["thread"] or "device" in r["thread"].lower()]
    busiest = (device_rows or rows)[0]["thread"] if rows else None
    ops = sorted(per_op[busiest].items(), key=lambda kv: -kv[1][0])[:top] if busiest else []
    return dict(
        threads=rows[:top],
        busiest=busiest,
        ops=[dict(name=name[:90], ms=tot / 1e3, count=int(cnt)) for name, (tot, cnt) in ops],
    )


def _sbx_fast(cfg: dict[str, Any], trace_dir: str) -> dict[str, Any]:
    import jax

    from sbx_fast import PPO
    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX

    sizes = mt.ppo_sizes(cfg)
    model = PPO("MlpPolicy", ElasticQuadrupedMJX(), n_envs=cfg["ppo_n_envs"], seed=cfg["seed"], **mt.ppo_common(cfg))
    window = sizes["per_phase"] * sizes["rollout"]
    model.learn(window)  # compiles
    model.learn(window, reset_num_timesteps=False)
    jax.block_until_ready(model.state)
    with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
        start = time.perf_counter()
        model.learn(window, reset_num_timesteps=False)
        jax.block_until_ready(model.state)
        wall = time.perf_counter() - start
    return dict(window_s=wall, iterations=sizes["per_phase"], env_steps=window)


def _brax(cfg: dict[str, Any], trace_dir: str) -> dict[str, Any]:
    import jax

    sizes = mt.ppo_sizes(cfg)
    marks: dict[str, float] = {}

    def hook(epochs_done: int) -> None:
        if epochs_done == 2:
            jax.profiler.start_trace(trace_dir, create_perfetto_trace=True)
            marks["start"] = time.perf_counter()
        elif epochs_done == 3:
            marks["wall"] = time.perf_counter() - marks["start"]
            jax.profiler.stop_trace()

    record = mt.ppo_brax(dict(cfg, phases=max(cfg["phases"], 3)), epoch_hook=hook)
    return dict(
        window_s=marks.get("wall"),
        iterations=sizes["per_phase"],
        env_steps=sizes["per_phase"] * sizes["rollout"],
        epoch_sps=record.get("epoch_sps"),
        jax_compat=record.get("jax_compat"),
    )


def worker(lib: str, cfg: dict[str, Any], top: int) -> None:
    import jax

    trace_dir = tempfile.mkdtemp(prefix=f"ppo_trace_{lib}_")
    record = (_sbx_fast if lib == "sbx_fast" else _brax)(cfg, trace_dir)
    record.update(lib=lib, device=str(jax.devices()[0].device_kind), jax=jax.__version__)
    record["trace"] = summarize_trace(trace_dir, top)
    print(TAG + json.dumps(record, default=str), flush=True)


def report(records: list[dict[str, Any]], command: str) -> list[str]:
    lines = [
        "# PPO on the MJX quadruped: one traced training epoch, sbx_fast vs Brax",
        "",
        f"- Command: `{command}`",
        f"- Device: {records[0].get('device') if records else '?'}; JAX {records[0].get('jax') if records else '?'}",
        "- Times in ms over the window; `union` = time at least one event of the thread ran; "
        "per iteration = divided by the window's iterations.",
        "",
    ]
    for r in records:
        if "error" in r or "trace" not in r:
            lines += [f"## {r.get('lib')}: failed", "", f"```\n{r.get('error', '')}\n```", ""]
            continue
        n, wall = r["iterations"], r["window_s"]
        sps = r["env_steps"] / wall if wall else float("nan")
        lines += [
            f"## {r['lib']}: window {wall * 1e3:,.1f} ms for {n} iterations ({wall * 1e3 / n:,.2f} ms each, "
            f"{sps:,.0f} env steps/s under the profiler)",
            "",
        ]
        if r.get("epoch_sps"):
            lines += [f"Brax's own per-epoch sps: {r['epoch_sps']}; device_put_replicated: {r.get('jax_compat')}", ""]
        lines += ["| thread | events / iteration | sum / iteration | union / iteration | busy (union / window) |"]
        lines += ["|---|---:|---:|---:|---:|"]
        for t in r["trace"].get("threads", []):
            busy = t["union_ms"] / (wall * 1e3) if wall else float("nan")
            lines.append(
                f"| {t['thread'][:70]} | {t['events'] / n:,.0f} | {t['sum_ms'] / n:,.2f} | {t['union_ms'] / n:,.2f} "
                f"| {busy:.0%} |"
            )
        lines += ["", f"Largest ops of `{r['trace'].get('busiest')}` (per iteration):", ""]
        lines += ["| op | ms | count |", "|---|---:|---:|"]
        for op in r["trace"].get("ops", []):
            lines.append(f"| `{op['name']}` | {op['ms'] / n:,.3f} | {op['count'] / n:,.1f} |")
        lines.append("")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="the small CPU preset of mjx_training.py")
    p.add_argument("--libs", default="sbx_fast,brax")
    p.add_argument("--top", type=int, default=25, help="threads and ops listed")
    p.add_argument("--window", type=int, default=2, help="iterations per phase, the traced window (a small trace)")
    p.add_argument("--timeout", type=float, default=300, help="seconds per library")
    p.add_argument("--out", default=None, help="markdown report (and .jsonl of the records)")
    p.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args()
    cfg = dict(mt.PRESETS["quick" if args.quick else "gpu"], seed=0, eval_worlds=4, eval_seed=1234)
    # 4 phases of --window iterations: the trace (and its conversion, slow for ~10^5 kernels) stays small
    cfg.update(phases=4, ppo_timesteps=4 * args.window * cfg["ppo_n_envs"] * cfg["ppo_n_steps"])
    if args.worker:
        worker(args.worker[0], json.loads(args.worker[1]), args.top)
        return
    command = "python bench/ppo_mjx_trace.py " + " ".join(sys.argv[1:])
    records = []
    for lib in args.libs.split(","):
        cmd = [sys.executable, os.path.abspath(__file__), "--top", str(args.top), "--worker", lib, json.dumps(cfg)]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
            out = proc.stdout + proc.stderr
        except subprocess.TimeoutExpired as error:
            out = f"timeout after {args.timeout} s\n{error.stdout or ''}"
        tagged = [line[len(TAG) :] for line in out.splitlines() if line.startswith(TAG)]
        records.append(json.loads(tagged[-1]) if tagged else dict(lib=lib, error=out[-3000:]))
        print(f"{lib}: done", flush=True)
    lines = report(records, command)
    print("\n".join(lines))
    if args.out:
        pathlib.Path(args.out).write_text("\n".join(lines) + "\n")
        with open(os.path.splitext(args.out)[0] + ".jsonl", "w") as f:
            f.writelines(json.dumps(r, default=str) + "\n" for r in records)


if __name__ == "__main__":
    main()
