"""Unit tests of the RedBot frame codec: layout, each error type, the Decoder, helpers, assemblers."""
from __future__ import annotations

import math

import pytest

from bus import codec
from bus.codec import (
    Decoder,
    ForeignRobotError,
    FrameError,
    FrameLengthError,
    NonFiniteError,
    PulseLimitError,
    SignalRangeError,
    UnknownIdError,
    decode,
    encode,
    encode_command,
    encode_feedback,
    limits_from_servos,
)
from bus.frames import (
    SEQ_MOD,
    STAMP_MOD,
    BodyStateFrame,
    BridgeStatusFrame,
    CommandAssembler,
    ControllerStatusFrame,
    EStopFrame,
    EStopReason,
    FeedbackAssembler,
    FeedbackFrame,
    PlantStatusFrame,
    ProcessState,
    ServoCommandFrame,
    SupervisorStatusFrame,
    WatchdogState,
    command_frames,
    latency_ns,
    seq_diff,
    seq_gap,
    stamp_us_from_ns,
    unwrap,
)
from bus.ids import Function, make_id
from bus.raw import RawFrame
from common.config import load_config

LIMITS = limits_from_servos(load_config().servos)  # RedBot: 4 servos, 700..2300 us


def cmd(**kw) -> ServoCommandFrame:
    base = dict(robot_id=1, group=0, pulse_us=(1500, 1500), enabled=(True, True), seq=1, stamp_us=2)
    return ServoCommandFrame(**{**base, **kw})


# ---- layout -----------------------------------------------------------------------------------

def test_command_bits_are_where_the_docs_say():
    raw = encode(ServoCommandFrame(2, 1, (0x123, 0xABC), (True, False), 0x2BCD, 0x345678))
    assert raw.can_id == make_id(Function.SERVO_CMD_1, 2) == 0x022
    w = int.from_bytes(raw.data, "little")
    assert w & 0xFFF == 0x123 and (w >> 12) & 1 == 1
    assert (w >> 13) & 0xFFF == 0xABC and (w >> 25) & 1 == 0
    assert (w >> 26) & 0x3FFF == 0x2BCD and w >> 40 == 0x345678


def test_feedback_angles_are_signed_tenths_of_a_degree():
    raw = encode(FeedbackFrame(1, 0, (-0.1, 180.0), True, False, 7, 9))
    w = int.from_bytes(raw.data, "little")
    assert w & 0xFFF == 0xFFF            # -1 in 12-bit two's complement
    assert (w >> 12) & 0xFFF == 1800
    assert (w >> 24) & 3 == 0b01
    assert decode(raw).angle_deg == (-0.1, 180.0)


def test_body_state_negative_position_round_trips():
    f = BodyStateFrame(3, 412, -12.34, -524288, False, True, 16383)
    assert decode(encode(f)) == f


def test_every_frame_type_round_trips_and_has_eight_bytes():
    frames = [
        EStopFrame(1, True, EStopReason.WATCHDOG, 0x12, 5, 6),
        cmd(), FeedbackFrame(1, 2, (1.5, -2.5), False, True, 3, 4),
        BodyStateFrame(1, 300, 1.25, 1234, True, True, 9),
        ControllerStatusFrame(1, ProcessState.RUNNING, 3, 250, 2**32 - 1),
        PlantStatusFrame(1, ProcessState.SAFE, WatchdogState.TRIPPED, 2, 17, 123456),
        SupervisorStatusFrame(1, ProcessState.RUNNING, 1, 2, 3),
        BridgeStatusFrame(1, ProcessState.STOPPING, 4, 5, 6),
    ]
    for f in frames:
        raw = encode(f)
        assert len(raw.data) == 8
        assert codec.frame_id(f) == raw.can_id
        assert decode(raw) == f


def test_rx_time_is_carried_but_not_compared():
    raw = encode(cmd())
    got = decode(RawFrame(raw.can_id, raw.data, timestamp_ns=42))
    assert got.rx_ns == 42 and got == cmd()


def test_unknown_estop_reason_still_decodes():
    w = 1 | (100 << 1)  # engage with a reason code this version does not know
    f = decode(RawFrame(make_id(Function.ESTOP, 1), w.to_bytes(8, "little")))
    assert f.engage is True and f.reason == 100


# ---- each error type -----------------------------------------------------------------------------

@pytest.mark.parametrize("n", [0, 1, 7])
def test_wrong_length(n):
    with pytest.raises(FrameLengthError):
        decode(RawFrame(0x011, bytes(n)))


@pytest.mark.parametrize("can_id", [0x041, 0x7F1, 0x010, 0x800, -1])
def test_unknown_identifier(can_id):
    with pytest.raises(UnknownIdError) as e:
        decode(RawFrame(can_id, bytes(8)))
    assert type(e.value) is UnknownIdError


def test_foreign_robot_only_with_a_filter():
    raw = encode(cmd(robot_id=2))
    assert decode(raw).robot_id == 2
    with pytest.raises(ForeignRobotError):
        decode(raw, robot_id=1)


def test_pulse_outside_servo_limits_on_decode_and_encode():
    raw = encode(cmd(pulse_us=(1500, 2301)))
    with pytest.raises(PulseLimitError, match="pulse1_us = 2301"):
        decode(raw, limits=LIMITS)
    with pytest.raises(PulseLimitError):
        encode(cmd(pulse_us=(699, 1500)), limits=LIMITS)


def test_limits_ignore_limp_servos_but_not_unconfigured_enabled_ones():
    limp = cmd(pulse_us=(0, 1500), enabled=(False, True))
    assert decode(encode(limp), limits=LIMITS) == limp
    ankle = cmd(group=2)  # servos 4-5 do not exist on the 4-servo RedBot
    with pytest.raises(PulseLimitError, match="not configured"):
        decode(encode(ankle), limits=LIMITS)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_on_encode(bad):
    with pytest.raises(NonFiniteError):
        encode(FeedbackFrame(1, 0, (bad, 0.0), False, False, 0, 0))
    with pytest.raises(NonFiniteError):
        encode(cmd(pulse_us=(bad, 1500)))
    with pytest.raises(NonFiniteError):
        encode_command(1, [1500, bad], True, 0, 0)


@pytest.mark.parametrize("frame", [
    cmd(pulse_us=(4096, 1500)), cmd(seq=SEQ_MOD), cmd(stamp_us=STAMP_MOD), cmd(pulse_us=(1500.5, 1500)),
    FeedbackFrame(1, 0, (180.06, 0.0), False, False, 0, 0),
    BodyStateFrame(1, 4096, 0.0, 0, False, False, 0), BodyStateFrame(1, 0, 0.0, 1 << 19, False, False, 0),
    ControllerStatusFrame(1, 9, 0, 0, 0), PlantStatusFrame(1, 1, 3, 0, 0, 0),
    ControllerStatusFrame(1, 1, 4096, 0, 0), EStopFrame(1, True, reason=128),
])
def test_value_out_of_signal_range_on_encode(frame):
    with pytest.raises(SignalRangeError):
        encode(frame)


def test_value_out_of_signal_range_on_decode():
    angle = (1801).to_bytes(8, "little")           # 180.1 deg: representable, out of range
    with pytest.raises(SignalRangeError):
        decode(RawFrame(make_id(Function.FEEDBACK_0, 1), angle))
    pitch = (18001).to_bytes(8, "little")
    with pytest.raises(SignalRangeError):
        decode(RawFrame(make_id(Function.BODY_STATE, 1), pitch))
    state = (7).to_bytes(8, "little")
    with pytest.raises(SignalRangeError):
        decode(RawFrame(make_id(Function.STATUS_CONTROLLER, 1), state))


def test_bad_robot_id_or_group_on_encode():
    with pytest.raises(UnknownIdError):
        encode(cmd(robot_id=0))
    with pytest.raises(UnknownIdError):
        encode(cmd(group=3))


def test_error_types_are_distinct_frame_errors():
    kinds = {e.kind for e in codec.ERROR_TYPES}
    assert len(kinds) == len(codec.ERROR_TYPES)
    assert all(issubclass(e, FrameError) and issubclass(e, ValueError) for e in codec.ERROR_TYPES)


def test_error_message_names_identifier_and_field():
    with pytest.raises(PulseLimitError) as e:
        decode(encode(cmd(pulse_us=(2500, 1500))), limits=LIMITS)
    assert "0x011" in str(e.value) and "pulse0_us" in str(e.value) and e.value.can_id == 0x011


# ---- Decoder -------------------------------------------------------------------------------------

def test_decoder_counts_each_reject_and_never_raises():
    dec = Decoder(robot_id=1, limits=LIMITS)
    good = encode(cmd())
    inputs = [good, RawFrame(0x011, b"\x00"), RawFrame(0x7F1, bytes(8)), encode(cmd(robot_id=2)),
              encode(cmd(pulse_us=(3000, 1500))), RawFrame(make_id(Function.FEEDBACK_0, 1), (1801).to_bytes(8, "little")),
              good]
    out = [dec.decode(r) for r in inputs]
    assert out[0] == cmd() and out[-1] == cmd() and out[1:-1] == [None] * 5
    assert dec.counters == {"ok": 2, "length": 1, "unknown_id": 1, "foreign_robot": 1, "pulse_limit": 1,
                            "non_finite": 0, "range": 1}
    assert dec.rejected == 4  # other robots' frames are not errors on a shared bus
    assert isinstance(dec.last_error, SignalRangeError)


# ---- whole vectors and assemblers ----------------------------------------------------------------

def test_encode_command_rounds_wraps_and_pads():
    raws = encode_command(1, [1500.4, 1600.6, 700, 2300, 1000], [True] * 5, seq=SEQ_MOD + 5, stamp_us=STAMP_MOD + 7)
    fs = [decode(r) for r in raws]
    assert [f.group for f in fs] == [0, 1, 2]
    assert fs[0].pulse_us == (1500, 1601) and fs[2].pulse_us == (1000, 0) and fs[2].enabled == (True, False)
    assert {f.seq for f in fs} == {5} and {f.stamp_us for f in fs} == {7}


def test_encode_command_checks_limits():
    with pytest.raises(PulseLimitError):
        encode_command(1, [1500, 1500, 1500, 2400], True, 0, 0, limits=LIMITS)


def test_encode_feedback_takes_radians():
    fs = [decode(r) for r in encode_feedback(1, [math.radians(10.04), -math.pi / 2, 0.0, 1.0], True, False, 3, 4)]
    assert fs[0].angle_deg == (10.0, -90.0)
    assert fs[1].angle_deg[1] == pytest.approx(57.3)


def test_command_assembler_any_order_and_stale():
    asm = CommandAssembler(n_servos=4)
    a0, a1 = command_frames(1, [1000, 1100, 1200, 1300], [True, True, False, True], seq=10, stamp_us=5)
    b0, b1 = command_frames(1, [1400, 1500, 1600, 1700], True, seq=11, stamp_us=6)
    assert asm.add(a1) is None
    got = asm.add(a0)
    assert got.pulse_us == (1000, 1100, 1200, 1300) and got.enabled == (True, True, False, True) and got.seq == 10
    assert asm.add(a0) is None and asm.counters["repeat"] == 1 and asm.counters["stale"] == 0   # a copy of seq 10
    assert asm.add(b0) is None and asm.add(b1).seq == 11
    assert asm.add(a1) is None and asm.counters["stale"] == 1 and asm.counters["repeat"] == 1  # seq 10, now late


def test_command_assembler_counts_incomplete_when_newer_completes():
    asm = CommandAssembler(n_servos=4)
    lost = command_frames(1, [1500] * 4, True, seq=SEQ_MOD - 1, stamp_us=0)  # seq wraps to 0 next
    nxt = command_frames(1, [1500] * 4, True, seq=0, stamp_us=0)
    asm.add(lost[0])
    asm.add(nxt[0])
    assert asm.add(nxt[1]).seq == 0
    assert asm.counters["incomplete"] == 1 and asm.pending == 0
    assert asm.add(lost[1]) is None and asm.counters["stale"] == 1


def test_assembler_extra_group_and_feedback_contacts():
    asm = FeedbackAssembler(n_servos=4)
    f2 = FeedbackFrame(1, 2, (0.0, 0.0), True, True, 1, 1)
    assert asm.add(f2) is None and asm.counters["extra"] == 1
    fa = FeedbackFrame(1, 0, (1.0, 2.0), True, False, 1, 1, rx_ns=10)
    fb = FeedbackFrame(1, 1, (3.0, 4.0), True, False, 1, 1, rx_ns=20)
    asm.add(fb)
    v = asm.add(fa)
    assert v.angle_deg == (1.0, 2.0, 3.0, 4.0) and v.contact_left and not v.contact_right and v.rx_ns == 20
    assert v.angles_rad[3] == pytest.approx(math.radians(4.0))


# ---- modular arithmetic --------------------------------------------------------------------------

def test_seq_diff_and_gap_across_wrap():
    assert seq_diff(2, SEQ_MOD - 3) == 5
    assert seq_diff(SEQ_MOD - 3, 2) == -5
    assert seq_gap(SEQ_MOD - 1, 0) == 0
    assert seq_gap(SEQ_MOD - 1, 2) == 2
    assert seq_gap(5, 5) == -1


def test_latency_across_stamp_wrap():
    sent_ns = STAMP_MOD * 1000 * 3 - 400_000          # 0.4 ms before a wrap
    stamp = stamp_us_from_ns(sent_ns)
    assert stamp == STAMP_MOD - 400
    assert latency_ns(stamp, sent_ns + 1_250_000) == 1_250_000  # arrives 0.85 ms after the wrap
    assert latency_ns(stamp_us_from_ns(sent_ns + 999), sent_ns + 1_250_000) == 1_250_000
    assert latency_ns(stamp, sent_ns - 2000) == -2000  # arrival "before" sending: clocks differ


def test_unwrap_counter():
    assert unwrap(65530, 4, 16) == 65540
    assert unwrap(65540, 65535, 16) == 65535
    assert unwrap(10, 10, 32) == 10


# ---- DBC text for other robots and describe ------------------------------------------------------

def test_dbc_text_moves_identifiers_to_the_robot():
    text = codec.dbc_text(5)
    assert "BO_ 21 SERVO_CMD_0" in text and "CM_ SG_ 21 pulse0_us" in text and "VAL_ 21 enable0" in text
    with pytest.raises(ValueError):
        codec.dbc_text(16)


def test_describe_names_signals():
    line = codec.describe(cmd())
    assert line.startswith("SERVO_CMD_0 robot=1 pulse0_us=1500 enable0=1")
    assert codec.message_name(0x7F1) == "UNKNOWN_0x7F1"


def test_assembler_evicts_oldest_partial_beyond_max_pending():
    asm = CommandAssembler(n_servos=4, max_pending=2)
    vs = [command_frames(1, [1500] * 4, True, seq=s, stamp_us=0) for s in (1, 2, 3)]
    for v in vs:
        assert asm.add(v[0]) is None
    assert asm.pending == 2 and asm.counters["incomplete"] == 1
    assert asm.add(vs[0][1]) is None and asm.counters["stale"] == 1  # seq 1 was given up
    assert asm.add(vs[2][1]).seq == 3
    assert asm.counters["incomplete"] == 2  # seq 2, overtaken by 3


def test_encode_command_servo_count_and_flags_problems_are_frame_errors():
    with pytest.raises(SignalRangeError, match="n_servos 7"):
        encode_command(1, [1500] * 7, True, 0, 0)
    with pytest.raises(SignalRangeError, match="enable flags"):
        encode_command(1, [1500] * 4, [True] * 3, 0, 0)
    with pytest.raises(UnknownIdError):
        encode_command(0, [1500] * 4, True, 0, 0)


def test_limits_may_be_the_config_servos_themselves():
    servos = load_config(overrides=["servos=[{name='a', min_us=1000, max_us=2000}, {name='b'}]"]).servos
    dec = Decoder(limits=servos)
    assert dec.decode(encode(cmd(pulse_us=(1000, 2300)))) is not None
    assert dec.decode(encode(cmd(pulse_us=(999, 1500)))) is None and dec.counters["pulse_limit"] == 1


@pytest.mark.parametrize("frame", [
    FeedbackFrame(1, 0, ("1.5", 0.0), False, False, 0, 0), cmd(pulse_us=("1500", 1500)), cmd(pulse_us=(1500,)),
    cmd(seq=None),
])
def test_wrong_types_on_encode_are_range_errors(frame):
    with pytest.raises(SignalRangeError):
        encode(frame)


def test_assembler_gives_up_a_late_newcomer_older_than_all_pending():
    asm = CommandAssembler(n_servos=4, max_pending=2)
    vs = {s: command_frames(1, [1500] * 4, True, seq=s, stamp_us=0) for s in (5, 6, 7)}
    asm.add(vs[6][0])
    asm.add(vs[7][0])
    assert asm.add(vs[5][0]) is None and asm.pending == 2 and asm.counters["incomplete"] == 1
    assert asm.add(vs[5][1]) is None and asm.counters["stale"] == 1
    assert asm.add(vs[6][1]).seq == 6


def test_assembler_resyncs_when_the_sender_restarts():
    asm = CommandAssembler(n_servos=2)
    assert asm.add(command_frames(1, [1500, 1500], True, seq=5000, stamp_us=0)[0]).seq == 5000
    assert asm.add(command_frames(1, [1500, 1500], True, seq=4990, stamp_us=0)[0]) is None  # late: stale
    restarted = asm.add(command_frames(1, [1600, 1600], True, seq=0, stamp_us=0)[0])
    assert restarted.seq == 0 and restarted.pulse_us == (1600, 1600)
    assert asm.counters["stale"] == 1 and asm.counters["resync"] == 1


def test_describe_prints_enums_by_name_and_floats_short():
    st = decode(encode(PlantStatusFrame(1, ProcessState.SAFE, WatchdogState.TRIPPED, 2, 0, 10)))
    assert "state=SAFE watchdog=TRIPPED watchdog_events=2" in codec.describe(st)
    fb = decode(encode(FeedbackFrame(1, 1, (57.3, -0.1), False, False, 0, 0)))
    assert "angle2_deg=57.3 angle3_deg=-0.1" in codec.describe(fb)
