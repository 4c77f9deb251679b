"""The fleet's pooled latency: bins, percentiles read at bin upper edges, merging."""
import math

import numpy as np

from agv_agent import latency


def test_bins_are_log_spaced_and_a_percentile_never_understates():
    edges = np.array(latency.EDGES_MS)
    assert np.all(np.diff(np.log10(edges)) > 0)
    assert np.allclose(np.diff(np.log10(edges)), 1.0 / latency.PER_DECADE)
    rng = np.random.default_rng(3)
    xs = rng.lognormal(mean=0.0, sigma=1.0, size=5000)
    counts = latency.new_counts()
    for x in xs:
        latency.add(counts, float(x))
    for q in (50, 90, 99):
        exact = float(np.percentile(xs, q, method="inverted_cdf"))
        got = latency.percentile(counts, q)
        assert exact <= got <= exact * 10 ** (1.0 / latency.PER_DECADE) + 1e-12


def test_merged_histograms_give_the_pooled_percentile_not_the_worst_agents():
    quiet, noisy = latency.new_counts(), latency.new_counts()
    for _ in range(990):
        latency.add(quiet, 0.5)
    for _ in range(95):
        latency.add(noisy, 0.5)
    for _ in range(5):
        latency.add(noisy, 20.0)            # 5 % of this agent's deliveries are slow
    assert latency.percentile(noisy, 99) >= 20.0
    pooled = latency.merge([quiet, noisy, None, [1, 2]])   # absent or malformed: ignored
    assert sum(pooled) == 1090
    assert latency.percentile(pooled, 99) < 1.0            # 5 slow of 1090 deliveries
    assert math.isclose(latency.fraction_above(pooled, 5.0), 5 / 1090)


def test_empty_and_overflow():
    counts = latency.new_counts()
    assert latency.percentile(counts, 99) is None and latency.fraction_above(counts, 1.0) is None
    latency.add(counts, 1e6)
    assert latency.percentile(counts, 50) == math.inf
