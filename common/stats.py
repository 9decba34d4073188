"""Exact percentile summaries of timing samples (ns).

Samples are kept as int64 in a growing numpy buffer: a 1 kHz stream for an hour is 29 MB, and
the percentiles are exact. (The Python HdrHistogram port was tried first and gave p99.9 5 %
low on a log-normal sample of 20,000; see tests/test_supervisor_stats.py.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PERCENTILES = (50.0, 90.0, 99.0, 99.9)


@dataclass(frozen=True)
class Summary:
    """p50/p90/p99/p99.9/max in microseconds and the sample count (nan when there are none)."""

    count: int
    p50_us: float
    p90_us: float
    p99_us: float
    p999_us: float
    max_us: float

    def as_dict(self) -> dict:
        return {"count": self.count, "p50": self.p50_us, "p90": self.p90_us, "p99": self.p99_us,
                "p99.9": self.p999_us, "max": self.max_us}


class Recorder:
    """Accumulates durations in ns; negative ones (clock misuse, wrap) are counted in `negative`, not recorded."""

    def __init__(self, capacity: int = 4096) -> None:
        self._buf = np.empty(max(16, capacity), dtype=np.int64)
        self._n = 0
        self.negative = 0

    def record_ns(self, value_ns: int) -> None:
        v = int(value_ns)
        if v < 0:
            self.negative += 1
            return
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.empty_like(self._buf)])
        self._buf[self._n] = v
        self._n += 1

    def record_many_ns(self, values_ns) -> None:
        """Record an array of durations at once (negative ones counted, as in record_ns)."""
        v = np.asarray(values_ns, dtype=np.int64).ravel()
        neg = int((v < 0).sum())
        self.negative += neg
        if neg:
            v = v[v >= 0]
        need = self._n + v.size
        if need > len(self._buf):
            size = len(self._buf)
            while size < need:
                size *= 2
            buf = np.empty(size, dtype=np.int64)
            buf[: self._n] = self._buf[: self._n]
            self._buf = buf
        self._buf[self._n: need] = v
        self._n = need

    @property
    def count(self) -> int:
        return self._n

    def values_ns(self) -> np.ndarray:
        return self._buf[: self._n].copy()

    def summary(self) -> Summary:
        if self._n == 0:
            nan = float("nan")
            return Summary(0, nan, nan, nan, nan, nan)
        v = self._buf[: self._n]
        # 'higher': a reported percentile is always a value that was really observed.
        p = np.percentile(v, PERCENTILES, method="higher") / 1000.0
        return Summary(self._n, *(float(x) for x in p), float(v.max()) / 1000.0)


def summary_us(rec: Recorder) -> dict:
    """The one summary every report uses: {count, p50, p90, p99, p99.9, max} in microseconds (None when
    there are no samples), plus `negative` when durations below zero were refused."""
    d = rec.summary().as_dict()
    if not rec.count:
        d = {k: (v if k == "count" else None) for k, v in d.items()}
    if rec.negative:
        d["negative"] = rec.negative
    return d
