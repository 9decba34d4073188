"""Faults injected on the bus, in one place every transport uses: frames of the command path (servo/cmd,
sent by the controller) or of the feedback path (servo/state, sent by the plant) are lost or delayed by
their sender, so every receiver, the supervisor included, sees the same loss and the same delay.

    FaultInjector(path_faults, seed, command_period_s)   .decide(frame) -> None (lost) or a delay in ns
    DelayLine(send)                                       sends delayed frames when they are due (a thread)
    parse_fault(text) -> {config key: value}              one --fault spec as config overrides

Decisions come from a generator seeded per path, drawn in send order, and a burst is placed in loop time
(the frame's command seq times the command period, not the wall clock), so a lock-step run with faults is
as deterministic as one without.
"""
from __future__ import annotations

import heapq
import math
import re
import threading
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bus.codec import seq_of
from bus.frames import SEQ_MOD
from bus.ids import topic_of
from bus.raw import RawFrame
from common.clock import now_ns
from common.errors import UsageError

PATHS = {"cmd": "servo/cmd", "fb": "servo/state"}     # fault path -> the topic its frames travel on
KINDS = ("loss", "delay_ms", "jitter_ms", "burst")


@dataclass
class FaultCounters:
    frames: int = 0          # frames of the path that went through the injector
    lost: int = 0            # lost at random (loss)
    burst_lost: int = 0      # lost inside a burst
    delayed: int = 0         # sent later than they were handed over
    delay_ns_total: int = 0

    def as_dict(self) -> dict:
        return {"frames": self.frames, "lost": self.lost, "burst_lost": self.burst_lost, "delayed": self.delayed,
                "mean_delay_ms": round(self.delay_ns_total / self.delayed / 1e6, 3) if self.delayed else 0.0}


class FaultInjector:
    """The faults of one path (common.config.PathFaults) applied to the frames of its topic."""

    def __init__(self, path: str, faults, seed: int, command_period_s: float):
        if path not in PATHS:
            raise ValueError(f"fault path {path!r}: allowed: {', '.join(PATHS)}")
        self.path, self.topic, self.faults = path, PATHS[path], faults
        self.rng = np.random.default_rng([int(seed), list(PATHS).index(path)])
        self.period_s = float(command_period_s)
        self.counters = FaultCounters()
        self._last_seq: int | None = None
        self._wraps = 0

    def applies(self, frame: RawFrame) -> bool:
        return topic_of(frame.can_id) == self.topic

    def _loop_time_s(self, frame: RawFrame) -> float | None:
        seq = seq_of(frame)
        if seq is None:
            return None
        if self._last_seq is not None and seq < self._last_seq and self._last_seq - seq > SEQ_MOD // 2:
            self._wraps += 1
        self._last_seq = seq
        return (seq + self._wraps * SEQ_MOD) * self.period_s

    def decide(self, frame: RawFrame) -> int | None:
        """None: the frame is lost; else send it after this many ns (0: now)."""
        f, c = self.faults, self.counters
        c.frames += 1
        if f.bursts:
            t = self._loop_time_s(frame)
            if t is not None and any(start <= t < start + length for start, length in f.bursts):
                c.burst_lost += 1
                return None
        if f.loss and self.rng.random() < f.loss:
            c.lost += 1
            return None
        delay_ms = f.delay_ms + (self.rng.random() * f.jitter_ms if f.jitter_ms else 0.0)
        if delay_ms <= 0:
            return 0
        d = int(round(delay_ms * 1e6))
        c.delayed += 1
        c.delay_ns_total += d
        return d


@dataclass(order=True)
class _Due:
    due_ns: int
    order: int
    frame: RawFrame = field(compare=False)


class DelayLine:
    """Frames handed over with a delay are sent by this thread when they are due, in due order."""

    def __init__(self, send: Callable[[RawFrame], None]):
        self._send = send
        self._heap: list[_Due] = []
        self._cv = threading.Condition()
        self._n = 0
        self._closed = False
        self.unsent = 0            # still waiting when the transport closed
        self._thread = threading.Thread(target=self._run, name="fault-delay-line", daemon=True)
        self._thread.start()

    def put(self, frame: RawFrame, delay_ns: int) -> None:
        with self._cv:
            self._n += 1
            heapq.heappush(self._heap, _Due(now_ns() + delay_ns, self._n, frame))
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._closed and (not self._heap or self._heap[0].due_ns > now_ns()):
                    wait = None if not self._heap else max(0.0, (self._heap[0].due_ns - now_ns()) / 1e9)
                    self._cv.wait(wait)
                if self._closed:
                    return
                item = heapq.heappop(self._heap)
            try:
                self._send(item.frame)
            except Exception:   # the transport closed or failed: counted by the transport's own send errors
                pass

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self.unsent = len(self._heap)
            self._cv.notify()
        self._thread.join(1.0)


_DURATION = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*(ms|s)\s*$")


def _seconds(text: str, what: str) -> float:
    m = _DURATION.match(text)
    if not m:
        raise UsageError(f"--fault burst: {what} {text!r}: a duration like 50ms or 2.5s")
    return float(m.group(1)) * (1e-3 if m.group(2) == "ms" else 1.0)


def parse_fault(text: str) -> dict:
    """`[cmd:|fb:]KIND=VALUE` (KIND: loss=0..1, delay_ms=MS, jitter_ms=MS, burst=LENGTH@START, e.g. 50ms@10s)
    as config overrides of faults.cmd and/or faults.fb (no path: both). UsageError naming what is allowed."""
    spec = text.strip()
    paths = list(PATHS)
    head, sep, rest = spec.partition(":")
    if sep and head in PATHS:
        paths, spec = [head], rest
    kind, eq, value = spec.partition("=")
    kind, value = kind.strip(), value.strip()
    if not eq or kind not in KINDS:
        raise UsageError(f"--fault {text!r}: must be [cmd:|fb:]KIND=VALUE with KIND one of {', '.join(KINDS)}")
    if kind == "burst":
        length, at, start = value.partition("@")
        if not at:
            raise UsageError(f"--fault {text!r}: burst=LENGTH@START, e.g. burst=50ms@10s")
        burst = (_seconds(start, "start"), _seconds(length, "length"))
        if burst[1] <= 0:
            raise UsageError(f"--fault {text!r}: the burst's length must be > 0")
        return {f"faults.{p}.bursts": [list(burst)] for p in paths}
    try:
        v = float(value)
    except ValueError:
        raise UsageError(f"--fault {text!r}: {kind} needs a number") from None
    if not math.isfinite(v) or v < 0 or (kind == "loss" and v > 1):
        allowed = "0..1" if kind == "loss" else ">= 0 ms"
        raise UsageError(f"--fault {text!r}: {kind} must be {allowed}")
    return {f"faults.{p}.{kind}": v for p in paths}


def merge_faults(specs: list[str]) -> dict:
    """Several --fault specs as one set of overrides (bursts of one path add up)."""
    out: dict = {}
    for s in specs:
        for k, v in parse_fault(s).items():
            if k.endswith(".bursts"):
                out[k] = out.get(k, []) + v
            else:
                out[k] = v
    return out
