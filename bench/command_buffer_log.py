"""Summarize XLA's command-buffer (CUDA graph) updates from a run's log: how often each graph was re-recorded,
how long that took, and how many buffer allocations had moved.

XLA re-records a command buffer before a launch when a buffer its commands touch has a new address since the
last launch (``command_buffer::update`` in a profiler trace). Run the program with

    TF_CPP_MIN_LOG_LEVEL=0 TF_CPP_VMODULE=command_buffer_thunk=3 python ... 2> run.log

then ``python bench/command_buffer_log.py run.log``. Graphs are told apart by their command count.
"""

from __future__ import annotations

import argparse
import re
import statistics
from collections import Counter, defaultdict

UPDATE = re.compile(r"Update command buffer .*?after (\d+) executions.*?num_commands=(\d+); updated_allocs=(\d+)")
UPDATED = re.compile(r"Updated command buffer in (\d+) .*?num_commands=(\d+)")


def summarize(lines: list[str]) -> dict[int, dict[str, object]]:
    """Per command count: updates, their p50 duration, the executions between updates, moved allocations."""
    updates: dict[int, Counter] = defaultdict(Counter)
    durations: dict[int, list[int]] = defaultdict(list)
    runs: dict[int, list[int]] = defaultdict(list)
    for line in lines:
        if m := UPDATE.search(line):
            after, n, moved = (int(g) for g in m.groups())
            updates[n][moved] += 1
            runs[n].append(after)
        elif m := UPDATED.search(line):
            durations[int(m.group(2))].append(int(m.group(1)))
    return {
        n: {
            "updates": sum(updates[n].values()),
            "update_us_p50": statistics.median(durations[n]) if durations[n] else None,
            "executions_between_updates_p50": statistics.median(runs[n]) if runs[n] else None,
            "moved_allocations": dict(sorted(updates[n].items())),
        }
        for n in sorted(updates)
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log")
    args = p.parse_args()
    with open(args.log, errors="replace") as f:
        lines = f.readlines()
    print(args.log)
    for n, row in summarize(lines).items():
        print(f"  num_commands={n}: {row}")


if __name__ == "__main__":
    main()
