"""RedBot frame codec: typed frames (bus.frames) <-> RawFrame bytes, with validation.

API (everything a transport, tool, controller or plant calls):

    encode(frame, limits=None) -> RawFrame           raises a FrameError subclass on a bad frame
    decode(raw, limits=None, robot_id=None) -> Frame raises a FrameError subclass on bad bytes
    Decoder(robot_id=None, limits=None)              receiving side: never raises for bad input
        .decode(raw) -> Frame | None                 None = rejected, counted in .counters[kind]
        .counters: dict[str, int]                    'ok' + one key per error kind below
        .rejected -> int, .last_error
    encode_command(robot_id, pulses_us, enabled, seq, stamp_us=None, limits=None) -> list[RawFrame]
        one frame per group of 2 servos; pulses rounded to 1 us, seq/stamp_us reduced to their
        wire width, stamp_us=None reads common.clock; every problem is a FrameError
    encode_feedback(robot_id, angles_rad, contact_left, contact_right, seq, stamp_us=None) -> list[RawFrame]
    (join received group frames with bus.frames.CommandAssembler / FeedbackAssembler)
    limits_from_servos(servos) -> tuple[(min_us, max_us), ...]   from config.servos (ServoCalibration)
    signals(frame) -> dict[str, int | float]         the frame's values under the DBC's signal names
    describe(frame) -> str                           one line: message name and signals (for `dump`)
    frame_id(frame) -> int, frame_function(frame) -> Function, message_name(can_id) -> str
    ERROR_TYPES                                      the FrameError subclasses, for counters/reports
    dbc_path() / dbc_text(robot_id=1)                the package's DBC (ids shifted for a robot id)

Errors (all subclass FrameError(ValueError); `kind` is the Decoder's counter key):
    FrameLengthError   'length'         data length is not 8 bytes
    UnknownIdError     'unknown_id'     identifier > 11 bits, robot id 0, or unknown function code
    ForeignRobotError  'foreign_robot'  another robot's frame (robot_id filter given); an UnknownIdError
    PulseLimitError    'pulse_limit'    an enabled servo's pulse outside its configured (min_us, max_us)
    NonFiniteError     'non_finite'     NaN or infinity in a frame being encoded
    SignalRangeError   'range'          a value outside its signal's range (see docs/frames.md)

Layout (bits of the 64-bit little-endian data word; DBC `start|length@1`): see docs/frames.md and
bus/redbot.dbc. The codec is pure int/bit arithmetic on `int.from_bytes(data, 'little')`: it does
not use cantools (about 3x faster than cantools for encode+decode, bench/bench_codec.py); tests
check it against the DBC through cantools.

TICK_TIMING (4 ticks' lateness, 14-bit saturating us, 8-bit batch seq; build them with
bus.frames.TickTimingBatcher) and GAIT_SET (freq_hz 0.001 Hz, phase_deg 0.01 deg, request_id,
stamp_us, state: request or the controller's answer) are plain frames like the status ones: encode/decode/Decoder handle them.

Scaled signals (angles 0.1 deg, pitch 0.01 deg, GAIT_SET freq 0.001 Hz / phase 0.1 deg) are encoded as round(value / scale) and decoded
as raw * scale, the same arithmetic as cantools, so both give identical bytes and floats.
"""
from __future__ import annotations

import math
import numbers
import operator
import re
from enum import IntEnum
from importlib import resources
from typing import Iterable, Sequence

from .frames import (
    SEQ_MOD,
    STAMP_MOD,
    TIMING_LATENESS_MAX_US,
    TIMING_SEQ_MOD,
    BodyStateFrame,
    BridgeStatusFrame,
    ControllerStatusFrame,
    EStopFrame,
    EStopReason,
    FeedbackFrame,
    Frame,
    GaitSetFrame,
    GaitSetState,
    PlantStatusFrame,
    ProcessState,
    ServoCommandFrame,
    SupervisorStatusFrame,
    TickTimingFrame,
    WatchdogState,
    command_frames,
    feedback_frames,
)
from .ids import MAX_ROBOT_ID, Function
from .raw import MAX_DLC, MAX_STD_ID, RawFrame

DLC = MAX_DLC  # every RedBot frame has exactly 8 data bytes

ANGLE_SCALE = 0.1     # deg per bit, feedback angles
PITCH_SCALE = 0.01    # deg per bit, torso pitch
ANGLE_RAW_MAX = 1800  # +-180.0 deg
PITCH_RAW_MAX = 18000
FREQ_SCALE = 0.001    # Hz per bit, GAIT_SET frequency
PHASE_SCALE = 0.1     # deg per bit, GAIT_SET phase
FREQ_RAW_MAX = 65535  # 0..65.535 Hz
PHASE_RAW_MAX = 3600  # 0..360 deg

Limits = Sequence[tuple[float, float]]  # per servo (min_us, max_us); config.servos works too


class FrameError(ValueError):
    """A frame that cannot be encoded or decoded; subclasses say why."""

    kind = "frame"

    def __init__(self, message: str, can_id: int | None = None):
        super().__init__(message if can_id is None else f"id 0x{can_id:03X}: {message}")
        self.can_id = can_id


class FrameLengthError(FrameError):
    """The data length is not the one the frame's layout has."""

    kind = "length"


class UnknownIdError(FrameError):
    """An identifier whose function code this version does not know."""

    kind = "unknown_id"


class ForeignRobotError(UnknownIdError):
    """A frame of another robot than the decoder's."""

    kind = "foreign_robot"


class PulseLimitError(FrameError):
    """A pulse width outside its servo's [min_us, max_us]."""

    kind = "pulse_limit"


class NonFiniteError(FrameError):
    """A NaN or infinite value where a number is sent."""

    kind = "non_finite"


class SignalRangeError(FrameError):
    """A signal value its bits or its meaning do not allow."""

    kind = "range"


ERROR_TYPES: tuple[type[FrameError], ...] = (
    FrameLengthError, UnknownIdError, ForeignRobotError, PulseLimitError, NonFiniteError, SignalRangeError)

_REASONS = frozenset(int(r) for r in EStopReason)


# ---------------------------------------------------------------------------------------------
# helpers


def _int(v, name: str, lo: int, hi: int, can_id: int) -> int:
    """A whole number in lo..hi, else the matching FrameError."""
    if isinstance(v, float):
        if not math.isfinite(v):
            raise NonFiniteError(f"{name} = {v!r} is not finite", can_id)
        if not v.is_integer():
            raise SignalRangeError(f"{name} = {v!r} must be a whole number", can_id)
        v = int(v)
    else:
        try:
            v = operator.index(v)
        except TypeError:
            raise SignalRangeError(f"{name} = {v!r} must be an integer", can_id) from None
    if not lo <= v <= hi:
        raise SignalRangeError(f"{name} = {v} outside {lo}..{hi}", can_id)
    return int(v)


def _scaled(v, name: str, scale: float, raw_max: int, can_id: int) -> int:
    """Raw integer of a scaled signed signal with range +-raw_max*scale."""
    if not isinstance(v, numbers.Real):
        raise SignalRangeError(f"{name} = {v!r} must be a number", can_id)
    f = float(v)
    if not math.isfinite(f):
        raise NonFiniteError(f"{name} = {v!r} is not finite", can_id)
    q = f / scale
    raw = round(q) if abs(q) <= raw_max + 1 else q  # q may overflow to inf for a huge finite f
    if not -raw_max <= raw <= raw_max:
        raise SignalRangeError(f"{name} = {f} outside +-{raw_max * scale:g}", can_id)
    return raw


def _uscaled(v, name: str, scale: float, raw_max: int, can_id: int) -> int:
    """Raw integer of a scaled unsigned signal with range 0..raw_max*scale."""
    if not isinstance(v, numbers.Real):
        raise SignalRangeError(f"{name} = {v!r} must be a number", can_id)
    f = float(v)
    if not math.isfinite(f):
        raise NonFiniteError(f"{name} = {v!r} is not finite", can_id)
    q = f / scale
    raw = round(q) if -1 <= q <= raw_max + 1 else q
    if not 0 <= raw <= raw_max:
        raise SignalRangeError(f"{name} = {f} outside 0..{raw_max * scale:g}", can_id)
    return raw


def _robot(robot_id, can_function: int) -> int:
    if not isinstance(robot_id, int) or not 1 <= robot_id <= MAX_ROBOT_ID:
        raise UnknownIdError(f"robot_id {robot_id!r} must be in 1..{MAX_ROBOT_ID} (function 0x{can_function:02X})")
    return robot_id


def _check_pulses(servo0: int, pulses, enabled, limits: Limits | None, can_id: int) -> None:
    if limits is None:
        return
    for k in range(2):
        if not enabled[k]:
            continue
        i = servo0 + k
        if i >= len(limits):
            raise PulseLimitError(f"servo {i} is enabled but not configured ({len(limits)} servos)", can_id)
        lim = limits[i]
        lo, hi = lim if lim.__class__ is tuple else (lim.min_us, lim.max_us) if hasattr(lim, "min_us") else lim
        if not lo <= pulses[k] <= hi:
            raise PulseLimitError(f"pulse{i}_us = {pulses[k]} outside servo limits {lo:g}..{hi:g}", can_id)


def _pair(v, name: str, can_id: int) -> tuple:
    try:
        if len(v) == 2:
            return v[0], v[1]
    except TypeError:
        pass
    raise SignalRangeError(f"{name} = {v!r} must be a pair (two servos per frame)", can_id)


def _group(group, name: str) -> int:
    if not isinstance(group, int) or not 0 <= group <= 2:
        raise UnknownIdError(f"{name} group {group!r} must be 0..2")
    return group


def limits_from_servos(servos: Iterable) -> tuple[tuple[float, float], ...]:
    """Per-servo (min_us, max_us) from config.servos (anything with min_us and max_us)."""
    return tuple((float(s.min_us), float(s.max_us)) for s in servos)


def _sign(raw: int, bits: int) -> int:
    return raw - (1 << bits) if raw >> (bits - 1) else raw


# ---------------------------------------------------------------------------------------------
# encode


def _enc_estop(f: EStopFrame, limits) -> RawFrame:
    can_id = (Function.ESTOP << 4) | _robot(f.robot_id, Function.ESTOP)
    w = (_int(f.engage, "engage", 0, 1, can_id)
         | _int(f.reason, "reason", 0, 127, can_id) << 1
         | _int(f.source, "source", 0, 255, can_id) << 8
         | _int(f.seq, "seq", 0, SEQ_MOD - 1, can_id) << 26
         | _int(f.stamp_us, "stamp_us", 0, STAMP_MOD - 1, can_id) << 40)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _enc_command(f: ServoCommandFrame, limits) -> RawFrame:
    g = _group(f.group, "servo command")
    can_id = ((Function.SERVO_CMD_0 + g) << 4) | _robot(f.robot_id, Function.SERVO_CMD_0 + g)
    s = 2 * g
    pa, pb = _pair(f.pulse_us, "pulse_us", can_id)
    ea, eb = _pair(f.enabled, "enabled", can_id)
    pa = _int(pa, f"pulse{s}_us", 0, 4095, can_id)
    pb = _int(pb, f"pulse{s + 1}_us", 0, 4095, can_id)
    ea = _int(ea, f"enable{s}", 0, 1, can_id)
    eb = _int(eb, f"enable{s + 1}", 0, 1, can_id)
    _check_pulses(s, (pa, pb), (ea, eb), limits, can_id)
    w = (pa | ea << 12 | pb << 13 | eb << 25
         | _int(f.seq, "seq", 0, SEQ_MOD - 1, can_id) << 26
         | _int(f.stamp_us, "stamp_us", 0, STAMP_MOD - 1, can_id) << 40)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _enc_feedback(f: FeedbackFrame, limits) -> RawFrame:
    g = _group(f.group, "feedback")
    can_id = ((Function.FEEDBACK_0 + g) << 4) | _robot(f.robot_id, Function.FEEDBACK_0 + g)
    s = 2 * g
    aa, ab = _pair(f.angle_deg, "angle_deg", can_id)
    ra = _scaled(aa, f"angle{s}_deg", ANGLE_SCALE, ANGLE_RAW_MAX, can_id)
    rb = _scaled(ab, f"angle{s + 1}_deg", ANGLE_SCALE, ANGLE_RAW_MAX, can_id)
    w = ((ra & 0xFFF) | (rb & 0xFFF) << 12
         | _int(f.contact_left, "contact_left", 0, 1, can_id) << 24
         | _int(f.contact_right, "contact_right", 0, 1, can_id) << 25
         | _int(f.seq, "seq", 0, SEQ_MOD - 1, can_id) << 26
         | _int(f.stamp_us, "stamp_us", 0, STAMP_MOD - 1, can_id) << 40)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _enc_body(f: BodyStateFrame, limits) -> RawFrame:
    can_id = (Function.BODY_STATE << 4) | _robot(f.robot_id, Function.BODY_STATE)
    pitch = _scaled(f.pitch_deg, "pitch_deg", PITCH_SCALE, PITCH_RAW_MAX, can_id)
    w = ((pitch & 0xFFFF)
         | _int(f.height_mm, "height_mm", 0, 4095, can_id) << 16
         | _int(f.contact_left, "contact_left", 0, 1, can_id) << 28
         | _int(f.contact_right, "contact_right", 0, 1, can_id) << 29
         | (_int(f.x_mm, "x_mm", -(1 << 19), (1 << 19) - 1, can_id) & 0xFFFFF) << 30
         | _int(f.seq, "seq", 0, SEQ_MOD - 1, can_id) << 50)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _member(v: int, enum, name: str, can_id: int):
    """v as a member of the IntEnum `enum`; a SignalRangeError naming the signal when it is none."""
    try:
        return enum(v)
    except ValueError:
        raise SignalRangeError(f"{name} = {v} is not a {enum.__name__}", can_id) from None


def _state(v, can_id: int) -> int:
    return int(_member(_int(v, "state", 0, 15, can_id), ProcessState, "state", can_id))


def _enc_controller(f: ControllerStatusFrame, limits) -> RawFrame:
    can_id = (Function.STATUS_CONTROLLER << 4) | _robot(f.robot_id, Function.STATUS_CONTROLLER)
    w = (_state(f.state, can_id)
         | _int(f.missed_ticks, "missed_ticks", 0, 4095, can_id) << 4
         | _int(f.lateness_max_us, "lateness_max_us", 0, 65535, can_id) << 16
         | _int(f.ticks, "ticks", 0, 0xFFFFFFFF, can_id) << 32)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _enc_plant(f: PlantStatusFrame, limits) -> RawFrame:
    can_id = (Function.STATUS_PLANT << 4) | _robot(f.robot_id, Function.STATUS_PLANT)
    wd = int(_member(_int(f.watchdog, "watchdog", 0, 15, can_id), WatchdogState, "watchdog", can_id))
    w = (_state(f.state, can_id) | wd << 4
         | _int(f.watchdog_events, "watchdog_events", 0, 4095, can_id) << 8
         | _int(f.rejected, "rejected", 0, 4095, can_id) << 20
         | _int(f.sim_time_ms, "sim_time_ms", 0, 0xFFFFFFFF, can_id) << 32)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _enc_counter_status(function: Function):
    def enc(f, limits) -> RawFrame:
        can_id = (function << 4) | _robot(f.robot_id, function)
        w = (_state(f.state, can_id)
             | _int(f.rejected, "rejected", 0, 4095, can_id) << 4
             | _int(f.dropped, "dropped", 0, 65535, can_id) << 16
             | _int(f.frames, "frames", 0, 0xFFFFFFFF, can_id) << 32)
        return RawFrame(can_id, w.to_bytes(8, "little"))
    return enc


def _enc_tick_timing(f: TickTimingFrame, limits) -> RawFrame:
    can_id = (Function.TICK_TIMING << 4) | _robot(f.robot_id, Function.TICK_TIMING)
    lat = f.lateness_us
    try:
        n = len(lat)
    except TypeError:
        n = -1
    if n != 4:
        raise SignalRangeError(f"lateness_us = {lat!r} must be 4 values (one per tick)", can_id)
    w = _int(f.seq, "seq", 0, TIMING_SEQ_MOD - 1, can_id) << 56
    for k in range(4):
        w |= _int(lat[k], f"lateness{k}_us", 0, TIMING_LATENESS_MAX_US, can_id) << (14 * k)
    return RawFrame(can_id, w.to_bytes(8, "little"))


def _gait_state(v, can_id: int) -> int:
    return int(_member(_int(v, "state", 0, 15, can_id), GaitSetState, "state", can_id))


def _enc_gait_set(f: GaitSetFrame, limits) -> RawFrame:
    can_id = (Function.GAIT_SET << 4) | _robot(f.robot_id, Function.GAIT_SET)
    w = (_uscaled(f.freq_hz, "freq_hz", FREQ_SCALE, FREQ_RAW_MAX, can_id)
         | _uscaled(f.phase_deg, "phase_deg", PHASE_SCALE, PHASE_RAW_MAX, can_id) << 16
         | _gait_state(f.state, can_id) << 28
         | _int(f.request_id, "request_id", 0, 255, can_id) << 32
         | _int(f.stamp_us, "stamp_us", 0, STAMP_MOD - 1, can_id) << 40)
    return RawFrame(can_id, w.to_bytes(8, "little"))


# Fast paths for the per-tick frames: plain ints in range are packed at once; anything else (a
# float, a bad range, a wrong type) falls through to the checked encoder, which names the problem.

_CMD_ID = (int(Function.SERVO_CMD_0) << 4, int(Function.SERVO_CMD_1) << 4, int(Function.SERVO_CMD_2) << 4)
_FB_ID = (int(Function.FEEDBACK_0) << 4, int(Function.FEEDBACK_1) << 4, int(Function.FEEDBACK_2) << 4)


def _enc_command_fast(f: ServoCommandFrame, limits) -> RawFrame:
    try:
        robot, g = f.robot_id, f.group
        pa, pb = f.pulse_us
        ea, eb = f.enabled
        seq, stamp = f.seq, f.stamp_us
        if (robot >> 4 or robot <= 0 or g >> 2 or g == 3 or pa >> 12 or pb >> 12 or ea >> 1 or eb >> 1
                or seq >> 14 or stamp >> 24 or limits is not None or type(pa) is not int or type(pb) is not int):
            return _enc_command(f, limits)
        w = pa | ea << 12 | pb << 13 | eb << 25 | seq << 26 | stamp << 40
        return RawFrame(_CMD_ID[g] | robot, w.to_bytes(8, "little"))
    except (TypeError, ValueError, OverflowError):
        return _enc_command(f, limits)


def _enc_feedback_fast(f: FeedbackFrame, limits) -> RawFrame:
    try:
        robot, g = f.robot_id, f.group
        aa, ab = f.angle_deg
        ra, rb = round(aa / ANGLE_SCALE), round(ab / ANGLE_SCALE)
        cl, cr, seq, stamp = f.contact_left, f.contact_right, f.seq, f.stamp_us
        if (robot >> 4 or robot <= 0 or g >> 2 or g == 3 or not -ANGLE_RAW_MAX <= ra <= ANGLE_RAW_MAX
                or not -ANGLE_RAW_MAX <= rb <= ANGLE_RAW_MAX or cl >> 1 or cr >> 1 or seq >> 14 or stamp >> 24):
            return _enc_feedback(f, limits)
        w = (ra & 0xFFF) | (rb & 0xFFF) << 12 | cl << 24 | cr << 25 | seq << 26 | stamp << 40
        return RawFrame(_FB_ID[g] | robot, w.to_bytes(8, "little"))
    except (TypeError, ValueError, OverflowError):
        return _enc_feedback(f, limits)


_ENCODERS = {
    EStopFrame: _enc_estop,
    ServoCommandFrame: _enc_command_fast,
    FeedbackFrame: _enc_feedback_fast,
    BodyStateFrame: _enc_body,
    ControllerStatusFrame: _enc_controller,
    PlantStatusFrame: _enc_plant,
    SupervisorStatusFrame: _enc_counter_status(Function.STATUS_SUPERVISOR),
    BridgeStatusFrame: _enc_counter_status(Function.STATUS_BRIDGE),
    TickTimingFrame: _enc_tick_timing,
    GaitSetFrame: _enc_gait_set,
}


def encode(frame: Frame, limits: Limits | None = None) -> RawFrame:
    """Bytes of a typed frame; `limits` (per-servo (min_us, max_us)) checks enabled command pulses."""
    enc = _ENCODERS.get(type(frame))
    if enc is None:
        raise TypeError(f"not a RedBot frame: {type(frame).__name__}")
    return enc(frame, limits)


def encode_command(robot_id: int, pulses_us: Sequence[float], enabled: Sequence[bool] | bool, seq: int,
                   stamp_us: int | None = None, limits: Limits | None = None) -> list[RawFrame]:
    """The raw group frames of one command vector (see frames.command_frames for rounding and wrap)."""
    try:
        frames = command_frames(robot_id, pulses_us, enabled, seq, stamp_us)
    except ValueError as e:  # a non-finite pulse, or servo count / enable flags that do not fit
        raise (NonFiniteError if "not finite" in str(e) else SignalRangeError)(str(e)) from None
    return [encode(f, limits) for f in frames]


def encode_feedback(robot_id: int, angles_rad: Sequence[float], contact_left: bool, contact_right: bool,
                    seq: int, stamp_us: int | None = None) -> list[RawFrame]:
    """The raw group frames of one feedback vector (angles in radians, sent at 0.1 deg)."""
    for i, a in enumerate(angles_rad):
        if not math.isfinite(a):
            raise NonFiniteError(f"angle{i} = {a!r} is not finite")
    try:
        frames = feedback_frames(robot_id, angles_rad, contact_left, contact_right, seq, stamp_us)
    except ValueError as e:
        raise SignalRangeError(str(e)) from None
    return [encode(f) for f in frames]


# ---------------------------------------------------------------------------------------------
# decode (w = 64-bit little-endian data word)


def _dec_estop(robot, g, w, can_id, limits, rx):
    reason = (w >> 1) & 0x7F
    return EStopFrame(robot, bool(w & 1), EStopReason(reason) if reason in _REASONS else reason,
                      (w >> 8) & 0xFF, (w >> 26) & 0x3FFF, w >> 40, rx)


def _dec_command(robot, g, w, can_id, limits, rx):
    pulses = (w & 0xFFF, (w >> 13) & 0xFFF)
    enabled = (bool((w >> 12) & 1), bool((w >> 25) & 1))
    _check_pulses(2 * g, pulses, enabled, limits, can_id)
    return ServoCommandFrame(robot, g, pulses, enabled, (w >> 26) & 0x3FFF, w >> 40, rx)


def _dec_feedback(robot, g, w, can_id, limits, rx):
    ra, rb = _sign(w & 0xFFF, 12), _sign((w >> 12) & 0xFFF, 12)
    if not (-ANGLE_RAW_MAX <= ra <= ANGLE_RAW_MAX and -ANGLE_RAW_MAX <= rb <= ANGLE_RAW_MAX):
        raise SignalRangeError(f"feedback angles {ra * ANGLE_SCALE:.1f}, {rb * ANGLE_SCALE:.1f} deg: "
                               f"outside +-180 deg", can_id)
    return FeedbackFrame(robot, g, (ra * ANGLE_SCALE, rb * ANGLE_SCALE), bool((w >> 24) & 1), bool((w >> 25) & 1),
                         (w >> 26) & 0x3FFF, w >> 40, rx)


def _dec_body(robot, g, w, can_id, limits, rx):
    pitch = _sign(w & 0xFFFF, 16)
    if not -PITCH_RAW_MAX <= pitch <= PITCH_RAW_MAX:
        raise SignalRangeError(f"pitch_deg {pitch * PITCH_SCALE:.2f} outside +-180 deg", can_id)
    return BodyStateFrame(robot, (w >> 16) & 0xFFF, pitch * PITCH_SCALE, _sign((w >> 30) & 0xFFFFF, 20),
                          bool((w >> 28) & 1), bool((w >> 29) & 1), w >> 50, rx)


def _dec_state(w, can_id) -> ProcessState:
    return _member(w & 0xF, ProcessState, "state", can_id)


def _dec_controller(robot, g, w, can_id, limits, rx):
    return ControllerStatusFrame(robot, _dec_state(w, can_id), (w >> 4) & 0xFFF, (w >> 16) & 0xFFFF, w >> 32, rx)


def _dec_plant(robot, g, w, can_id, limits, rx):
    state = _dec_state(w, can_id)
    wd = _member((w >> 4) & 0xF, WatchdogState, "watchdog", can_id)
    return PlantStatusFrame(robot, state, wd, (w >> 8) & 0xFFF, (w >> 20) & 0xFFF, w >> 32, rx)


def _dec_counter_status(cls):
    def dec(robot, g, w, can_id, limits, rx):
        return cls(robot, _dec_state(w, can_id), (w >> 4) & 0xFFF, (w >> 16) & 0xFFFF, w >> 32, rx)
    return dec


def _dec_tick_timing(robot, g, w, can_id, limits, rx):
    m = TIMING_LATENESS_MAX_US
    return TickTimingFrame(robot, (w & m, (w >> 14) & m, (w >> 28) & m, (w >> 42) & m), w >> 56, rx)


def _dec_gait_set(robot, g, w, can_id, limits, rx):
    phase = (w >> 16) & 0xFFF
    if phase > PHASE_RAW_MAX:
        raise SignalRangeError(f"phase_deg {phase * PHASE_SCALE:.1f} outside 0..360 deg", can_id)
    state = _member((w >> 28) & 0xF, GaitSetState, "state", can_id)
    return GaitSetFrame(robot, (w & 0xFFFF) * FREQ_SCALE, phase * PHASE_SCALE, (w >> 32) & 0xFF, w >> 40, state, rx)


# function code -> (decoder, group)
_DECODERS = {
    Function.ESTOP: (_dec_estop, 0),
    Function.SERVO_CMD_0: (_dec_command, 0),
    Function.SERVO_CMD_1: (_dec_command, 1),
    Function.SERVO_CMD_2: (_dec_command, 2),
    Function.FEEDBACK_0: (_dec_feedback, 0),
    Function.FEEDBACK_1: (_dec_feedback, 1),
    Function.FEEDBACK_2: (_dec_feedback, 2),
    Function.BODY_STATE: (_dec_body, 0),
    Function.STATUS_CONTROLLER: (_dec_controller, 0),
    Function.STATUS_PLANT: (_dec_plant, 0),
    Function.STATUS_SUPERVISOR: (_dec_counter_status(SupervisorStatusFrame), 0),
    Function.STATUS_BRIDGE: (_dec_counter_status(BridgeStatusFrame), 0),
    Function.TICK_TIMING: (_dec_tick_timing, 0),
    Function.GAIT_SET: (_dec_gait_set, 0),
}
_DECODERS = {int(k): v for k, v in _DECODERS.items()}


_SEQ_BITS = {int(f): 26 for f in (Function.SERVO_CMD_0, Function.SERVO_CMD_1, Function.SERVO_CMD_2,
                                   Function.FEEDBACK_0, Function.FEEDBACK_1, Function.FEEDBACK_2)}
_SEQ_BITS[int(Function.BODY_STATE)] = 50


def seq_of(raw: RawFrame) -> int | None:
    """The command seq a servo command, feedback or body-state frame carries (None for other frames or a
    frame too short to carry it), without decoding the rest."""
    shift = _SEQ_BITS.get(raw.can_id >> 4)
    if shift is None or len(raw.data) != 8:
        return None
    return (int.from_bytes(raw.data, "little") >> shift) & (SEQ_MOD - 1)


def decode(raw: RawFrame, limits: Limits | None = None, robot_id: int | None = None) -> Frame:
    """Typed frame of raw bytes; raises a FrameError subclass (see the module docstring) when invalid.

    `robot_id` given: frames of other robots raise ForeignRobotError. `limits` given: an enabled
    servo's pulse outside its (min_us, max_us) raises PulseLimitError.
    """
    can_id = raw.can_id
    if not isinstance(can_id, int) or not 0 <= can_id <= MAX_STD_ID:
        raise UnknownIdError(f"identifier {can_id!r} is not an 11-bit identifier")
    robot = can_id & 0xF
    entry = _DECODERS.get(can_id >> 4)
    if entry is None:
        raise UnknownIdError(f"unknown function code 0x{can_id >> 4:02X}", can_id)
    if robot == 0:
        raise UnknownIdError("robot id 0 is not a robot (1..15)", can_id)
    if robot_id is not None and robot != robot_id:
        raise ForeignRobotError(f"frame of robot {robot}, this node is robot {robot_id}", can_id)
    data = raw.data
    if len(data) != DLC:
        raise FrameLengthError(f"{len(data)} data bytes, RedBot frames have {DLC}", can_id)
    fn, g = entry
    return fn(robot, g, int.from_bytes(data, "little"), can_id, limits, raw.timestamp_ns)


class Decoder:
    """Receiving side: decodes, counts and drops bad frames, never raises for bad input.

    counters: 'ok' and one key per FrameError kind ('length', 'unknown_id', 'foreign_robot',
    'pulse_limit', 'range'); `last_error` keeps the most recent rejection for a log line.
    """

    def __init__(self, robot_id: int | None = None, limits: Limits | None = None):
        self.robot_id = robot_id
        self.limits = limits_from_servos(limits) if limits is not None and hasattr(limits[0], "min_us") else (
            tuple((float(lo), float(hi)) for lo, hi in limits) if limits is not None else None)
        self.counters: dict[str, int] = {"ok": 0, **{e.kind: 0 for e in ERROR_TYPES}}
        self.last_error: FrameError | None = None

    def decode(self, raw: RawFrame) -> Frame | None:
        try:
            frame = decode(raw, self.limits, self.robot_id)
        except FrameError as e:
            self.counters[e.kind] += 1
            self.last_error = e
            return None
        self.counters["ok"] += 1
        return frame

    @property
    def rejected(self) -> int:
        """Frames rejected for being malformed or out of limits (frames of other robots excluded)."""
        return sum(v for k, v in self.counters.items() if k not in ("ok", "foreign_robot"))


# ---------------------------------------------------------------------------------------------
# names (the DBC's), for tools and tests

MESSAGE_NAMES = {int(f): f.name for f in Function}


def frame_function(frame: Frame) -> Function:
    if isinstance(frame, ServoCommandFrame):
        return Function(Function.SERVO_CMD_0 + frame.group)
    if isinstance(frame, FeedbackFrame):
        return Function(Function.FEEDBACK_0 + frame.group)
    return _FUNCTION_OF[type(frame)]


_FUNCTION_OF = {
    EStopFrame: Function.ESTOP, BodyStateFrame: Function.BODY_STATE,
    ControllerStatusFrame: Function.STATUS_CONTROLLER, PlantStatusFrame: Function.STATUS_PLANT,
    SupervisorStatusFrame: Function.STATUS_SUPERVISOR, BridgeStatusFrame: Function.STATUS_BRIDGE,
    TickTimingFrame: Function.TICK_TIMING, GaitSetFrame: Function.GAIT_SET,
}


def frame_id(frame: Frame) -> int:
    return (int(frame_function(frame)) << 4) | frame.robot_id


def message_name(can_id: int) -> str:
    """DBC message name of an identifier, e.g. 'SERVO_CMD_0'; 'UNKNOWN_0x7F1' when not ours."""
    return MESSAGE_NAMES.get(can_id >> 4, f"UNKNOWN_0x{can_id:03X}")


def signals(frame: Frame) -> dict[str, int | float]:
    """The frame's signal values under the DBC's signal names (enums and flags as ints)."""
    if isinstance(frame, ServoCommandFrame):
        a, b = 2 * frame.group, 2 * frame.group + 1
        return {f"pulse{a}_us": int(frame.pulse_us[0]), f"enable{a}": int(frame.enabled[0]),
                f"pulse{b}_us": int(frame.pulse_us[1]), f"enable{b}": int(frame.enabled[1]),
                "seq": frame.seq, "stamp_us": frame.stamp_us}
    if isinstance(frame, FeedbackFrame):
        a, b = 2 * frame.group, 2 * frame.group + 1
        return {f"angle{a}_deg": frame.angle_deg[0], f"angle{b}_deg": frame.angle_deg[1],
                "contact_left": int(frame.contact_left), "contact_right": int(frame.contact_right),
                "seq": frame.seq, "stamp_us": frame.stamp_us}
    if isinstance(frame, TickTimingFrame):
        out = {f"lateness{k}_us": int(v) for k, v in enumerate(frame.lateness_us)}
        out["seq"] = frame.seq
        return out
    out = {}
    for name in frame.__slots__:
        if name in ("robot_id", "rx_ns"):
            continue
        v = getattr(frame, name)
        out[name] = v if isinstance(v, float) else int(v)
    return out


def describe(frame: Frame) -> str:
    """One line with names: 'SERVO_CMD_0 robot=1 pulse0_us=1500 enable0=1 ...', enums by name."""
    parts = []
    for k, v in signals(frame).items():
        attr = getattr(frame, k, None)
        if isinstance(attr, IntEnum):
            parts.append(f"{k}={attr.name}")
        else:
            parts.append(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}")
    return f"{frame_function(frame).name} robot={frame.robot_id} " + " ".join(parts)


def dbc_path():
    """The package's DBC (for robot id 1) as an importlib.resources Traversable."""
    return resources.files("bus").joinpath("redbot.dbc")


_BO_LINE = re.compile(r"^(BO_ )(\d+)", re.M)
_REF = re.compile(r"^((?:CM_ (?:BO_|SG_)|BA_ \"\w+\" (?:BO_|SG_)|VAL_|SIG_VALTYPE_) )(\d+)", re.M)


def dbc_text(robot_id: int = 1) -> str:
    """The DBC text with every identifier moved to robot_id (the file is written for robot 1)."""
    if not 1 <= robot_id <= MAX_ROBOT_ID:
        raise ValueError(f"robot_id {robot_id} must be in 1..{MAX_ROBOT_ID}")
    text = dbc_path().read_text()
    if robot_id == 1:
        return text

    def shift(m: re.Match) -> str:
        return m.group(1) + str((int(m.group(2)) & ~0xF) | robot_id)

    return _REF.sub(shift, _BO_LINE.sub(shift, text))
