"""Typed RedBot frames, the signal layout constants, modular arithmetic and group assemblers.

One frozen dataclass per CAN frame type; `bus.codec` turns them into bytes and back. Fields are
in the wire's units and named by them (`pulse_us`, `angle_deg`, `x_mm`, `stamp_us`); the
conveniences that face the rest of the program (`Feedback.angles_rad`, `feedback_frames`) take
or give SI. Every float field lies on its signal's grid after a decode (e.g. angle_deg = raw*0.1),
so decode(encode(f)) == f for every decoded frame; encode rounds any other value to the grid.

`rx_ns` on a frame is the receiver's arrival time (copied from `RawFrame.timestamp_ns` by the
decoder); it is not on the wire and is ignored by ==.

API: the frame classes below; `command_frames(robot_id, pulses_us, enabled, seq, stamp_us=None)`
and `feedback_frames(robot_id, angles_rad, contact_left, contact_right, seq, stamp_us=None)` split
a vector into group frames; `CommandAssembler(n_servos)` / `FeedbackAssembler(n_servos)` `.add(frame)`
join them into `Command` / `Feedback` (or None), with `.counters` and `.flush()`; `seq_diff`,
`seq_gap`, `seq_next`, `seq_wrap`, `unwrap`, `stamp_us_from_ns`, `stamp_us_now`, `latency_ns`;
`TickTimingBatcher(robot_id).add(lateness_ns) -> TickTimingFrame | None` and `lateness_us_wire`
for the controller's TICK_TIMING frames (4 ticks x 14-bit saturating us + 8-bit batch seq).

Wrap-around: `seq` is 14 bits (wraps every 16384 frames: 16.4 s at 1 kHz), `stamp_us` is the
sender's common.clock time in microseconds modulo 2**24 (wraps every 16.78 s). `seq_diff` and
`latency_ns` interpret differences modulo the wrap as signed, so they are right while the true
difference is below half the wrap (8192 frames, 8.39 s). Nothing here reads a clock except
`stamp_us_now`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Sequence, Union

from common.clock import NS_PER_US, now_ns

from .ids import Function

SEQ_BITS = 14
SEQ_MOD = 1 << SEQ_BITS
STAMP_BITS = 24
STAMP_MOD = 1 << STAMP_BITS
STAMP_WRAP_NS = STAMP_MOD * NS_PER_US

SERVOS_PER_GROUP = 2
MAX_SERVOS = 6
N_GROUPS = MAX_SERVOS // SERVOS_PER_GROUP

TIMING_TICKS = 4                          # tick latenesses per TICK_TIMING frame
TIMING_LATENESS_BITS = 14
TIMING_LATENESS_MAX_US = (1 << TIMING_LATENESS_BITS) - 1
TIMING_SEQ_BITS = 8
TIMING_SEQ_MOD = 1 << TIMING_SEQ_BITS

COMMAND_FUNCTIONS = (Function.SERVO_CMD_0, Function.SERVO_CMD_1, Function.SERVO_CMD_2)
FEEDBACK_FUNCTIONS = (Function.FEEDBACK_0, Function.FEEDBACK_1, Function.FEEDBACK_2)


class ProcessState(IntEnum):
    """State of a process in its status frame (4 bits)."""

    INIT = 0       # starting, not yet in the loop
    RUNNING = 1
    SAFE = 2       # running but in the safe state (servos limp or held)
    ESTOP = 3      # emergency stop latched
    STOPPING = 4
    FAULT = 5


class WatchdogState(IntEnum):
    """The plant's command watchdog (2 bits)."""

    IDLE = 0       # no command received yet: servos limp
    OK = 1         # commands arrive in time
    TRIPPED = 2    # no command for watchdog_periods: safe state applied


class GaitSetState(IntEnum):
    """What a GAIT_SET frame is (4 bits): the request, or the controller's answer to it (same request_id)."""

    REQUEST = 0    # sent by `redbot-hil set` (or any tool)
    ACCEPTED = 1   # controller: re-evolution started
    REJECTED = 2   # controller: target outside its range, or the frame was malformed; counted
    SWAPPED = 3    # controller: the new network now drives the servos
    FAILED = 4     # controller: the evolution found no network for the target


class EStopReason(IntEnum):
    """Why an ESTOP was sent (7 bits). Unknown codes are still accepted: an ESTOP is never dropped."""

    UNSPECIFIED = 0
    OPERATOR = 1
    WATCHDOG = 2
    DEADLINE = 3
    LIMIT = 4
    FAULT = 5
    FALL = 6


# ---------------------------------------------------------------------------------------------
# frames (one per CAN frame type)


@dataclass(frozen=True, slots=True)
class EStopFrame:
    """ESTOP (function 0x00, highest priority): engage=True limps all servos and latches; False releases."""

    robot_id: int
    engage: bool
    reason: int = EStopReason.UNSPECIFIED  # EStopReason when known, else the raw 0..127 code
    source: int = 0                         # function code of the sender's status frame; 0 = operator
    seq: int = 0
    stamp_us: int = 0
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class ServoCommandFrame:
    """SERVO_CMD_<group>: pulse widths and enable bits of servos 2*group and 2*group+1."""

    robot_id: int
    group: int                      # 0..2
    pulse_us: tuple[int, int]       # 0..4095, 1 us
    enabled: tuple[bool, bool]      # False = limp (pulse ignored)
    seq: int
    stamp_us: int
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class FeedbackFrame:
    """FEEDBACK_<group>: measured angles of joints 2*group, 2*group+1 and the foot contacts."""

    robot_id: int
    group: int
    angle_deg: tuple[float, float]  # -180.0..180.0, 0.1 deg
    contact_left: bool
    contact_right: bool
    seq: int                        # seq of the command this answers
    stamp_us: int                   # plant's common.clock time
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class BodyStateFrame:
    """BODY_STATE: torso height and pitch, forward position, foot contacts (same plant step as feedback seq)."""

    robot_id: int
    height_mm: int                  # 0..4095, 1 mm
    pitch_deg: float                # -180.0..180.0, 0.01 deg
    x_mm: int                       # -524288..524287, 1 mm
    contact_left: bool
    contact_right: bool
    seq: int
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class ControllerStatusFrame:
    robot_id: int
    state: int                      # ProcessState
    missed_ticks: int               # cumulative, saturates at 4095
    lateness_max_us: int            # max tick lateness since the previous status, saturates at 65535
    ticks: int                      # tick counter modulo 2**32
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class PlantStatusFrame:
    robot_id: int
    state: int                      # ProcessState
    watchdog: int                   # WatchdogState
    watchdog_events: int            # times the watchdog tripped, saturates at 4095
    rejected: int                   # frames the plant's decoder rejected, saturates at 4095
    sim_time_ms: int                # simulated time modulo 2**32 ms
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class SupervisorStatusFrame:
    robot_id: int
    state: int                      # ProcessState
    rejected: int                   # frames rejected by its decoder, saturates at 4095
    dropped: int                    # frames lost (sequence gaps) seen, saturates at 65535
    frames: int                     # frames received, modulo 2**32
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class BridgeStatusFrame:
    robot_id: int
    state: int                      # ProcessState
    rejected: int                   # frames it could not forward (bad or unknown), saturates at 4095
    dropped: int                    # frames dropped (queue full, loop suppressed), saturates at 65535
    frames: int                     # frames forwarded, modulo 2**32
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class TickTimingFrame:
    """TICK_TIMING: lateness of the TIMING_TICKS consecutive controller ticks TIMING_TICKS*batch ...

    Every tick's lateness reaches the supervisor (at 1 kHz: 250 frames/s, 8 bytes each), not only
    the per-status maximum. `seq` is the batch counter modulo 2**8: a gap in it is a lost frame, and
    the first tick of the frame is TIMING_TICKS * unwrap(last, seq, TIMING_SEQ_BITS).
    """

    robot_id: int
    lateness_us: tuple[int, int, int, int]   # 0..16383 us each; 16383 = saturated (at least 16.383 ms)
    seq: int                                 # batch counter modulo 256
    rx_ns: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class GaitSetFrame:
    """GAIT_SET: request a new gait (stepping frequency, knee-after-hip phase), or the controller's answer.

    The wire carries 0..65.535 Hz and 0..360 deg; whether the network can reach the target is the
    controller's call (it answers REJECTED and counts requests outside its range). The controller
    answers on the same topic with the request's id, target and a GaitSetState.
    """

    robot_id: int
    freq_hz: float                  # 0..65.535, 0.001 Hz
    phase_deg: float                # 0..360, 0.1 deg
    request_id: int                 # 0..255, chosen by the requester; answers carry it
    stamp_us: int                   # sender's common.clock time
    state: int = GaitSetState.REQUEST  # GaitSetState
    rx_ns: int = field(default=0, compare=False)


Frame = Union[EStopFrame, ServoCommandFrame, FeedbackFrame, BodyStateFrame, ControllerStatusFrame,
              PlantStatusFrame, SupervisorStatusFrame, BridgeStatusFrame, TickTimingFrame, GaitSetFrame]


# ---------------------------------------------------------------------------------------------
# modular arithmetic


def seq_wrap(n: int) -> int:
    """A running counter reduced to the 14-bit wire sequence number."""
    return n % SEQ_MOD


def seq_next(seq: int) -> int:
    return (seq + 1) % SEQ_MOD


def seq_diff(a: int, b: int) -> int:
    """a - b modulo 2**14 as a signed number in -8192..8191 (> 0: a is newer)."""
    return ((a - b + SEQ_MOD // 2) % SEQ_MOD) - SEQ_MOD // 2


def seq_gap(prev: int, cur: int) -> int:
    """Frames missing between consecutive arrivals prev, cur (0 in order; < 0 for a late or duplicate one)."""
    return seq_diff(cur, prev) - 1


def unwrap(last_full: int, raw: int, bits: int) -> int:
    """The full counter value nearest to last_full whose low `bits` bits equal raw (for seq, ticks, stamps)."""
    mod = 1 << bits
    return last_full + ((raw - last_full + mod // 2) % mod) - mod // 2


def stamp_us_from_ns(t_ns: int) -> int:
    """common.clock nanoseconds -> the 24-bit microsecond sender stamp."""
    return (t_ns // NS_PER_US) % STAMP_MOD


def stamp_us_now() -> int:
    return stamp_us_from_ns(now_ns())


def latency_ns(stamp_us: int, rx_ns: int) -> int:
    """One-way latency from a sender stamp and an arrival time on the same host's common.clock.

    (rx_ns - stamp_us * 1000) modulo the 16.78 s wrap, as a signed number: right while the true
    latency is below half the wrap (8.39 s). The sender truncates to whole microseconds, so the
    figure exceeds the true latency by 0..1 us.
    """
    d = (rx_ns - stamp_us * NS_PER_US) % STAMP_WRAP_NS
    return d - STAMP_WRAP_NS if d >= STAMP_WRAP_NS // 2 else d


def lateness_us_wire(lateness_ns: int) -> int:
    """A tick lateness in ns -> the TICK_TIMING value: whole us, early counts as 0, saturating at 16383."""
    us = lateness_ns // NS_PER_US
    return 0 if us < 0 else TIMING_LATENESS_MAX_US if us > TIMING_LATENESS_MAX_US else int(us)


class TickTimingBatcher:
    """Collects tick latenesses into TickTimingFrames: `.add(lateness_ns)` returns a frame every TIMING_TICKS ticks.

    Ticks are numbered from 0 by the caller's order of add(); a partial batch is never sent
    (a stopping controller loses at most TIMING_TICKS - 1 ticks' figures, its status has the max).
    """

    __slots__ = ("robot_id", "batch", "_buf")

    def __init__(self, robot_id: int):
        self.robot_id = robot_id
        self.batch = 0          # frames produced so far (not wrapped)
        self._buf: list[int] = []

    def add(self, lateness_ns: int) -> "TickTimingFrame | None":
        buf = self._buf
        buf.append(lateness_us_wire(lateness_ns))
        if len(buf) < TIMING_TICKS:
            return None
        frame = TickTimingFrame(self.robot_id, tuple(buf), self.batch % TIMING_SEQ_MOD)  # type: ignore[arg-type]
        self.batch += 1
        self._buf = []
        return frame


# ---------------------------------------------------------------------------------------------
# whole vectors <-> group frames


def n_groups(n_servos: int) -> int:
    if not 1 <= n_servos <= MAX_SERVOS:
        raise ValueError(f"n_servos {n_servos} must be in 1..{MAX_SERVOS}")
    return (n_servos + SERVOS_PER_GROUP - 1) // SERVOS_PER_GROUP


def _pad(values: Sequence, n: int, fill) -> list:
    out = list(values)
    return out + [fill] * (n * SERVOS_PER_GROUP - len(out))


def command_frames(robot_id: int, pulses_us: Sequence[float], enabled: Sequence[bool] | bool,
                   seq: int, stamp_us: int | None = None) -> list[ServoCommandFrame]:
    """The group frames of one command vector (servo order = config order).

    pulses are rounded to whole microseconds; seq and stamp_us are reduced to their wire width
    (pass a running counter and common.clock microseconds; stamp_us=None reads the clock). An odd
    servo count leaves the last slot disabled with pulse 0. Non-finite pulses, a servo count
    outside 1..6 or a wrong number of enable flags raise ValueError.
    """
    n = len(pulses_us)
    n_groups(n)
    try:
        pul = [int(round(p)) for p in pulses_us]
    except (ValueError, OverflowError):
        bad = next(i for i, p in enumerate(pulses_us) if not math.isfinite(p))
        raise ValueError(f"pulse{bad}_us = {pulses_us[bad]!r} is not finite") from None
    en = [enabled] * n if enabled is True or enabled is False else [bool(e) for e in enabled]
    if len(en) != n:
        raise ValueError(f"{len(en)} enable flags for {n} pulses")
    if n & 1:
        pul.append(0)
        en.append(False)
    seq %= SEQ_MOD
    stamp = stamp_us_now() if stamp_us is None else stamp_us % STAMP_MOD
    return [ServoCommandFrame(robot_id, k >> 1, (pul[k], pul[k + 1]), (en[k], en[k + 1]), seq, stamp)
            for k in range(0, n + (n & 1), 2)]


def feedback_frames(robot_id: int, angles_rad: Sequence[float], contact_left: bool, contact_right: bool,
                    seq: int, stamp_us: int | None = None) -> list[FeedbackFrame]:
    """The group frames of one feedback vector; angles in radians, rounded to the 0.1 deg grid."""
    n = len(angles_rad)
    g = n_groups(n)
    deg = []
    for i, a in enumerate(angles_rad):
        if not math.isfinite(a):
            raise ValueError(f"angles_rad[{i}] = {a!r} is not finite")
        deg.append(round(math.degrees(a) / 0.1) * 0.1)
    deg = _pad(deg, g, 0.0)
    seq = seq % SEQ_MOD
    stamp = stamp_us_now() if stamp_us is None else stamp_us % STAMP_MOD
    return [FeedbackFrame(robot_id, k, (deg[2 * k], deg[2 * k + 1]), bool(contact_left), bool(contact_right), seq, stamp)
            for k in range(g)]


@dataclass(frozen=True, slots=True)
class Command:
    """A complete command vector assembled from the group frames of one seq."""

    robot_id: int
    seq: int
    stamp_us: int
    pulse_us: tuple[int, ...]
    enabled: tuple[bool, ...]
    rx_ns: int = 0       # arrival of the last group frame


@dataclass(frozen=True, slots=True)
class Feedback:
    """A complete feedback vector assembled from the group frames of one seq."""

    robot_id: int
    seq: int
    stamp_us: int
    angle_deg: tuple[float, ...]
    contact_left: bool
    contact_right: bool
    rx_ns: int = 0

    @property
    def angles_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(a) for a in self.angle_deg)


class _GroupAssembler:
    """Collects the group frames of one seq into a vector; counts what it cannot use.

    A vector is emitted as soon as all its groups are in (any order). Pending vectors older than
    an emitted one, or pushed out beyond `max_pending`, are dropped and counted `incomplete`
    (once per seq). A frame whose seq is not newer than the last emitted or dropped one, by at
    most `reorder_window`, is `stale` (late, or a duplicate of a done vector) and dropped; one
    further behind means the sender restarted (or a long silence wrapped seq): the assembler
    starts over (`resync`) instead of calling the next 8192 frames stale. A group a vector
    already has is a `duplicate` (the newer frame wins); a group beyond n_servos is `extra`.
    `taken` says whether the last frame added joined a vector (it was neither stale, extra nor given up).
    A frame of the vector just emitted is a `repeat`, not stale: a sender that sends each vector more than
    once on a lossy bus (controller.command_repeat), or a bridge that loops frames back.
    """

    def __init__(self, n_servos: int, max_pending: int = 4, reorder_window: int = 64):
        self.n_servos = n_servos
        self.n_groups = n_groups(n_servos)
        self.max_pending = max(1, max_pending)
        self.reorder_window = reorder_window
        self._pending: dict[int, dict[int, object]] = {}
        self._floor_seq: int | None = None
        self._done_seq: int | None = None      # the seq of the vector emitted last
        self.counters = {"complete": 0, "incomplete": 0, "stale": 0, "duplicate": 0, "extra": 0, "resync": 0,
                         "repeat": 0}
        self.taken = False

    def add(self, frame):
        """Take one group frame; return the complete vector (Command/Feedback) it finishes, else None."""
        self.taken = False
        if frame.group >= self.n_groups:
            self.counters["extra"] += 1
            return None
        seq = frame.seq
        if self._floor_seq is not None:
            behind = -seq_diff(seq, self._floor_seq)
            if behind >= 0:
                if behind <= self.reorder_window:
                    self.counters["repeat" if seq == self._done_seq else "stale"] += 1
                    return None
                self.counters["resync"] += 1
                self.flush()
                self._floor_seq = None
        parts = self._pending.get(seq)
        if parts is None:
            if len(self._pending) >= self.max_pending:
                oldest = min(self._pending, key=lambda s: seq_diff(s, seq))
                if seq_diff(oldest, seq) > 0:  # the newcomer is the oldest: give it up at once
                    oldest = seq
                else:
                    del self._pending[oldest]
                self.counters["incomplete"] += 1
                if self._floor_seq is None or seq_diff(oldest, self._floor_seq) > 0:
                    self._floor_seq = oldest  # its late frames are stale now, not a new partial
                if oldest == seq:
                    return None
            parts = self._pending[seq] = {}
        elif frame.group in parts:
            self.counters["duplicate"] += 1
        parts[frame.group] = frame
        self.taken = True
        if len(parts) < self.n_groups:
            return None
        del self._pending[seq]
        for s in [s for s in self._pending if seq_diff(s, seq) < 0]:
            del self._pending[s]
            self.counters["incomplete"] += 1
        self._floor_seq = self._done_seq = seq
        self.counters["complete"] += 1
        return self._build([parts[k] for k in range(self.n_groups)])

    def flush(self) -> int:
        """Drop every pending partial vector (counted incomplete); return how many."""
        n = len(self._pending)
        self.counters["incomplete"] += n
        self._pending.clear()
        return n

    @property
    def pending(self) -> int:
        return len(self._pending)

    def _build(self, parts):  # pragma: no cover - overridden
        raise NotImplementedError


class CommandAssembler(_GroupAssembler):
    """ServoCommandFrame groups -> `Command` (only the first n_servos values are kept)."""

    def _build(self, parts: list[ServoCommandFrame]) -> Command:
        n = self.n_servos
        first = parts[0]
        pulses, enabled = [], []
        for f in parts:
            pulses += f.pulse_us
            enabled += f.enabled
        return Command(first.robot_id, first.seq, first.stamp_us, tuple(pulses[:n]), tuple(enabled[:n]),
                       max(f.rx_ns for f in parts))


class FeedbackAssembler(_GroupAssembler):
    """FeedbackFrame groups -> `Feedback` (contacts from group 0)."""

    def _build(self, parts: list[FeedbackFrame]) -> Feedback:
        first = parts[0]
        return Feedback(first.robot_id, first.seq, first.stamp_us,
                        tuple(a for f in parts for a in f.angle_deg)[: self.n_servos],
                        first.contact_left, first.contact_right, max(f.rx_ns for f in parts))
