"""Closed-loop metrics from decoded frames and their arrival times (pure: no sockets, no clock reads).

    LoopMetrics(timing=ControllerConfig(), fall=SupervisorConfig())   fall: common.config.fallen's thresholds
        .feed(frame)            one decoded frame (bus.frames.*) whose rx_ns is its arrival (common.clock ns)
        .rejected(kind)         one frame the decoder refused (counted, by kind)
        .report() -> dict       the figures below, JSON-ready (NaN -> None)
        .tick_series()          (arrival_ns, lateness_us) arrays of every tick, for plots
        .latency_values_us()    {name: array} of the latency samples, for plots

What is measured (docs/supervisor.md):
- tick lateness: every controller tick's wake-up minus deadline, from TICK_TIMING (4 ticks per frame,
  whole us, saturating at 16383 us). A missed tick is one later than one tick period, or a deadline
  that never ran (skipped after a stall: the TICK_TIMING window minus the ticks it holds).
- command inter-arrival jitter: |arrival gap - d * command period| between SERVO_CMD_0 frames whose
  seq differ by d >= 1. A late command (deadline miss) arrives more than one command period after
  it was due (due = previous arrival + d * period).
- one-way latency: sender stamp (24-bit us of common.clock) -> arrival, commands and feedback. The
  stamp and the arrival come from the same CLOCK_MONOTONIC only when sender and supervisor share a host.
- loop latency: the command's stamp -> arrival of the FEEDBACK_0 frame answering its seq (also when
  the feedback reaches the supervisor before the command does: they travel on different links).
- sequence gaps per frame type (each group frame has its own stream): missing frames are counted
  when a seq jumps forward by no more than the elapsed time allows; a jump backwards beyond the
  reorder window, or forwards further than time allows, is a sender restart (counted, not a loss).
- watchdog events (STATUS_PLANT counter, summed over plant restarts) and each trip's delay after
  the last command seen; distance_m and fell from BODY_STATE (summed over plant restarts).
"""
from __future__ import annotations

import math
from array import array
from collections import OrderedDict

import numpy as np

from bus.frames import (
    SEQ_BITS,
    TIMING_LATENESS_MAX_US,
    TIMING_SEQ_BITS,
    TIMING_TICKS,
    BodyStateFrame,
    ControllerStatusFrame,
    FeedbackFrame,
    GaitSetFrame,
    PlantStatusFrame,
    ServoCommandFrame,
    TickTimingFrame,
    WatchdogState,
    latency_ns,
)
from common.clock import NS_PER_S, NS_PER_US
from common.config import ControllerConfig, SupervisorConfig, fallen
from common.lifecycle import json_safe
from common.stats import Recorder, summary_us

REORDER_WINDOW = 64          # a seq this far behind the last one is late/duplicate, further: the sender restarted
OUTAGE_PERIODS = 10          # an arrival gap longer than this many stream periods is reported as an outage
OUTAGE_MIN_S = 0.1
LOOP_MATCH_WINDOW = 1024     # commands remembered for loop-latency matching
EARLY_FEEDBACK_NS = 1_000_000_000   # a feedback that arrives before its command is matched within 1 s


class SeqStream:
    """Sequence accounting of one frame stream (one function code) with a wrapping counter of `bits`.

    `period_ns` is the sender's nominal period: it resolves wrap-around after a silence (a small
    counter like TICK_TIMING's 8 bits wraps in about 1 s) and tells a restart from a loss.
    """

    def __init__(self, bits: int, period_ns: int | None, reorder_window: int = REORDER_WINDOW):
        self.mod = 1 << bits
        self.period_ns = period_ns
        self.window = reorder_window
        self.received = 0
        self.missing = 0         # frames never seen (seq gaps)
        self.gaps = 0            # gap events
        self.late = 0            # behind the last seq by <= window: late or duplicate
        self.restarts = 0
        self.last_seq: int | None = None
        self.first_seq: int | None = None     # frames before it (a sender that started first) are not counted
        self.last_rx_ns = 0
        self.first_rx_ns = 0
        self.outages: list[tuple[int, int]] = []   # (last arrival before, first arrival after), ns

    def add(self, seq: int, rx_ns: int) -> int:
        """One arrival; returns the seq step d (1 = in order, 0 for the first frame or a restart, < 0 late)."""
        self.received += 1
        if self.last_seq is None:
            self.last_seq, self.last_rx_ns, self.first_rx_ns, self.first_seq = seq, rx_ns, rx_ns, seq
            return 0
        dt = rx_ns - self.last_rx_ns
        if self.period_ns and dt > max(OUTAGE_PERIODS * self.period_ns, OUTAGE_MIN_S * NS_PER_S):
            self.outages.append((self.last_rx_ns, rx_ns))
        half = self.mod // 2
        expected = 0
        if self.period_ns and dt > 0:
            expected = int(dt // self.period_ns)
        # the step nearest to the one elapsed time predicts (plain modular difference when no period is known)
        d = expected + ((seq - self.last_seq - expected + half) % self.mod) - half
        if d <= 0:
            if -d <= self.window and expected <= 2:   # soon after the last one: late or a duplicate
                self.late += 1
                return d
            self.restarts += 1
            d = 0
        elif self.period_ns and d - 1 > 1.5 * expected + 4:
            self.restarts += 1      # further ahead than time allows: a new sender (or a new epoch)
            d = 0
        elif d > 1:
            self.gaps += 1
            self.missing += d - 1
        self.last_seq, self.last_rx_ns = seq, rx_ns
        return d

    def as_dict(self) -> dict:
        return {"received": self.received, "missing": self.missing, "gaps": self.gaps, "late": self.late,
                "restarts": self.restarts, "first_seq": self.first_seq, "last_seq": self.last_seq}




class LoopMetrics:
    """Accumulates the supervisor's figures; see the module docstring."""

    def __init__(self, timing: ControllerConfig | None = None, fall: SupervisorConfig | None = None):
        timing = timing or ControllerConfig()     # the tick and command periods the controller runs at
        self.tick_period_ns = timing.tick_period_ns
        self.command_period_ns = timing.command_period_ns
        self.fall = fall or SupervisorConfig()
        self.streams: dict[str, SeqStream] = {}
        self.frames_received = 0
        self.rejected_by_kind: dict[str, int] = {}
        self.first_rx_ns = 0
        self.last_rx_ns = 0
        # timing
        self.tick_lateness = Recorder(1 << 14)
        self._tick_t = array("q")
        self._tick_us = array("q")
        self.late_ticks = 0
        self.saturated_ticks = 0
        self.command_jitter = Recorder()
        self.late_commands = 0
        self.command_latency = Recorder()
        self.feedback_latency = Recorder()
        self.loop_latency = Recorder()
        self._cmd_stamps: OrderedDict[int, int] = OrderedDict()   # seq -> command stamp_us
        self._fb_early: OrderedDict[int, int] = OrderedDict()     # seq -> arrival of feedback before its command
        self._matched: set[int] = set()                           # seqs whose loop latency is recorded
        self._last_cmd_rx_ns = 0
        self._last_fb_rx_ns = 0
        # controller status
        self.controller_status = 0
        self._ctrl_missed_base = 0     # summed over controller restarts
        self._ctrl_missed_last: int | None = None
        self._ctrl_ticks_first: int | None = None
        self._ctrl_ticks_last: int | None = None
        self._ctrl_ticks_base = 0
        self.controller_lateness_max_us = 0
        self._ctrl_ticks_abs_base = 0
        self._ctrl_at_status: tuple[int, int, int] | None = None   # (ticks counted, measured, lost) at a status
        # plant
        self.plant_status = 0
        self._wd_base = 0
        self._wd_last: int | None = None
        self._wd_state: int | None = None
        self._plant_sim_ms: int | None = None
        self.plant_restarts = 0
        self.watchdog_trips: list[dict] = []
        self.watchdog_resumes: list[dict] = []
        self.plant_rejected_max = 0
        # body
        self.body_frames = 0
        self._x_first_mm: int | None = None
        self._x_last_mm: int | None = None
        self._distance_done_mm = 0
        self.min_height_mm: float | None = None
        self.fell = False
        self.fell_at_ns: int | None = None
        self.fell_at_command: int | None = None
        self.pitch_min_deg: float | None = None
        self.pitch_max_deg: float | None = None
        self.gait_set: list[dict] = []

    # -- input ------------------------------------------------------------------------------------
    def _stream(self, name: str, bits: int, period_ns: int | None) -> SeqStream:
        s = self.streams.get(name)
        if s is None:
            s = self.streams[name] = SeqStream(bits, period_ns)
        return s

    def rejected(self, kind: str) -> None:
        """A frame the decoder refused (it still arrived)."""
        self.frames_received += 1
        self.rejected_by_kind[kind] = self.rejected_by_kind.get(kind, 0) + 1

    def feed(self, f) -> None:
        """One decoded frame; f.rx_ns is its arrival on common.clock."""
        rx = f.rx_ns
        self.frames_received += 1
        if not self.first_rx_ns:
            self.first_rx_ns = rx
        self.last_rx_ns = max(self.last_rx_ns, rx)
        if isinstance(f, TickTimingFrame):
            self._on_timing(f, rx)
        elif isinstance(f, ServoCommandFrame):
            self._on_command(f, rx)
        elif isinstance(f, FeedbackFrame):
            self._on_feedback(f, rx)
        elif isinstance(f, BodyStateFrame):
            self._on_body(f, rx)
        elif isinstance(f, PlantStatusFrame):
            self._on_plant_status(f, rx)
        elif isinstance(f, ControllerStatusFrame):
            self._on_controller_status(f)
        elif isinstance(f, GaitSetFrame):
            self.gait_set.append({"t_ns": rx, "request_id": f.request_id, "state": int(f.state),
                                  "freq_hz": f.freq_hz, "phase_deg": f.phase_deg})

    def _on_timing(self, f: TickTimingFrame, rx: int) -> None:
        s = self._stream("TICK_TIMING", TIMING_SEQ_BITS, TIMING_TICKS * self.tick_period_ns)
        s.add(f.seq, rx)
        period_us = self.tick_period_ns / NS_PER_US
        for i, us in enumerate(f.lateness_us):
            self.tick_lateness.record_ns(int(us) * NS_PER_US)
            self._tick_t.append(rx - (TIMING_TICKS - 1 - i) * self.tick_period_ns)
            self._tick_us.append(int(us))
            if us > period_us:
                self.late_ticks += 1
            if us >= TIMING_LATENESS_MAX_US:
                self.saturated_ticks += 1

    def _on_command(self, f: ServoCommandFrame, rx: int) -> None:
        s = self._stream(f"SERVO_CMD_{f.group}", SEQ_BITS, self.command_period_ns)
        prev_rx = s.last_rx_ns
        d = s.add(f.seq, rx)
        self.command_latency.record_ns(latency_ns(f.stamp_us, rx))
        if f.group != 0:
            return
        self._last_cmd_rx_ns = rx
        if d >= 1:
            gap = rx - prev_rx - d * self.command_period_ns
            self.command_jitter.record_ns(abs(gap))
            if gap > self.command_period_ns:
                self.late_commands += 1
        early = self._fb_early.pop(f.seq, None)
        if early is not None and rx - early <= EARLY_FEEDBACK_NS:
            # its feedback came first (the plant's link to us was faster than the controller's)
            self.loop_latency.record_ns(latency_ns(f.stamp_us, early))
            self._matched.add(f.seq)
        elif f.seq not in self._cmd_stamps:
            self._matched.discard(f.seq)
            self._cmd_stamps[f.seq] = f.stamp_us
            if len(self._cmd_stamps) > LOOP_MATCH_WINDOW:
                self._cmd_stamps.popitem(last=False)

    def _on_feedback(self, f: FeedbackFrame, rx: int) -> None:
        s = self._stream(f"FEEDBACK_{f.group}", SEQ_BITS, self.command_period_ns)
        s.add(f.seq, rx)
        self.feedback_latency.record_ns(latency_ns(f.stamp_us, rx))
        if f.group != 0:
            return
        self._last_fb_rx_ns = rx
        if self.watchdog_trips and self.watchdog_trips[-1].get("first_feedback_ns") is None:
            self.watchdog_trips[-1]["first_feedback_ns"] = rx
        stamp = self._cmd_stamps.pop(f.seq, None)
        if stamp is not None:
            self.loop_latency.record_ns(latency_ns(stamp, rx))
            self._matched.add(f.seq)
        elif f.seq not in self._matched:   # not a repeated answer: maybe its command is still on its way
            self._fb_early[f.seq] = rx
            if len(self._fb_early) > LOOP_MATCH_WINDOW:
                self._fb_early.popitem(last=False)

    def _on_body(self, f: BodyStateFrame, rx: int) -> None:
        body = self._stream("BODY_STATE", SEQ_BITS, self.command_period_ns)
        body.add(f.seq, rx)
        self.body_frames += 1
        if self._x_first_mm is None:
            self._x_first_mm = f.x_mm
        self._x_last_mm = f.x_mm
        h = float(f.height_mm)
        self.min_height_mm = h if self.min_height_mm is None else min(self.min_height_mm, h)
        p = float(f.pitch_deg)
        self.pitch_min_deg = p if self.pitch_min_deg is None else min(self.pitch_min_deg, p)
        self.pitch_max_deg = p if self.pitch_max_deg is None else max(self.pitch_max_deg, p)
        if not self.fell and fallen(h / 1000.0, math.radians(p), self.fall):
            self.fell = True
            self.fell_at_ns = rx
            self.fell_at_command = body.received + body.missing   # command periods of plant time (lock step)

    def _new_plant_epoch(self) -> None:
        """The plant restarted (its sim time went back): close the distance of the previous run."""
        self.plant_restarts += 1
        if self._x_first_mm is not None and self._x_last_mm is not None:
            self._distance_done_mm += self._x_last_mm - self._x_first_mm
        self._x_first_mm = self._x_last_mm = None
        self._wd_base += self._wd_last or 0
        self._wd_last = None

    def _on_plant_status(self, f: PlantStatusFrame, rx: int) -> None:
        self.plant_status += 1
        if self._plant_sim_ms is not None and f.sim_time_ms < self._plant_sim_ms:
            self._new_plant_epoch()
        self._plant_sim_ms = f.sim_time_ms
        if self._wd_last is not None and f.watchdog_events < self._wd_last:
            self._wd_base += self._wd_last    # counter went back without a sim-time reset: a restart too
        self._wd_last = f.watchdog_events
        self.plant_rejected_max = max(self.plant_rejected_max, f.rejected)
        state = int(f.watchdog)
        if state != self._wd_state:
            if state == WatchdogState.TRIPPED:
                self.watchdog_trips.append({
                    "t_ns": rx, "sim_time_ms": f.sim_time_ms,
                    "after_last_command_ms": (rx - self._last_cmd_rx_ns) / 1e6 if self._last_cmd_rx_ns else None,
                    "after_last_feedback_ms": (rx - self._last_fb_rx_ns) / 1e6 if self._last_fb_rx_ns else None,
                    "first_feedback_ns": None})
            elif state == WatchdogState.OK and self._wd_state == WatchdogState.TRIPPED:
                self.watchdog_resumes.append({"t_ns": rx, "sim_time_ms": f.sim_time_ms})
            self._wd_state = state

    def _on_controller_status(self, f: ControllerStatusFrame) -> None:
        self.controller_status += 1
        if self._ctrl_ticks_last is not None and f.ticks < self._ctrl_ticks_last:   # controller restarted
            self._ctrl_ticks_abs_base += self._ctrl_ticks_last
            self._ctrl_ticks_base += self._ctrl_ticks_last - (self._ctrl_ticks_first or 0)
            self._ctrl_ticks_first = 0
            self._ctrl_missed_base += self._ctrl_missed_last or 0
            self._ctrl_missed_last = None
        if self._ctrl_ticks_first is None:
            self._ctrl_ticks_first = f.ticks
        self._ctrl_ticks_last = f.ticks
        self._ctrl_missed_last = f.missed_ticks
        self.controller_lateness_max_us = max(self.controller_lateness_max_us, f.lateness_max_us)
        tt = self.streams.get("TICK_TIMING")
        if tt is not None:
            self._ctrl_at_status = (self._ctrl_ticks_abs_base + f.ticks, self.tick_lateness.count, tt.missing)

    # -- output -----------------------------------------------------------------------------------
    @property
    def watchdog_events(self) -> int:
        return self._wd_base + (self._wd_last or 0)

    @property
    def distance_m(self) -> float | None:
        if self._x_first_mm is None and not self.plant_restarts:
            return None
        cur = 0 if self._x_first_mm is None else self._x_last_mm - self._x_first_mm
        return (self._distance_done_mm + cur) / 1000.0

    def duration_s(self) -> float:
        """The loop's running time: first to last command seen (all frames when there was no command)."""
        c = self.streams.get("SERVO_CMD_0")
        if c is not None and c.received > 1:
            return (c.last_rx_ns - c.first_rx_ns) / NS_PER_S
        return (self.last_rx_ns - self.first_rx_ns) / NS_PER_S if self.first_rx_ns else 0.0

    def skipped_ticks(self) -> int:
        """Deadlines that never woke the controller (it skips them after a stall), at least: the larger of
        (a) the ticks the TICK_TIMING arrival window holds at the tick rate minus those measured or lost in
        transit (blind to a stall before the first frame; a few ticks of arrival jitter), and (b) the
        controller's tick counter at its last status minus the ticks measured by then (status and
        TICK_TIMING share one topic, so they arrive in order; blind to what the controller did not count)."""
        tt = self.streams.get("TICK_TIMING")
        if tt is None or tt.received < 2:
            return 0
        span = round((tt.last_rx_ns - tt.first_rx_ns) / self.tick_period_ns) + TIMING_TICKS
        window = span - self.tick_lateness.count - tt.missing * TIMING_TICKS
        counted = 0
        if self._ctrl_at_status is not None:
            ticks_total, seen, missing = self._ctrl_at_status
            counted = ticks_total - seen - missing * TIMING_TICKS - (TIMING_TICKS - 1)   # a partial batch unsent
        return max(0, window, counted)

    def frames_lost(self) -> int:
        return sum(s.missing for s in self.streams.values())

    def tick_series(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self._tick_t, dtype=np.int64), np.array(self._tick_us, dtype=np.int64)

    def latency_values_us(self) -> dict[str, np.ndarray]:
        return {"command": self.command_latency.values_ns() / 1e3, "feedback": self.feedback_latency.values_ns() / 1e3,
                "loop": self.loop_latency.values_ns() / 1e3}

    def report(self) -> dict:
        ticks = self.tick_lateness.count
        ctrl_missed = None if self._ctrl_missed_last is None and not self._ctrl_missed_base else \
            self._ctrl_missed_base + (self._ctrl_missed_last or 0)
        ctrl_ticks = None if self._ctrl_ticks_last is None else \
            self._ctrl_ticks_base + self._ctrl_ticks_last - (self._ctrl_ticks_first or 0)
        skipped = self.skipped_ticks()
        missed = self.late_ticks + skipped
        both = Recorder()
        both.record_many_ns(self.command_latency.values_ns())
        both.record_many_ns(self.feedback_latency.values_ns())
        lost = self.frames_lost()
        tt = self.streams.get("TICK_TIMING")
        outages = [{"stream": name, "from_ns": a, "to_ns": b, "gap_ms": (b - a) / 1e6}
                   for name, s in self.streams.items() for a, b in s.outages]
        out = {
            "duration_s": self.duration_s(),
            "observed_s": (self.last_rx_ns - self.first_rx_ns) / NS_PER_S if self.first_rx_ns else 0.0,
            "distance_m": self.distance_m,
            "fell": self.fell,
            "fell_at_ns": self.fell_at_ns,
            "fell_at_command": self.fell_at_command,
            "min_height_m": None if self.min_height_mm is None else self.min_height_mm / 1000.0,
            "pitch_deg": {"min": self.pitch_min_deg, "max": self.pitch_max_deg},
            "ticks": ticks,
            "ticks_unmeasured": (tt.missing * TIMING_TICKS) if tt else 0,
            "missed_ticks": missed,
            "missed_ticks_timing": self.late_ticks,
            "skipped_ticks": skipped,
            "missed_ticks_controller": ctrl_missed,
            "missed_ticks_controller_saturated": ctrl_missed is not None and (self._ctrl_missed_last or 0) >= 4095,
            "ticks_controller": ctrl_ticks,
            "saturated_ticks": self.saturated_ticks,
            "tick_lateness_us": summary_us(self.tick_lateness),
            "controller_lateness_max_us": self.controller_lateness_max_us if self.controller_status else None,
            "command_jitter_us": summary_us(self.command_jitter),
            "late_commands": self.late_commands,
            "deadline_misses": {"ticks": missed, "commands": self.late_commands, "total": missed + self.late_commands},
            "latency_us": summary_us(both),
            "command_latency_us": summary_us(self.command_latency),
            "feedback_latency_us": summary_us(self.feedback_latency),
            "loop_latency_us": summary_us(self.loop_latency),
            "latency_clock": "sender stamps and arrivals on common.clock (CLOCK_MONOTONIC): "
                             "one-way and loop latency are valid only when every role runs on this host",
            "frames_received": self.frames_received,
            "frames_lost": lost,
            "frames_sent": self.frames_received + lost,
            "frames_rejected": sum(self.rejected_by_kind.values()),
            "rejected_by_kind": dict(self.rejected_by_kind),
            "streams": {k: s.as_dict() for k, s in sorted(self.streams.items())},
            "outages": outages,
            "watchdog_events": self.watchdog_events,
            "watchdog_trips": self.watchdog_trips,
            "watchdog_resumes": self.watchdog_resumes,
            "plant_restarts": self.plant_restarts,
            "plant_rejected": self.plant_rejected_max,
            "status_frames": {"controller": self.controller_status, "plant": self.plant_status},
            "gait_set": self.gait_set,
            "first_rx_ns": self.first_rx_ns,
            "last_rx_ns": self.last_rx_ns,
        }
        return json_safe(out)
