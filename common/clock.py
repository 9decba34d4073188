"""The one clock of the project: CLOCK_MONOTONIC in integer nanoseconds.

All timestamps (frame sender stamps, arrival stamps, tick deadlines) come from `now_ns`, so
figures measured by different processes on one host are comparable. Between hosts they are not;
the supervisor says so (DESIGN.md, "Timing").
"""
from __future__ import annotations

import time

NS_PER_S = 1_000_000_000
NS_PER_US = 1_000


def now_ns() -> int:
    """Monotonic time in nanoseconds (same clock as time.monotonic_ns / CLOCK_MONOTONIC)."""
    return time.monotonic_ns()


def now_s() -> float:
    """Monotonic time in seconds, for code that wants floats."""
    return time.monotonic_ns() / NS_PER_S


class Deadlines:
    """Absolute-deadline ticker: tick k is due at start_ns + k * period_ns.

    Sleeping to absolute deadlines (never `sleep(period)`) keeps the tick rate exact over time;
    lateness (wake-up minus deadline) is returned so the caller can report it. The last
    `spin_ns` before a deadline are busy-waited, because `time.sleep` overshoots by tens of
    microseconds on a loaded Linux host.
    """

    def __init__(self, period_s: float | None = None, spin_s: float = 0.0002, start_ns: int | None = None, *,
                 period_ns: int | None = None):
        if period_ns is None:
            if not (period_s is not None and period_s > 0):
                raise ValueError(f"period_s must be > 0, got {period_s!r}")
            period_ns = int(round(period_s * NS_PER_S))
        if not period_ns > 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns!r}")
        self.period_ns = int(period_ns)
        self.spin_ns = max(0, int(spin_s * NS_PER_S))
        self.start_ns = now_ns() if start_ns is None else start_ns
        self.k = 0

    @property
    def deadline_ns(self) -> int:
        return self.start_ns + self.k * self.period_ns

    def wait(self) -> int:
        """Block until the next deadline; return lateness in ns (>= 0) and advance to the next tick."""
        deadline = self.deadline_ns
        t = now_ns()
        remaining = deadline - t - self.spin_ns
        if remaining > 0:
            time.sleep(remaining / NS_PER_S)
        t = now_ns()
        while t < deadline:
            t = now_ns()
        self.k += 1
        return t - deadline

    def skip_missed(self) -> int:
        """Jump over deadlines already past (after a long stall); return how many were skipped."""
        t = now_ns()
        behind = (t - self.deadline_ns) // self.period_ns
        if behind > 0:
            self.k += int(behind)
            return int(behind)
        return 0
