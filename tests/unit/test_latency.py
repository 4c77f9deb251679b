"""The fleet's pooled latency: bins, percentiles read at bin upper edges, merging."""
import math

import numpy as np

from agv_agent import latency as L


def test_bins_are_log_spaced_and_a_percentile_never_understates():
    edges = np.array(L.EDGES_MS)
    assert np.all(np.diff(np.log10(edges)) > 0)
    assert np.allclose(np.diff(np.log10(edges)), 1.0 / L.PER_DECADE)
    rng = np.random.default_rng(3)
    xs = rng.lognormal(mean=0.0, sigma=1.0, size=5000)
    counts = L.new_counts()
    for x in xs:
        L.add(counts, float(x))
    for q in (50, 90, 99):
        exact = float(np.percentile(xs, q, method="inverted_cdf"))
        got = L.percentile(counts, q)
        assert exact <= got <= exact * 10 ** (1.0 / L.PER_DECADE) + 1e-12


def test_merged_histograms_give_the_pooled_percentile_not_the_worst_agents():
    quiet, noisy = L.new_counts(), L.new_counts()
    for _ in range(990):
        L.add(quiet, 0.5)
    for _ in range(95):
        L.add(noisy, 0.5)
    for _ in range(5):
        L.add(noisy, 20.0)            # 5 % of this agent's deliveries are slow
    assert L.percentile(noisy, 99) >= 20.0
    pooled = L.merge([quiet, noisy, None, [1, 2]])   # absent or malformed: ignored
    assert sum(pooled) == 1090
    assert L.percentile(pooled, 99) < 1.0            # 5 slow of 1090 deliveries
    assert math.isclose(L.fraction_above(pooled, 5.0), 5 / 1090)


def test_empty_and_overflow():
    counts = L.new_counts()
    assert L.percentile(counts, 99) is None and L.fraction_above(counts, 1.0) is None
    L.add(counts, 1e6)
    assert L.percentile(counts, 50) == math.inf
