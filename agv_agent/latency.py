"""A fixed-bin latency histogram: what each agent reports, and what a fleet pools.

An agent's own p99 (agv_agent.node keeps its samples) says how its worst moments went; the
fleet's p99 over every state delivery needs the distributions themselves, so each agent also
publishes its counts in these bins (the `latency_hist` field of its `stats`) and the launcher
and `bench fleet` add them up. The bins are log-spaced, 20 per decade (±6 %), from 0.05 ms to
2 s; a percentile is read as the upper edge of the bin it falls in, so it never understates.
"""
from __future__ import annotations

import bisect
import math

PER_DECADE = 20
LO_MS, HI_MS = 0.05, 2000.0
# upper edges of the bins; one more bin above the last edge holds everything slower
EDGES_MS: tuple[float, ...] = tuple(
    LO_MS * 10 ** (i / PER_DECADE)
    for i in range(round(PER_DECADE * math.log10(HI_MS / LO_MS)) + 1))
N_BINS = len(EDGES_MS) + 1


def new_counts() -> list[int]:
    return [0] * N_BINS


def add(counts: list[int], ms: float) -> None:
    counts[bisect.bisect_left(EDGES_MS, ms)] += 1


def merge(histograms) -> list[int]:
    total = new_counts()
    for h in histograms:
        if h is not None and len(h) == N_BINS:
            for i, n in enumerate(h):
                total[i] += n
    return total


def percentile(counts, q: float) -> float | None:
    """Upper edge [ms] of the bin holding the q-th percentile (inf: above the last edge);
    None when the histogram is empty."""
    n = sum(counts)
    if n == 0:
        return None
    rank = q / 100.0 * n
    seen = 0
    for i, c in enumerate(counts):
        seen += c
        if seen >= rank and c:
            return EDGES_MS[i] if i < len(EDGES_MS) else math.inf
    return math.inf


def fraction_above(counts, ms: float) -> float | None:
    """Share of samples in bins wholly above `ms` (a lower bound on the true share)."""
    n = sum(counts)
    if n == 0:
        return None
    first = bisect.bisect_left(EDGES_MS, ms) + 1    # the first bin whose lower edge >= ms
    return sum(counts[first:]) / n
