"""The host meters of `bench fleet` and `bench host`: they measure, and say when they cannot."""
import argparse
import json
import subprocess
import sys
import time

from agv_tools.bench import host


def test_jitter_meter_counts_wakeups_and_orders_its_percentiles():
    with host.JitterMeter(sleep_s=0.001) as jitter:
        time.sleep(0.3)                         # the measurement window, not a wait for it
    r = jitter.result()
    assert len(jitter.late_ms) > 20            # ~1 ms sleeps for 0.3 s, even on a busy box
    assert 0.0 <= r["jitter_ms_p50"] <= r["jitter_ms_p99"] <= r["jitter_ms_p999"]
    assert host.JitterMeter().result() == {"jitter_ms_p50": None, "jitter_ms_p99": None,
                                           "jitter_ms_p999": None}


def test_bench_host_prints_one_json_object():
    out = subprocess.run([sys.executable, "-m", "agv_tools.cli", "bench", "host",
                          "--seconds", "0.3"], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    assert r["wakeups"] > 20 and r["steal_ms"] is not None and r["jitter_ms_p99"] >= 0.0
    p = argparse.ArgumentParser()
    host.add_arguments(p)
    assert p.parse_args([]).seconds == 10.0
