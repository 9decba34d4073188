"""The controller's tick logic without sockets or clocks of its own: angles -> pulses -> frames.

`ControllerCore` is everything the controller does in one tick, given an angle source (a
`controller.spiking.stepper.NetworkStepper`, or `controller.runtime.blend.BlendedSource` that swaps networks),
the servo calibrations and a frame sink (`send(RawFrame)`):

    tick() -> int | None            step the source once; every ticks_per_command-th tick (the last
                                    tick of each command period) map joint angles to servo pulses
                                    (calibration, clamped to min_us..max_us), encode one command
                                    (seq + 1 per command, stamp = send time) and send it; returns
                                    the running seq of the command sent, else None (command_repeat > 1:
                                    the command's frames go out that many times, back to back)
    resend() -> int                 send the last command again (same seq and pulses, new stamp)
    catch_up(n)                     step n ticks without I/O (deadlines lost in a stall; counted missed)
    record_lateness(lateness_ns)    one tick's lateness: missed-tick count, status maximum, and a
                                    TICK_TIMING frame every 4 ticks (sent at once)
    stalls                          WHEN ticks were missed: [first deadline index, missed ticks, max
                                    lateness us] per run of consecutive missed deadlines (deadline k
                                    is due k periods after the loop's start), at most MAX_STALLS
                                    runs (missed ticks beyond them counted in stalls_dropped)
    status_frame() -> frame         STATUS_CONTROLLER (state, missed ticks, max lateness since the
                                    previous status, ticks); the caller sends it at 10 Hz
    on_raw(raw) -> frame | None     one received frame: feedback groups are assembled (last_feedback,
                                    loop latency of the seq it answers), GAIT_SET goes to on_gait_set
    deliver, take_answer(fb, body)  the in-process loop without frames (walk.closedloop): a command as
                                    its values to `deliver`, an answer as the plant's assembled view

Nothing here sleeps or reads the wall clock except through `clock_ns` (default common.clock.now_ns),
so tests drive it tick by tick. `ServoMapper` is the joint -> servo path alone.

"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from bus.codec import Decoder, encode, encode_command
from bus.frames import (
    SEQ_MOD,
    BodyStateFrame,
    ControllerStatusFrame,
    Feedback,
    FeedbackAssembler,
    FeedbackFrame,
    GaitSetFrame,
    GaitSetState,
    ProcessState,
    TickTimingBatcher,
    seq_wrap,
    stamp_us_from_ns,
)
from bus.raw import RawFrame
from common.clock import now_ns
from common.robot import Calibrations, ServoCalibration
from controller.cpgs import AngleSource
from controller.runtime.sensing import SensorTracker

STATUS_HZ = 10.0
MISSED_MAX = 4095
LATENESS_MAX_US = 65535
MAX_STALLS = 2000           # runs of missed ticks kept with their time (the report stays bounded)


class ServoMapper:
    """Joint angles (rad, source joint order) -> servo angles (deg) and pulses (us) in config servo order.

    servo angle = gain * joint angle + offset_deg (params.servo_map); pulse = common.robot.Calibrations.pulse_us,
    rounded to 1 us: centre_us + sign * us_per_deg * angle, clamped to [min_us, max_us] (NaN gives centre_us).
    A configured servo that no joint drives is held at centre_us (enabled): e.g. locked ankles of a 6-servo
    config driven by the 4-joint RedBot network. A joint mapped to a servo the config lacks is a
    ValueError naming both. C twin: fmu/cpg/cpg_core.c compute_outputs.
    """

    def __init__(self, joint_names: Sequence[str], servo_map: dict, servos: Sequence[ServoCalibration]):
        names = [s.name for s in servos]
        n = len(servos)
        self.servo_names = names
        self._src = np.full(n, -1, dtype=np.int64)     # joint index driving each servo, -1 = none
        self._gain = np.zeros(n)
        self._offset_deg = np.zeros(n)
        for j, joint in enumerate(joint_names):
            m = servo_map.get(joint)
            if m is None:
                continue
            if m.servo not in names:
                raise ValueError(f"params servo_map: joint {joint!r} drives servo {m.servo!r}, which the config "
                                 f"does not have (servos: {', '.join(names)})")
            k = names.index(m.servo)
            self._src[k], self._gain[k], self._offset_deg[k] = j, m.gain, m.offset_deg
        self._driven = self._src >= 0
        self._src_idx = np.where(self._driven, self._src, 0)
        self._all_driven = bool(self._driven.all())
        self._one_to_one = self._all_driven and list(self._src) == list(range(len(joint_names)))   # servo k = joint k
        self._cal = Calibrations(servos)
        self.enabled = (True,) * n
        cal = self._cal
        self._table = np.stack([self._src_idx.astype(np.float64), self._driven.astype(np.float64), self._gain,
                                self._offset_deg, cal.centre_us, cal.scale_us_per_deg, cal.min_us, cal.max_us])

    def angles_deg(self, joint_angles_rad: np.ndarray) -> np.ndarray:
        deg = np.degrees(np.asarray(joint_angles_rad, dtype=np.float64))
        if not self._one_to_one:
            deg = deg[self._src_idx]
        servo_deg = self._gain * deg + self._offset_deg
        return servo_deg if self._all_driven else np.where(self._driven, servo_deg, 0.0)

    def pulses_us(self, servo_angles_deg: np.ndarray) -> np.ndarray:
        return self._cal.pulse_us(servo_angles_deg, round_us=True)

    def command(self, joint_angles_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angles_deg(a), pulses_us(angles_deg(a))) in one compiled call: the same operations in the same
        order, bit for bit (a command's few servos cost numpy's call overhead many times over otherwise)."""
        rad = np.asarray(joint_angles_rad, dtype=np.float64)
        n = self._table.shape[1]
        deg, pulses = np.empty(n), np.empty(n)
        _command(rad, self._table, deg, pulses)
        return deg, pulses


def _command_py(rad, table, deg, pulse):
    """ServoMapper.angles_deg, then Calibrations.pulse_us rounded, servo by servo (table: ServoMapper._table)."""
    for k in range(deg.size):
        if table[1, k]:
            deg[k] = table[2, k] * (rad[int(table[0, k])] * _DEG) + table[3, k]
        else:
            deg[k] = 0.0
        p = table[4, k] + table[5, k] * deg[k]
        if p != p:
            p = table[4, k]                          # no command -> centre
        p = np.rint(p)
        p = p if p >= table[6, k] else table[6, k]
        pulse[k] = p if p <= table[7, k] else table[7, k]


_DEG = 180.0 / math.pi       # np.degrees' factor
try:
    import numba

    _command = numba.njit(cache=True, nogil=True, error_model="numpy")(_command_py)
except ImportError:  # pragma: no cover - numba is a declared dependency
    _command = _command_py


@dataclass
class LoopCounters:
    ticks: int = 0
    commands: int = 0
    resends: int = 0
    missed_ticks: int = 0
    caught_up: int = 0            # ticks stepped without I/O after a stall (network kept on wall time)
    commands_skipped: int = 0     # command slots that fell into a stall (not sent late)
    feedback: int = 0
    timing_frames: int = 0
    status_frames: int = 0
    send_errors: int = 0


class ControllerCore:
    """One controller's per-tick work; see the module docstring."""

    def __init__(self, source: AngleSource, servo_map: dict, servos: Sequence[ServoCalibration], robot_id: int,
                 ticks_per_command: int, send: Callable[[RawFrame], None], tick_period_ns: int,
                 clock_ns: Callable[[], int] = now_ns,
                 on_gait_set: Callable[[GaitSetFrame], None] | None = None, feedback_timeout_s: float = 0.1,
                 command_repeat: int = 1):
        if ticks_per_command < 1:
            raise ValueError(f"ticks_per_command {ticks_per_command} must be >= 1")
        if not (isinstance(command_repeat, int) and 1 <= command_repeat <= 4):
            raise ValueError(f"command_repeat {command_repeat!r} must be a whole number 1..4")
        self.command_repeat = command_repeat        # copies of each command's frames sent (a lossy bus)
        self.source = source
        self.mapper = ServoMapper(source.joint_names, servo_map, servos)
        self.robot_id = robot_id
        self.ticks_per_command = int(ticks_per_command)
        self.period_ns = int(tick_period_ns)
        self._send = send
        self.clock_ns = clock_ns
        self.on_gait_set = on_gait_set
        self.counters = LoopCounters()
        self.seq = -1                               # running seq of the last command (wire: mod 2**14)
        self.last_angles_deg: np.ndarray | None = None   # commanded servo angles of the last command
        self.last_pulses_us: np.ndarray | None = None
        self.sent_ns = np.zeros(SEQ_MOD, dtype=np.int64)  # first send time of each wire seq
        self.timing = TickTimingBatcher(robot_id)
        self._lateness_max_ns = 0
        self.lateness_max_ns_total = 0
        self.decoder = Decoder(robot_id=robot_id)
        self.assembler = FeedbackAssembler(len(servos))
        self.last_feedback: Feedback | None = None
        self.sensing = SensorTracker(self.mapper.servo_names, tick_period_ns / 1e9,
                                     ticks_per_command * tick_period_ns / 1e9, feedback_timeout_s)
        self.last_feedback_ns = 0
        self.loop_latency_ns: list[int] = []        # command send -> matching feedback arrival
        self.max_latency_samples = 200_000
        self.state = ProcessState.RUNNING
        self.deadlines = 0                          # deadlines accounted so far (record_lateness + count_missed)
        self.stalls: list[list[int]] = []          # [first deadline index, missed ticks, max lateness us]
        self.stalls_dropped = 0                     # missed ticks beyond MAX_STALLS runs (no time kept)
        # the in-process loop: each command as (pulses_us, enabled, seq, stamp_us) instead of its frames
        self.deliver: Callable[[list, tuple, int, int], None] | None = None

    # -- output -------------------------------------------------------------------------------
    def _emit(self, raw: RawFrame) -> None:
        try:
            self._send(raw)
        except Exception:  # a transport that cannot send must not stop the tick loop
            self.counters.send_errors += 1

    def tick(self) -> int | None:
        """Advance the source one tick (with the latest sensors, or none: open loop); send a command on the
        last tick of each command period."""
        angles = self.source.step(self.sensing.tick())
        c = self.counters
        c.ticks += 1
        if c.ticks % self.ticks_per_command:
            return None
        return self._command(angles)

    def tick_command(self) -> int:
        """Tick to the end of this command period and send its command (lock step: no feedback is taken
        between the ticks of a command)."""
        return self.tick_span(self.ticks_per_command - self.counters.ticks % self.ticks_per_command)

    def tick_span(self, n: int) -> int | None:
        """n ticks with no input taken between them: what n tick() calls do (a command on a command period's
        last tick, which may only be the last of the n), in one call of the source's step_many when it has
        one and the sensors are the same for all n ticks. The seq when a command went out, else None."""
        to_command = self.ticks_per_command - self.counters.ticks % self.ticks_per_command
        if not 1 <= n <= to_command:
            raise ValueError(f"tick_span({n}): 1 .. {to_command} ticks (up to the next command)")
        many = getattr(self.source, "step_many", None)
        if many is not None and n > 1:
            uniform, sensors = self.sensing.tick_many(n)
            if uniform:
                angles = many(n, sensors)
                self.counters.ticks += n
                return self._command(angles) if n == to_command else None
        seq = None
        for _ in range(n):
            seq = self.tick()
        return seq

    def _command(self, angles) -> int:
        c = self.counters
        self.seq += 1
        self.last_angles_deg, self.last_pulses_us = self.mapper.command(angles)
        self._send_command(first=True)
        self.sensing.record_age(self.clock_ns())
        c.commands += 1
        return self.seq

    def _send_command(self, first: bool) -> None:
        t = self.clock_ns()
        if first:
            self.sent_ns[seq_wrap(self.seq)] = t
        if self.deliver is not None:
            self.deliver(self.last_pulses_us.tolist(), self.mapper.enabled, self.seq, stamp_us_from_ns(t))
            return
        frames = encode_command(self.robot_id, self.last_pulses_us.tolist(), self.mapper.enabled, self.seq,
                                stamp_us_from_ns(t))
        for _ in range(self.command_repeat):      # whole copies in turn: a copy's groups stay together
            for raw in frames:
                self._emit(raw)

    def resend(self) -> int:
        """Send the last command again (lock step after a feedback timeout); its seq."""
        if self.last_pulses_us is None:
            raise RuntimeError("no command sent yet")
        self._send_command(first=False)
        self.counters.resends += 1
        return self.seq

    # -- timing -------------------------------------------------------------------------------
    def record_lateness(self, lateness_ns: int) -> None:
        """One tick's lateness (wake-up minus deadline); late by more than one period = missed."""
        if lateness_ns > self.period_ns:
            self.counters.missed_ticks += 1
            self._note_missed(1, lateness_ns)
        self.deadlines += 1
        if lateness_ns > self._lateness_max_ns:
            self._lateness_max_ns = lateness_ns
            if lateness_ns > self.lateness_max_ns_total:
                self.lateness_max_ns_total = lateness_ns
        frame = self.timing.add(lateness_ns)
        if frame is not None:
            self._emit(encode(frame))
            self.counters.timing_frames += 1

    def count_missed(self, n: int) -> None:
        """Deadlines skipped after a stall (never run): each is a missed tick."""
        if n <= 0:
            return
        self.counters.missed_ticks += n
        self._note_missed(n, 0)
        self.deadlines += n

    def _note_missed(self, n: int, lateness_ns: int) -> None:
        """n missed deadlines from self.deadlines on: extend the current run of misses or start one."""
        us = int(lateness_ns // 1000)
        last = self.stalls[-1] if self.stalls else None
        if last is not None and last[0] + last[1] == self.deadlines:
            last[1] += n
            last[2] = max(last[2], us)
        elif len(self.stalls) < MAX_STALLS:
            self.stalls.append([self.deadlines, n, us])
        else:
            self.stalls_dropped += n

    def stalls_report(self) -> list[list]:
        """The runs of missed ticks as [start s after the loop's first deadline, missed ticks, max lateness us]."""
        p = self.period_ns / 1e9
        return [[round(k * p, 4), n, us] for k, n, us in self.stalls]

    def catch_up(self, n: int) -> None:
        """Step the source n ticks without sending (deadlines lost in a stall): the network stays on
        wall time, so a loaded host does not slow the gait; the command slots in them are skipped."""
        c = self.counters
        step, sense = self.source.step, self.sensing.tick
        for _ in range(n):
            step(sense())
            c.ticks += 1
            if c.ticks % self.ticks_per_command == 0:
                c.commands_skipped += 1
        c.caught_up += n

    def status_frame(self) -> ControllerStatusFrame:
        """STATUS_CONTROLLER now; resets the since-last-status lateness maximum."""
        c = self.counters
        us = self._lateness_max_ns // 1000
        self._lateness_max_ns = 0
        return ControllerStatusFrame(self.robot_id, self.state, min(c.missed_ticks, MISSED_MAX),
                                     int(min(max(us, 0), LATENESS_MAX_US)), c.ticks % (1 << 32))

    def send_status(self) -> None:
        self._emit(encode(self.status_frame()))
        self.counters.status_frames += 1

    # -- input --------------------------------------------------------------------------------
    def on_raw(self, raw: RawFrame):
        """Decode one received frame and act on it; returns the typed frame (None if rejected)."""
        frame = self.decoder.decode(raw)
        if frame is None:
            return None
        if isinstance(frame, FeedbackFrame):
            fb = self.assembler.add(frame)
            if fb is not None:
                self._on_feedback(fb)
        elif isinstance(frame, BodyStateFrame):
            self.sensing.on_body(frame)
        elif isinstance(frame, GaitSetFrame):
            if frame.state == GaitSetState.REQUEST and self.on_gait_set is not None:
                self.on_gait_set(frame)
        return frame

    def take_answer(self, fb: Feedback, body: BodyStateFrame) -> None:
        """A plant's answer as the assemblers would build it from its frames (the in-process loop): what
        on_raw does with its feedback frames and then its BODY_STATE."""
        self._on_feedback(fb)
        self.sensing.on_body(body)

    def _on_feedback(self, fb: Feedback) -> None:
        self.counters.feedback += 1
        self.last_feedback = fb
        self.sensing.on_feedback(fb)
        self.last_feedback_ns = fb.rx_ns
        sent = int(self.sent_ns[fb.seq])
        if sent and len(self.loop_latency_ns) < self.max_latency_samples:
            self.loop_latency_ns.append(fb.rx_ns - sent)

    def feedback_answers(self, seq: int) -> bool:
        """The last complete feedback answers command `seq` (running or wire seq) or a later one."""
        return _answers(self.last_feedback, seq)

    def answered(self, seq: int) -> bool:
        """The plant's whole answer to command `seq` is in: its feedback and its BODY_STATE (sent after the
        feedback frames; the reflexes read the torso from it), so lock step ticks on the state of seq."""
        return _answers(self.last_feedback, seq) and _answers(self.sensing.body, seq)


def _answers(frame, seq: int) -> bool:
    """frame (a Feedback or BodyStateFrame, or None) answers command `seq` or a later one."""
    if frame is None:
        return False
    return (frame.seq - seq_wrap(seq) + SEQ_MOD // 2) % SEQ_MOD - SEQ_MOD // 2 >= 0


def status_every_ticks(tick_hz: float) -> int:
    return max(1, int(math.floor(tick_hz / STATUS_HZ)))
