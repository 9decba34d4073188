"""The controller's real-time loop: ticks on absolute deadlines of the wall clock.

Every tick: record its lateness (TICK_TIMING every 4 ticks), step the CPG (a command on the last tick
of each command period), take what arrived with recv(0) (never blocks a tick), poll the live
re-configuration; STATUS_CONTROLLER at 10 Hz. After a stall of more than STALL_PERIODS periods the
deadlines already past are skipped, each counted missed with its lateness, instead of a burst of late
ticks and commands, but the CPG is stepped through them without I/O (up to MAX_CATCH_UP_S), so a
loaded host does not slow the gait down. The plant may disappear and come back: the loop keeps
ticking and sending; the report counts the feedback gaps.

`Deadlines` sleeps until `spin_us` before each deadline and busy-waits the rest, which removes
time.sleep's overshoot (docs/controller.md has the measurements behind the default).
"""
from __future__ import annotations

from common.clock import NS_PER_S, Deadlines, now_ns
from controller.runtime.core import ControllerCore, status_every_ticks
from controller.runtime.instrumentation import FeedbackWatch, TickInstruments

SPIN_US_DEFAULT = 200.0
STALL_PERIODS = 10          # later than this: skip the missed deadlines instead of running them late
MAX_CATCH_UP_S = 1.0        # ... but step the network through at most this much of them (no I/O)
MAX_DRAIN = 256             # frames taken per tick at most (the rest wait for the next tick)


def drain(transport, core: ControllerCore) -> None:
    """Everything received so far, up to MAX_DRAIN frames, without waiting."""
    recv, on_raw = transport.recv, core.on_raw
    for _ in range(MAX_DRAIN):
        raw = recv(0)
        if raw is None:
            return
        on_raw(raw)


class RealtimeLoop:
    def __init__(self, core: ControllerCore, transport, timing, *, reconf=None, seconds: float | None = None,
                 spin_us: float = SPIN_US_DEFAULT):
        """timing: the config's controller section (tick and command periods)."""
        self.core, self.transport, self.reconf = core, transport, reconf
        self.timing = timing
        self.seconds = seconds
        self.spin_us = spin_us
        self.instruments = TickInstruments()
        self.watch = FeedbackWatch(timing.command_period_ns)
        self.tick0_ns: int | None = None   # the first deadline (common.clock ns)

    def _catch_up(self, dl: Deadlines, max_ticks: int) -> None:
        """After a stall: the deadlines already past are stepped at once without I/O (up to max_ticks,
        the rest only counted), each with its lateness, so TICK_TIMING still covers every tick."""
        first = dl.deadline_ns
        lost = dl.skip_missed()
        n = min(lost, max_ticks)
        t = now_ns()
        core, record, period = self.core, self.instruments.lateness.record_ns, dl.period_ns
        for j in range(n):
            late = t - (first + j * period)
            core.record_lateness(late)
            record(late)
        core.catch_up(n)
        core.count_missed(lost - n)
        self.instruments.wakeups.add_caught_up(n, lost - n)

    def run(self, stop) -> None:
        core, reconf, ins = self.core, self.reconf, self.instruments
        dl = Deadlines(period_ns=self.timing.tick_period_ns, spin_s=self.spin_us * 1e-6)
        self.tick0_ns = ins.t0_ns = dl.start_ns
        stall_ns = STALL_PERIODS * dl.period_ns
        max_catch_up = int(MAX_CATCH_UP_S * NS_PER_S // dl.period_ns)
        status_every = status_every_ticks(self.timing.tick_hz)
        next_status = status_every
        end_ns = None if self.seconds is None else dl.start_ns + int(self.seconds * NS_PER_S)
        record, wait = ins.lateness.record_ns, ins.wakeups.wait
        slow_ns = dl.period_ns // 2
        while not stop:
            late = wait(dl)
            core.record_lateness(late)
            record(late)
            t1 = now_ns()
            core.tick()
            if late > stall_ns:
                self._catch_up(dl, max_catch_up)
            t2 = now_ns()
            drain(self.transport, core)
            t3 = now_ns()
            if reconf is not None:
                reconf.poll()
            t4 = t5 = now_ns()
            done = False
            if core.counters.ticks >= next_status:
                next_status = core.counters.ticks + status_every
                core.send_status()
                t5 = now_ns()
                self.watch.check(t5, core.last_feedback_ns)
                done = end_ns is not None and t5 >= end_ns
            elif end_ns is not None and core.counters.ticks % 64 == 0:
                done = now_ns() >= end_ns
            if t5 - t1 > slow_ns:
                ins.slow(t1, t2, t3, t4, t5)
            if done:
                break

    def report(self) -> dict:
        return {**self.instruments.report(), "tick0_ns": self.tick0_ns, "missed_stalls": self.core.stalls_report()}
