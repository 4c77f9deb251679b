"""What the machine itself does to a fleet: host CPU steal, and scheduling jitter.

    agv-fleet bench host [--seconds 10]

Both meters also run inside `bench fleet` during every row. StealMeter reads the `steal`
column of /proc/stat (CPU time the hypervisor took from this VM). JitterMeter is a
cyclictest-like probe: a thread of this (light) process sleeps 1 ms over and over and records
how late it wakes; that lateness (the OS getting it a core, then the GIL) is the floor under
any latency a message handler on this machine can have.
"""
from __future__ import annotations

import os
import threading
import time

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="how long to measure (default 10)")


class _Meter:
    """Runs `_run` in a thread while in the `with` block; `_run` ends when `_stop` is set."""

    def __init__(self):
        self._stop = threading.Event()

    def _run(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


class StealMeter(_Meter):
    """Samples the `steal` column of /proc/stat every 100 ms while in the `with` block."""

    def __init__(self, period_s: float = 0.1):
        super().__init__()
        self.period_s = period_s
        self.total_ms = None
        self.stalls = None

    @staticmethod
    def _read() -> int | None:
        try:
            with open("/proc/stat") as f:
                return int(f.readline().split()[8])   # cpu user nice system idle ... steal
        except (OSError, IndexError, ValueError):
            return None

    def _run(self) -> None:
        hz = os.sysconf("SC_CLK_TCK")
        prev = first = self._read()
        if first is None:
            return
        stalls = 0
        while not self._stop.wait(self.period_s):
            cur = self._read()
            stalls += int((cur - prev) * 1000 / hz >= 50)
            prev = cur
        self.total_ms = round((prev - first) * 1000 / hz)
        self.stalls = stalls


class JitterMeter(_Meter):
    """Wake-up lateness of a thread sleeping `sleep_s` at a time, while in the `with` block."""

    def __init__(self, sleep_s: float = 0.001):
        super().__init__()
        self.sleep_s = sleep_s
        self.late_ms: list[float] = []

    def _run(self) -> None:
        while not self._stop.is_set():
            t = time.perf_counter()
            time.sleep(self.sleep_s)
            self.late_ms.append((time.perf_counter() - t - self.sleep_s) * 1e3)

    def result(self) -> dict:
        a = np.asarray(self.late_ms)
        if not len(a):
            return {"jitter_ms_p50": None, "jitter_ms_p99": None, "jitter_ms_p999": None}
        return {f"jitter_ms_{name}": round(float(np.percentile(a, q)), 3)
                for name, q in (("p50", 50), ("p99", 99), ("p999", 99.9))}


def run(args) -> dict:
    with StealMeter() as steal, JitterMeter() as jitter:
        time.sleep(args.seconds)
    return {"seconds": args.seconds, "steal_ms": steal.total_ms, "steal_stalls": steal.stalls,
            "wakeups": len(jitter.late_ms), **jitter.result()}
