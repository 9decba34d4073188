"""The DBC and the codec agree: cantools loads bus/redbot.dbc, encodes the same bytes and decodes the same values."""
from __future__ import annotations

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_codec_props import any_frame

from bus import codec
from bus.codec import FrameError, SignalRangeError, decode, encode
from bus.ids import Function
from bus.raw import RawFrame


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_string(codec.dbc_text(1), database_format="dbc")


DB_BY_ROBOT = {r: cantools.database.load_string(codec.dbc_text(r), database_format="dbc") for r in (1, 2, 15)}


def test_dbc_file_is_package_data_and_loads():
    path = codec.dbc_path()
    assert path.is_file()
    db = cantools.database.load_file(str(path))
    assert {m.name for m in db.messages} == {f.name for f in Function}
    for m in db.messages:
        assert m.length == 8
        assert m.frame_id == (int(Function[m.name]) << 4) | 1
        assert m.comment, f"{m.name} has no comment"
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name} has no comment"
            assert s.byte_order == "little_endian"


@pytest.mark.parametrize("robot_id", [2, 15])
def test_dbc_for_other_robots_shifts_every_identifier(robot_id):
    base, moved = DB_BY_ROBOT[1], DB_BY_ROBOT[robot_id]
    for m in base.messages:
        m2 = moved.get_message_by_name(m.name)
        assert m2.frame_id == m.frame_id - 1 + robot_id
        assert [s.name for s in m2.signals] == [s.name for s in m.signals]
        assert m2.comment == m.comment


@settings(max_examples=500, deadline=None)
@given(any_frame)
def test_codec_and_cantools_give_the_same_bytes_and_values(frame):
    db = DB_BY_ROBOT.get(frame.robot_id)
    if db is None:  # the layout does not depend on the robot: compare on robot 1's identifiers
        frame = type(frame)(**{**{k: getattr(frame, k) for k in frame.__slots__}, "robot_id": 1})
        db = DB_BY_ROBOT[1]
    raw = encode(frame)
    sig = codec.signals(frame)
    msg = db.get_message_by_frame_id(raw.can_id)
    assert {s.name for s in msg.signals} == set(sig)
    assert msg.encode(sig, strict=True) == raw.data
    assert msg.decode(raw.data, decode_choices=False) == codec.signals(decode(raw))


@settings(max_examples=500, deadline=None)
@given(st.sampled_from([m.frame_id for m in DB_BY_ROBOT[1].messages]), st.binary(min_size=8, max_size=8))
def test_codec_accepts_exactly_the_bytes_whose_values_are_in_the_dbc_ranges(can_id, data):
    msg = DB_BY_ROBOT[1].get_message_by_frame_id(can_id)
    values = msg.decode(data, decode_choices=False)
    in_range = all(s.minimum <= values[s.name] <= s.maximum for s in msg.signals)
    try:
        frame = decode(RawFrame(can_id, data))
    except SignalRangeError:
        assert not in_range
        return
    except FrameError as e:  # pragma: no cover - would be a codec bug
        raise AssertionError(f"unexpected {type(e).__name__}: {e}") from e
    assert in_range
    assert codec.signals(frame) == values
