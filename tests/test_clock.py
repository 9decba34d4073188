"""The shared clock and the absolute-deadline ticker."""
from __future__ import annotations

import pytest

from bus.ids import Function, key_expr, make_id, split_id
from bus.raw import RawFrame, from_wire, to_wire
from common.clock import Deadlines, now_ns


def test_deadlines_are_absolute_and_lateness_nonnegative():
    d = Deadlines(0.002)
    start = d.start_ns
    lateness = [d.wait() for _ in range(20)]
    assert all(x >= 0 for x in lateness)
    # after 20 waits the 20th deadline has passed: absolute schedule, no drift accumulation
    assert now_ns() >= start + 19 * d.period_ns
    assert d.deadline_ns == start + 20 * d.period_ns


def test_skip_missed_jumps_over_past_deadlines():
    d = Deadlines(0.001, start_ns=now_ns() - 10_000_000)
    assert d.skip_missed() >= 9
    assert d.deadline_ns > now_ns() - d.period_ns


def test_bad_period():
    with pytest.raises(ValueError, match="period_s"):
        Deadlines(0.0)


def test_wire_roundtrip_and_errors():
    f = RawFrame(0x123, b"\x01\x02\x03")
    assert from_wire(to_wire(f)) == f
    with pytest.raises(ValueError):
        from_wire(b"\x01")
    with pytest.raises(ValueError):
        from_wire(b"\xff\xff" + b"\x00" * 8)
    with pytest.raises(ValueError):
        from_wire(b"\x01\x00" + b"\x00" * 9)


def test_id_layout():
    cid = make_id(Function.SERVO_CMD_1, 5)
    assert cid <= 0x7FF
    assert split_id(cid) == (Function.SERVO_CMD_1, 5)
    assert make_id(Function.ESTOP, 1) < make_id(Function.SERVO_CMD_0, 1) < make_id(Function.FEEDBACK_0, 1)
    assert key_expr(5, "servo/cmd") == "redbot/5/servo/cmd"
    with pytest.raises(ValueError):
        make_id(Function.ESTOP, 0)
