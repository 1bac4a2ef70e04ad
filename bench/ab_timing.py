"""Alternating A/B timing shared by the bench/*_ab.py scripts: every variant runs once per round, the order
reversed every other round, so that a drift of the machine's speed falls on all variants alike."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def alternating_rates(runs: dict[str, Callable[[], None]], rounds: int, work: float) -> dict[str, list[float]]:
    """Rates of each variant, one per round.

    :param runs: variant name -> a call that runs one timed unit of it (e.g. one ``learn()`` chunk).
    :param rounds: how many times each variant runs.
    :param work: the amount of work in one call (env steps, gradient steps, ...): a rate is ``work / seconds``.
    :return: variant name -> its ``rounds`` rates, in round order.
    """
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(rounds):
        for name in list(runs) if r % 2 == 0 else list(reversed(runs)):
            start = time.perf_counter()
            runs[name]()
            rates[name].append(work / (time.perf_counter() - start))
    return rates


def print_rates(rates: dict[str, list[float]], unit: str, baseline: str | None = None) -> None:
    """Print each variant's median rate and its runs, then every other variant's median over the baseline's.

    :param rates: what :func:`alternating_rates` returned.
    :param unit: the rate's unit, e.g. ``"env steps/s"``.
    :param baseline: the variant the others are divided by (default: the first).
    """
    baseline = baseline or next(iter(rates))
    width = max(len(name) for name in rates)
    for name, values in rates.items():
        print(f"  {name:>{width}}: median {statistics.median(values):,.1f} {unit}  ({', '.join(f'{v:,.0f}' for v in values)})")
    base = statistics.median(rates[baseline])
    print(
        "  "
        + ", ".join(f"{name} / {baseline}: {statistics.median(v) / base:.3f}" for name, v in rates.items() if name != baseline)
    )
