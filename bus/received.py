"""What a receiver assembles from a vector's frames, computed from the values without the bytes.

The in-process loop (walk.closedloop, lock step) hands the plant the `Command` and the controller the
`Feedback` and `BodyStateFrame` their decoders and assemblers would build from the frames of
bus.codec.encode_command / encode_feedback / encode: the same rounding (round(value / scale), decoded as
raw * scale), the same wire widths of seq and stamp, the same pulse-limit rejection. Values the plain
arithmetic does not cover (non-finite, out of range, a bad robot id or servo count, a non-integer pulse)
go through the frames themselves, so an error is the one the sender or receiver raises.

    received_command(robot_id, pulses_us, enabled, seq, stamp_us, limits=None) -> Command | None
        None: a frame the receiving Decoder (with `limits`) would reject, so the command never completes
    received_feedback(robot_id, angles_rad, contact_left, contact_right, seq, stamp_us=None) -> Feedback
    received_body(frame) -> BodyStateFrame
"""
from __future__ import annotations

import math
from typing import Sequence

from .codec import (
    ANGLE_RAW_MAX,
    ANGLE_SCALE,
    PITCH_RAW_MAX,
    PITCH_SCALE,
    Decoder,
    decode,
    encode,
    encode_command,
    encode_feedback,
)
from .frames import (
    MAX_SERVOS,
    SEQ_MOD,
    STAMP_MOD,
    BodyStateFrame,
    Command,
    CommandAssembler,
    Feedback,
    FeedbackAssembler,
    stamp_us_now,
)
from .ids import MAX_ROBOT_ID

_PULSE_MAX = 4095


def _robot_ok(robot_id) -> bool:
    return type(robot_id) is int and 1 <= robot_id <= MAX_ROBOT_ID


def _plain(robot_id, n: int) -> bool:
    return _robot_ok(robot_id) and 1 <= n <= MAX_SERVOS


def _assembled(raws, assembler, decoder: Decoder):
    out = None
    for raw in raws:
        frame = decoder.decode(raw)
        if frame is None:
            return None
        out = assembler.add(frame)
    return out


def received_command(robot_id: int, pulses_us: Sequence[float], enabled: Sequence[bool], seq: int, stamp_us: int,
                     limits: Sequence[tuple[float, float]] | None = None) -> Command | None:
    """The Command a CommandAssembler builds from encode_command(robot_id, pulses_us, enabled, seq, stamp_us)'s
    frames decoded with `limits` (per-servo (min_us, max_us)); None when a frame would be rejected."""
    n = len(pulses_us)
    try:
        pul = [int(round(p)) for p in pulses_us]
    except (ValueError, OverflowError, TypeError):
        pul = None
    en = list(map(bool, enabled))
    plain = (pul is not None and _plain(robot_id, n) and len(en) == n and type(stamp_us) is int
             and 0 <= min(pul) and max(pul) <= _PULSE_MAX)
    if plain and limits is not None:
        plain = len(limits) >= n
        for p, e, (lo, hi) in zip(pul, en, limits):
            if e and not lo <= p <= hi:
                plain = False
    if not plain:
        return _assembled(encode_command(robot_id, pulses_us, enabled, seq, stamp_us), CommandAssembler(n),
                          Decoder(robot_id=robot_id, limits=limits))
    return Command(robot_id, seq % SEQ_MOD, stamp_us % STAMP_MOD, tuple(pul), tuple(en))


def received_feedback(robot_id: int, angles_rad: Sequence[float], contact_left: bool, contact_right: bool,
                      seq: int, stamp_us: int | None = None) -> Feedback:
    """The Feedback a FeedbackAssembler builds from encode_feedback(...)'s frames (angles on the 0.1 deg grid)."""
    stamp = stamp_us_now() if stamp_us is None else stamp_us
    n = len(angles_rad)
    try:   # frames.feedback_frames puts each angle on the grid, the encoder takes its raw integer
        raw = [round(round(math.degrees(a) / 0.1) * 0.1 / ANGLE_SCALE) for a in angles_rad]
    except (ValueError, OverflowError, TypeError):
        raw = None
    if (raw is None or not _plain(robot_id, n) or type(stamp) is not int
            or not -ANGLE_RAW_MAX <= min(raw) or not max(raw) <= ANGLE_RAW_MAX):
        return _assembled(encode_feedback(robot_id, angles_rad, contact_left, contact_right, seq, stamp),
                          FeedbackAssembler(n), Decoder(robot_id=robot_id))
    return Feedback(robot_id, seq % SEQ_MOD, stamp % STAMP_MOD, tuple([r * ANGLE_SCALE for r in raw]),
                    bool(contact_left), bool(contact_right))


def received_body(frame: BodyStateFrame) -> BodyStateFrame:
    """The BodyStateFrame the decoder makes of encode(frame) (pitch on the 0.01 deg grid)."""
    p = frame.pitch_deg
    raw = round(p / PITCH_SCALE) if type(p) is float and math.isfinite(p) and abs(p) <= 180.0 else None
    if (raw is None or not -PITCH_RAW_MAX <= raw <= PITCH_RAW_MAX or not _robot_ok(frame.robot_id)
            or type(frame.height_mm) is not int or not 0 <= frame.height_mm <= 4095
            or type(frame.x_mm) is not int or not -(1 << 19) <= frame.x_mm < (1 << 19)
            or type(frame.seq) is not int or not 0 <= frame.seq < SEQ_MOD
            or type(frame.contact_left) is not bool or type(frame.contact_right) is not bool):
        return decode(encode(frame))
    return BodyStateFrame(frame.robot_id, frame.height_mm, raw * PITCH_SCALE, frame.x_mm, frame.contact_left,
                          frame.contact_right, frame.seq)
