"""What the real-time tick loop measures about itself, so that a missed tick can be told from a late
wake-up: per-tick lateness, wake-ups as cyclictest counts them, ticks whose own work was slow, garbage
collector passes, feedback outages, and whether SCHED_FIFO was granted.

    TickInstruments()            .lateness (per tick), .wakeups (WakeupStats), .slow(...), .gc_start()/.gc_stop()
                                 .report(loop_start_ns) -> the report keys below
    WakeupStats()                cyclictest's measure: one lateness per wake-up, caught-up ticks apart
    FeedbackWatch(period_ns)     the feedback stopped for LOOP_LOST_PERIODS command periods (lost) / came back
    try_sched_fifo(priority)     ask for SCHED_FIFO; says whether it was granted

WakeupStats: cyclictest sleeps to its next deadline, reads the clock (a sample), then skips every
deadline already past at that reading. Here a tick is a wake-up if its deadline was not yet past at
the previous wake-up (whether its wait slept or began late because the work overran); a tick whose
deadline was already past then is `ticks_caught_up` (run without sleeping after a stall, or stepped by
catch-up), a period cyclictest skips. One 50 ms stall is then one late wake-up, as in cyclictest,
where the per-tick figures (record_lateness, TICK_TIMING) show about 50 late ticks.
"""
from __future__ import annotations

import gc
import os

from common.clock import NS_PER_S, now_ns
from common.stats import Recorder, summary_us

LATE_WAKEUP_US = 1000       # a wake-up later than this counts late (whole us, as cyclictest's histogram bins)
LOOP_LOST_PERIODS = 10      # no feedback for this many command periods: the loop counts as lost
MAX_SLOW = 500              # slow ticks and slow gc passes kept in the report
GC_SLOW_NS = 200_000        # a collection longer than this is kept with its time
FIFO_PRIORITY = 50


def try_sched_fifo(priority: int = FIFO_PRIORITY) -> dict:
    """Ask for SCHED_FIFO; {'requested': True, 'taken': bool, 'priority'|'error': ...}."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as e:
        return {"requested": True, "taken": False, "error": getattr(e, "strerror", None) or str(e)}
    taken = os.sched_getscheduler(0) == os.SCHED_FIFO
    return {"requested": True, "taken": taken, "priority": priority}


class WakeupStats:
    """Wake-up lateness (exact percentiles), late wake-ups and ticks caught up without sleeping; see the module docstring."""

    def __init__(self, late_us: int = LATE_WAKEUP_US):
        self.lateness = Recorder(capacity=1 << 16)
        self.late_us = int(late_us)
        self.late = 0               # wake-ups later than late_us (lateness in whole us > late_us)
        self.caught_up = 0          # ticks whose deadline was past at the previous wake-up
        self.dropped = 0            # deadlines past after a stall and never stepped (beyond the catch-up limit)
        self.last_wake_ns: int | None = None

    def record(self, deadline_ns: int, lateness_ns: int) -> bool:
        """One tick, due at deadline_ns, begun lateness_ns after it; True if it counts as a wake-up."""
        if self.last_wake_ns is not None and deadline_ns < self.last_wake_ns:
            self.caught_up += 1
            return False
        self.last_wake_ns = deadline_ns + lateness_ns
        self.lateness.record_ns(lateness_ns)
        if lateness_ns // 1000 > self.late_us:
            self.late += 1
        return True

    def wait(self, deadlines) -> int:
        """deadlines.wait() (common.clock.Deadlines: it does the sleeping), classified; returns its lateness in ns."""
        deadline = deadlines.deadline_ns
        late = deadlines.wait()
        self.record(deadline, late)
        return late

    def add_caught_up(self, stepped: int, dropped: int = 0) -> None:
        """Deadlines past after a stall: `stepped` run at once without sleeping, `dropped` never run."""
        self.caught_up += stepped
        self.dropped += dropped

    def report(self) -> dict:
        return {"wakeup_lateness_us": summary_us(self.lateness), "wakeups_late_1ms": self.late,
                "ticks_caught_up": self.caught_up, "deadlines_dropped": self.dropped}


class FeedbackWatch:
    """Counts the times the feedback stopped for LOOP_LOST_PERIODS command periods, and came back."""

    def __init__(self, command_period_ns: int):
        self.limit_ns = LOOP_LOST_PERIODS * command_period_ns
        self.lost = 0
        self.resumed = 0
        self._lost = False
        self._lost_at_ns = 0

    def check(self, t_ns: int, last_feedback_ns: int) -> None:
        if self._lost:
            if last_feedback_ns > self._lost_at_ns:
                self._lost = False
                self.resumed += 1
        elif last_feedback_ns and t_ns - last_feedback_ns > self.limit_ns:
            self._lost = True
            self._lost_at_ns = t_ns
            self.lost += 1


class TickInstruments:
    """The real-time loop's own measurements; report() gives the controller report's timing keys."""

    def __init__(self) -> None:
        self.lateness = Recorder(capacity=1 << 16)   # every tick, catch-up ticks included (as TICK_TIMING)
        self.wakeups = WakeupStats()
        self.slow_work: list[list] = []   # ticks whose own work took > half a period: [t s, tick, drain, poll, status us]
        self.gc_slow: list[list] = []     # collections > GC_SLOW_NS: [t s, generation, us]
        self.t0_ns = 0                    # the loop's first deadline, to which the times above refer
        self._gc0: list[int] | None = None
        self._gc_t = 0

    def slow(self, t1_ns: int, t2_ns: int, t3_ns: int, t4_ns: int, t5_ns: int) -> None:
        if len(self.slow_work) < MAX_SLOW:
            self.slow_work.append([round((t1_ns - self.t0_ns) / NS_PER_S, 4), (t2_ns - t1_ns) // 1000,
                                   (t3_ns - t2_ns) // 1000, (t4_ns - t3_ns) // 1000, (t5_ns - t4_ns) // 1000])

    def gc_start(self) -> None:
        """Collect now, freeze what start-up left (out of later passes), then time every pass."""
        gc.collect()
        gc.freeze()
        self._gc0 = [g["collections"] for g in gc.get_stats()]
        gc.callbacks.append(self._gc_timer)

    def gc_stop(self) -> None:
        if self._gc_timer in gc.callbacks:
            gc.callbacks.remove(self._gc_timer)

    def _gc_timer(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._gc_t = now_ns()
        elif len(self.gc_slow) < MAX_SLOW and (d := now_ns() - self._gc_t) > GC_SLOW_NS:
            self.gc_slow.append([round((self._gc_t - self.t0_ns) / NS_PER_S, 4), info.get("generation"), d // 1000])

    def gc_report(self) -> dict:
        base = self._gc0 or [0] * len(gc.get_stats())
        return {"collections": [g["collections"] - g0 for g, g0 in zip(gc.get_stats(), base)], "slow": self.gc_slow}

    def report(self) -> dict:
        return {"tick_lateness_us": summary_us(self.lateness), **self.wakeups.report(), "slow_work": self.slow_work}
