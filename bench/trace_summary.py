"""Summarize a JAX profiler trace (``perfetto_trace.json.gz`` from ``jax.profiler.trace(...,
create_perfetto_trace=True)``, as bench/step_overhead.py --trace writes): total and count of each event per
thread, largest first. Run: ``python bench/trace_summary.py TRACE_DIR [--top 25] [--thread python]``."""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import pathlib


def summarize(path: pathlib.Path, top: int, thread_filter: str | None, runtime_only: bool = False) -> list[str]:
    with gzip.open(path) as f:
        data = json.load(f)
    events = data["traceEvents"] if isinstance(data, dict) else data
    names = {(e.get("pid"), e.get("tid")): e["args"]["name"] for e in events if e.get("name") == "thread_name"}
    procs = {e.get("pid"): e["args"]["name"] for e in events if e.get("name") == "process_name"}
    totals: dict[tuple[str, str], list[float]] = collections.defaultdict(lambda: [0.0, 0])
    for e in events:
        if e.get("ph") != "X":
            continue
        thread = f"{procs.get(e.get('pid'), e.get('pid'))}/{names.get((e.get('pid'), e.get('tid')), e.get('tid'))}"
        if thread_filter and thread_filter not in thread:
            continue
        if runtime_only and e.get("name", "").startswith("$"):  # "$..." are Python frames
            continue
        entry = totals[(thread, e.get("name", "?"))]
        entry[0] += float(e.get("dur", 0.0))
        entry[1] += 1
    rows = sorted(totals.items(), key=lambda kv: -kv[1][0])[:top]
    return [f"{tot / 1e3:10.2f} ms {cnt:7d}x  {thread}  {name}" for (thread, name), (tot, cnt) in rows]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("trace_dir")
    p.add_argument("--top", type=int, default=25)
    p.add_argument("--thread", default=None, help="only threads whose name contains this")
    p.add_argument("--runtime-only", action="store_true", help="leave out Python frames (events named $...)")
    args = p.parse_args()
    for path in sorted(pathlib.Path(args.trace_dir).rglob("perfetto_trace.json.gz")):
        print(f"# {path}")
        print("\n".join(summarize(path, args.top, args.thread, args.runtime_only)))


if __name__ == "__main__":
    main()
