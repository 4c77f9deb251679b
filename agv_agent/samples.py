"""A float series kept for its percentiles and mean: the agent's timing counters.

An agent appends a few samples every control cycle (stage CPU times, the cycle's wall time)
and every received state (its latency), and reports their p50 / p99 once a second. Lists of
Python floats handed to np.percentile cost 2.6 ms per report at 20 000 samples, on the control
thread, so one cycle a second was late by that much. Here a sample is one store into a numpy
buffer and a report one np.percentile call per series (0.36 ms at 20 000 samples, far less
for the few thousand of a typical run).
"""
from __future__ import annotations

import numpy as np


class Samples:
    """The last `maxlen` values appended (all of them while fewer). Order is not kept: only
    order-free statistics are offered. Not thread-safe; callers that share it lock."""

    def __init__(self, maxlen: int = 20_000):
        if maxlen < 1:
            raise ValueError("Samples maxlen must be >= 1")
        self.maxlen = int(maxlen)
        self._buf = np.empty(min(self.maxlen, 256))
        self._n = 0            # values stored (<= maxlen)
        self._next = 0         # where the next value goes once the buffer is full

    def __len__(self) -> int:
        return self._n

    def add(self, x: float) -> None:
        if self._n < self.maxlen:
            if self._n == len(self._buf):
                grown = np.empty(min(max(2 * len(self._buf), 16), self.maxlen))
                grown[:self._n] = self._buf
                self._buf = grown
            self._buf[self._n] = x
            self._n += 1
            return
        self._buf[self._next] = x          # full: overwrite the oldest
        self._next = (self._next + 1) % self.maxlen

    def copy(self) -> Samples:
        """An independent copy (for a reader to take under its lock, and use outside it)."""
        out = Samples(self.maxlen)
        out._buf, out._n, out._next = self._buf[:self._n].copy(), self._n, self._next
        return out

    def values(self) -> np.ndarray:
        """A copy of the stored values (in no particular order)."""
        return self._buf[:self._n].copy()

    def percentiles(self, *qs: float) -> list[float]:
        """np.percentile (linear) of the stored values at each q; 0.0 each when empty."""
        if not self._n:
            return [0.0] * len(qs)
        return [float(x) for x in np.percentile(self._buf[:self._n], qs)]

    def mean(self) -> float:
        return float(self._buf[:self._n].mean()) if self._n else 0.0
