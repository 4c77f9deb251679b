"""The agent's timing series: numpy percentiles over the last maxlen values."""
import numpy as np
import pytest

from agv_agent.samples import Samples


def test_percentiles_and_mean_match_numpy_while_growing():
    rng = np.random.default_rng(0)
    xs = rng.exponential(3.0, 1000)
    s = Samples(5000)
    for x in xs:
        s.add(x)
    assert len(s) == 1000
    assert s.percentiles(50, 99) == pytest.approx(list(np.percentile(xs, [50, 99])))
    assert s.mean() == pytest.approx(xs.mean())


def test_a_full_series_keeps_the_last_maxlen_values():
    s = Samples(100)
    for x in range(1000):
        s.add(float(x))
    assert len(s) == 100
    assert sorted(s.values()) == [float(x) for x in range(900, 1000)]
    assert s.percentiles(0, 100) == [900.0, 999.0]


def test_an_empty_series_reads_zero_and_a_copy_is_independent():
    s = Samples(10)
    assert s.percentiles(50, 99) == [0.0, 0.0] and s.mean() == 0.0
    c = s.copy()
    c.add(5.0)
    assert len(c) == 1 and len(s) == 0
    s.add(1.0)
    s.add(2.0)
    c = s.copy()
    s.add(100.0)
    assert c.percentiles(100) == [2.0]
    with pytest.raises(ValueError):
        Samples(0)
