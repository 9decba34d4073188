"""TICK_TIMING and GAIT_SET: round trips, batching and saturation, bad values, and agreement with the DBC (cantools)."""
from __future__ import annotations

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus import codec
from bus.codec import Decoder, NonFiniteError, SignalRangeError, UnknownIdError, decode, encode
from bus.frames import (
    TIMING_LATENESS_MAX_US,
    TIMING_TICKS,
    GaitSetFrame,
    GaitSetState,
    TickTimingBatcher,
    TickTimingFrame,
    lateness_us_wire,
    unwrap,
)
from bus.ids import TOPIC, Function, make_id, topic_of
from bus.raw import RawFrame
from bus.transport import ALL_TOPICS, ROLE_TOPICS, functions_of
from bus.transports.zenoh import frame_key

DB = cantools.database.load_string(codec.dbc_text(1), database_format="dbc")
lat = st.integers(0, TIMING_LATENESS_MAX_US)
timing = st.builds(TickTimingFrame, st.integers(1, 15), st.tuples(lat, lat, lat, lat), st.integers(0, 255))
gait = st.builds(GaitSetFrame, st.integers(1, 15), st.integers(0, 65535).map(lambda r: r * 0.001),
                 st.integers(0, 3600).map(lambda r: r * 0.1), st.integers(0, 255), st.integers(0, 2**24 - 1),
                 st.sampled_from(list(GaitSetState)))


@settings(max_examples=300)
@given(st.one_of(timing, gait))
def test_round_trip_and_cantools_agree(frame):
    raw = encode(frame)
    assert raw.can_id >> 4 == codec.frame_function(frame)
    back = decode(raw)
    assert back == frame and encode(back) == raw
    one = type(frame)(**{**{k: getattr(frame, k) for k in frame.__slots__ if k != "rx_ns"}, "robot_id": 1})
    msg = DB.get_message_by_name(codec.frame_function(frame).name)
    assert msg.encode(codec.signals(one), strict=True) == encode(one).data
    assert msg.decode(encode(one).data, decode_choices=False) == codec.signals(one)


def test_layout_bits():
    raw = encode(TickTimingFrame(3, (1, 2, 16383, 0), 200))
    w = int.from_bytes(raw.data, "little")
    assert raw.can_id == make_id(Function.TICK_TIMING, 3) == 0x143
    assert (w & 0x3FFF, (w >> 14) & 0x3FFF, (w >> 28) & 0x3FFF, (w >> 42) & 0x3FFF, w >> 56) == (1, 2, 16383, 0, 200)
    raw = encode(GaitSetFrame(1, 2.0, 45.0, 7, 123456, GaitSetState.SWAPPED))
    w = int.from_bytes(raw.data, "little")
    assert raw.can_id == 0x181
    assert (w & 0xFFFF, (w >> 16) & 0xFFF, (w >> 28) & 0xF, (w >> 32) & 0xFF, w >> 40) == (2000, 450, 3, 7, 123456)


def test_gait_set_rounds_to_grid_and_defaults_to_a_request():
    f = decode(encode(GaitSetFrame(1, 1.23456, 44.96, 1, 0)))
    assert f.freq_hz == pytest.approx(1.235) and f.phase_deg == pytest.approx(45.0)
    assert f.state is GaitSetState.REQUEST
    assert "GAIT_SET robot=1 freq_hz=1.235" in codec.describe(f) and "state=REQUEST" in codec.describe(f)


@pytest.mark.parametrize("frame, error, name", [
    (GaitSetFrame(1, -0.1, 45.0, 0, 0), SignalRangeError, "freq_hz"),
    (GaitSetFrame(1, 65.6, 45.0, 0, 0), SignalRangeError, "freq_hz"),
    (GaitSetFrame(1, float("nan"), 45.0, 0, 0), NonFiniteError, "freq_hz"),
    (GaitSetFrame(1, 1.0, 360.1, 0, 0), SignalRangeError, "phase_deg"),
    (GaitSetFrame(1, 1.0, "45", 0, 0), SignalRangeError, "phase_deg"),
    (GaitSetFrame(1, 1.0, 45.0, 256, 0), SignalRangeError, "request_id"),
    (GaitSetFrame(1, 1.0, 45.0, 0, 2**24), SignalRangeError, "stamp_us"),
    (GaitSetFrame(1, 1.0, 45.0, 0, 0, 9), SignalRangeError, "state"),
    (GaitSetFrame(0, 1.0, 45.0, 0, 0), UnknownIdError, "robot_id"),
    (TickTimingFrame(1, (0, 0, 0, 16384), 0), SignalRangeError, "lateness3_us"),
    (TickTimingFrame(1, (0, -1, 0, 0), 0), SignalRangeError, "lateness1_us"),
    (TickTimingFrame(1, (0, 0, 0), 0), SignalRangeError, "lateness_us"),
    (TickTimingFrame(1, (0, 0, 0, 0), 256), SignalRangeError, "seq"),
])
def test_encode_names_the_bad_field(frame, error, name):
    with pytest.raises(error, match=name):
        encode(frame)


def test_decoder_rejects_bad_gait_set_bytes_and_counts_them():
    dec = Decoder(robot_id=1)
    can_id = make_id(Function.GAIT_SET, 1)
    bad_phase = (3601 << 16).to_bytes(8, "little")
    bad_state = (5 << 28).to_bytes(8, "little")
    assert dec.decode(RawFrame(can_id, bad_phase)) is None
    assert dec.decode(RawFrame(can_id, bad_state)) is None
    assert dec.decode(RawFrame(can_id, bytes(7))) is None
    assert dec.decode(RawFrame(make_id(Function.TICK_TIMING, 2), bytes(8))) is None
    assert dec.counters["range"] == 2 and dec.counters["length"] == 1 and dec.counters["foreign_robot"] == 1
    assert isinstance(dec.decode(RawFrame(can_id, (1000 | 450 << 16).to_bytes(8, "little"))), GaitSetFrame)


def test_lateness_saturates_and_early_is_zero():
    assert lateness_us_wire(-5_000) == 0
    assert lateness_us_wire(1_999) == 1
    assert lateness_us_wire(16_383_999) == 16383
    assert lateness_us_wire(10**12) == TIMING_LATENESS_MAX_US


def test_batcher_emits_every_fourth_tick_with_a_wrapping_batch_seq():
    b = TickTimingBatcher(robot_id=2)
    frames = []
    for k in range(TIMING_TICKS * 300):
        f = b.add(k * 1000)  # tick k is k us late
        assert (f is None) == ((k + 1) % TIMING_TICKS != 0)
        if f is not None:
            frames.append(f)
    assert len(frames) == 300 and frames[255].seq == 255 and frames[256].seq == 0
    full = 0
    for f in frames:  # a receiver recovers every tick's number and lateness from the wrapped seq
        full = unwrap(full, f.seq, 8)
        first_tick = TIMING_TICKS * full
        assert list(f.lateness_us) == [min(t, 16383) for t in range(first_tick, first_tick + TIMING_TICKS)]
    assert decode(encode(frames[-1])) == frames[-1]


def test_topics_keys_and_role_subscriptions():
    assert TOPIC[Function.TICK_TIMING] == "status" and TOPIC[Function.GAIT_SET] == "gait/set"
    assert "gait/set" in ALL_TOPICS and functions_of(["gait/set"]) == [Function.GAIT_SET]
    assert topic_of(make_id(Function.GAIT_SET, 4)) == "gait/set"
    assert frame_key(make_id(Function.GAIT_SET, 4)) == "redbot/4/gait/set"
    assert frame_key(make_id(Function.TICK_TIMING, 1)) == "redbot/1/status"
    assert "gait/set" in ROLE_TOPICS["controller"] and "gait/set" not in ROLE_TOPICS["plant"]
