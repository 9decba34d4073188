"""cyclictest (Debian rt-tests) as the host's wake-up baseline, run in the same window as our loop.

    Cyclictest(interval_us=1000, priority=None, hist_max_us=100_000)
        .prepare()                   finds cyclictest, probes SCHED_FIFO (before the window)
        .start()  -> None            starts `cyclictest -m -t1 [-p PRIO] -i INTERVAL -q -h MAX --histfile F`
        .stop()   -> dict            SIGTERM (cyclictest then writes its histogram), parse, the block below
    parse_histogram(text, interval_us) -> dict   pure: the --histfile text -> figures
    fifo_permitted() -> bool         whether this process may use SCHED_FIFO (so cyclictest -p would take)
    cyclictest_path() -> str | None

The block: {"tool", "available", "policy", "interval_us", "samples", "p50_us", "p99_us", "p99.9_us",
"max_us", "min_us", "avg_us", "late_over_1ms", "overflows", "hist_max_us"}; when cyclictest is not
installed: {"available": False, "error": "rt-tests not installed (no cyclictest on PATH)"} and no figure.

One sample = one wake-up's latency (actual minus programmed, us, 1 us bins). Samples beyond the
histogram's range are counted in `overflows` (cyclictest keeps only their number and the max); a
percentile that falls among them is reported as None with `p99_at_least_us`. `late_over_1ms`:
wake-ups later than 1000 us, the figure the controller's late ticks (lateness > one 1 ms period)
are compared with. `wakeups_expected` (window / interval) beside `samples` shows how many periods
cyclictest itself never woke for (a host that stalls it for tens of ms).
"""
from __future__ import annotations

import ctypes
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FIFO_PRIORITY = 50       # the controller's SCHED_FIFO priority (controller/runtime/instrumentation.py), so both compete alike
NOT_INSTALLED = "rt-tests not installed (no cyclictest on PATH)"


def cyclictest_path() -> str | None:
    return shutil.which("cyclictest")


def fifo_permitted() -> bool:
    """True when a child process may switch itself to SCHED_FIFO (root or CAP_SYS_NICE / rtprio limit)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    try:
        return subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def _die_with_parent() -> None:
    """preexec: the child gets SIGTERM when the supervisor dies (even by kill -9), so no cyclictest is left behind."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except OSError:
        pass


def _percentile(counts: np.ndarray, total: int, q: float) -> int | None:
    """The smallest bin whose cumulative count reaches rank ceil(q/100 * total); None if it is an overflow."""
    rank = max(1, int(np.ceil(q / 100.0 * total - 1e-9)))
    cum = np.cumsum(counts)
    if cum.size == 0 or cum[-1] < rank:
        return None
    return int(np.searchsorted(cum, rank))


def parse_histogram(text: str, interval_us: int = 1000, late_us: int = 1000) -> dict:
    """Figures from cyclictest's --histfile output (one thread): 'BIN COUNT' lines and '# Key: value' lines."""
    bins: dict[int, int] = {}
    meta: dict[str, str] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                meta[key.strip()] = value.strip()
            continue
        parts = line.split()
        if len(parts) >= 2 and parts[0].isdigit() and parts[1].isdigit():
            bins[int(parts[0])] = int(parts[1])
    if not bins:
        raise ValueError("cyclictest histogram has no bins")
    size = max(bins) + 1
    counts = np.zeros(size, dtype=np.int64)
    for b, c in bins.items():
        counts[b] = c
    overflows = int(meta.get("Histogram Overflows", "0").split()[0] or 0)
    in_hist = int(counts.sum())
    total = in_hist + overflows

    def first(key):
        v = meta.get(key)
        return int(v.split()[0]) if v and v.split()[0].lstrip("-").isdigit() else None

    out = {"samples": total, "overflows": overflows, "hist_max_us": size - 1, "interval_us": interval_us,
           "min_us": first("Min Latencies"), "avg_us": first("Avg Latencies"), "max_us": first("Max Latencies"),
           "late_over_1ms": int(counts[late_us + 1:].sum()) + overflows if size > late_us + 1 else overflows}
    for q, name in ((50, "p50_us"), (90, "p90_us"), (99, "p99_us"), (99.9, "p99.9_us")):
        v = _percentile(counts, total, q) if total else None
        out[name] = v
        if v is None and total:
            out[name.replace("_us", "_at_least_us")] = size
    return out


class Cyclictest:
    """One cyclictest run bracketing the measurement window; see the module docstring."""

    def __init__(self, interval_us: int = 1000, priority: int | None = None, hist_max_us: int = 100_000):
        self.interval_us = int(interval_us)
        self.requested_priority = priority   # None: FIFO_PRIORITY if permitted; 0: SCHED_OTHER
        self.hist_max_us = int(hist_max_us)
        self.proc: subprocess.Popen | None = None
        self.policy = "SCHED_OTHER"
        self._dir = None
        self.error: str | None = None

    def prepare(self) -> None:
        """Find cyclictest and decide the policy (slow: a probe process), ahead of start()."""
        self.exe = cyclictest_path()
        if self.exe is None:
            self.error = NOT_INSTALLED
            return
        prio = self.requested_priority
        self.priority = (FIFO_PRIORITY if fifo_permitted() else 0) if prio is None else prio

    def start(self) -> None:
        if not hasattr(self, "exe"):
            self.prepare()
        if self.error is not None or self.proc is not None:
            return
        exe, prio = self.exe, self.priority
        self._dir = tempfile.TemporaryDirectory(prefix="redbot-cyclictest-")
        self.histfile = Path(self._dir.name) / "hist.txt"
        cmd = [exe, "-m", "-t1", "-i", str(self.interval_us), "-q", "-h", str(self.hist_max_us),
               f"--histfile={self.histfile}"]
        if prio > 0:
            cmd[3:3] = ["-p", str(prio)]
            self.policy = f"SCHED_FIFO {prio}"
        self.cmd = cmd
        self.start_ns = time.monotonic_ns()
        try:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                         preexec_fn=_die_with_parent)
        except OSError as e:
            self.error = f"cyclictest could not start: {e}"

    def stop(self, timeout_s: float = 5.0) -> dict:
        base = {"tool": "cyclictest", "policy": self.policy, "interval_us": self.interval_us}
        if self.error is not None or self.proc is None:
            return {**base, "available": False, "error": self.error or "cyclictest was not started: no controller ticks (TICK_TIMING) were seen"}
        p = self.proc
        window_s = (time.monotonic_ns() - self.start_ns) / 1e9
        base["window_s"] = window_s
        base["wakeups_expected"] = int(window_s * 1e6 / self.interval_us)
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
        try:
            _, err = p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
        try:
            text = self.histfile.read_text()
            block = {**base, "available": True, "command": " ".join(self.cmd), **parse_histogram(text, self.interval_us)}
        except (OSError, ValueError) as e:
            tail = (err or b"").decode(errors="replace").strip().splitlines()[-1:] or [""]
            block = {**base, "available": False, "error": f"cyclictest gave no histogram ({e}); {tail[0]}".strip("; ")}
        self._dir.cleanup()
        return block
