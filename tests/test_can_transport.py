"""python-can transport on the in-process `virtual` interface; SocketCAN errors on a host without it.

Real SocketCAN (vcan0 in separate processes) is exercised by tests/vcan/ inside user-mode Linux.
"""
from __future__ import annotations

import itertools
import struct
import threading
import time

import can
import pytest

from bus.ids import Function, make_id
from bus.raw import RawFrame
from bus.transport import TransportClosed
from bus.transports import open_transport
from bus.transports.can import CanInterfaceError, CanTransport, can_filters
from common.config import load_config

_names = itertools.count()


@pytest.fixture
def channel() -> str:
    return f"test-{next(_names)}"  # a fresh virtual bus per test


def cmd(robot: int = 1) -> int:
    return make_id(Function.SERVO_CMD_0, robot)


def test_frames_arrive_in_order_with_exact_values(channel):
    with CanTransport(1, channel=channel, interface="virtual", subscribe=()) as tx, \
            CanTransport(1, channel=channel, interface="virtual", subscribe=("servo/cmd",)) as rx:
        sent = [RawFrame(make_id(Function.SERVO_CMD_0 + i % 3, 1), struct.pack("<HIH", i, i * 31, 0xBEEF)[: 1 + i % 8])
                for i in range(1000)]
        for f in sent:
            tx.send(f)
        got = [rx.recv(5.0) for _ in sent]
        assert [(f.can_id, f.data) for f in got] == [(f.can_id, f.data) for f in sent]
        assert all(g.timestamp_ns > 0 for g in got)
        assert [g.timestamp_ns for g in got] == sorted(g.timestamp_ns for g in got)
        assert rx.recv(0.05) is None
        assert tx.counters.sent == 1000 and rx.counters.received == 1000


def test_filters_select_topics_and_robot(channel):
    with CanTransport(1, channel=channel, interface="virtual", subscribe=()) as tx, \
            CanTransport(1, channel=channel, interface="virtual", subscribe=("servo/cmd",)) as plant, \
            CanTransport(1, channel=channel, interface="virtual", subscribe=("servo/state",)) as ctrl, \
            CanTransport(1, channel=channel, interface="virtual", subscribe=None) as all1, \
            CanTransport(1, channel=channel, interface="virtual", subscribe=None, any_robot=True) as anyone:
        frames = [RawFrame(cmd(1), b"c1"), RawFrame(make_id(Function.FEEDBACK_0, 1), b"f1"),
                  RawFrame(cmd(2), b"c2"), RawFrame(make_id(Function.STATUS_PLANT, 1), b"s1")]
        for f in frames:
            tx.send(f)

        def drain(t):
            out = []
            while (f := t.recv(0.05)) is not None:
                out.append(f.data)
            return out

        assert drain(plant) == [b"c1"]
        assert drain(ctrl) == [b"f1"]
        assert drain(all1) == [b"c1", b"f1", b"s1"]
        assert drain(anyone) == [b"c1", b"f1", b"c2", b"s1"]
        assert drain(tx) == []  # own frames never come back


def test_filters_are_derived_from_the_id_layout():
    assert can_filters(3, ("servo/cmd",)) == [
        {"can_id": make_id(f, 3), "can_mask": 0x7FF, "extended": False}
        for f in (Function.ESTOP, Function.SERVO_CMD_0, Function.SERVO_CMD_1, Function.SERVO_CMD_2)]
    assert can_filters(3, None) == [{"can_id": 3, "can_mask": 0xF, "extended": False}]


def test_non_classic_frames_are_counted_as_wire_errors(channel):
    with CanTransport(1, channel=channel, interface="virtual", subscribe=None) as rx, \
            can.Bus(interface="virtual", channel=channel) as raw:
        raw.send(can.Message(arbitration_id=cmd(), is_extended_id=False, is_remote_frame=True))
        raw.send(can.Message(arbitration_id=cmd(), is_extended_id=False, is_error_frame=True))
        raw.send(can.Message(arbitration_id=cmd(), is_extended_id=False, is_fd=True, data=bytes(12)))
        raw.send(can.Message(arbitration_id=cmd(), is_extended_id=False, data=b"good"))
        f = rx.recv(5.0)
        assert f is not None and f.data == b"good"
        assert rx.counters.wire_errors == 3 and rx.counters.received == 1


def test_close_is_idempotent_and_wakes_a_blocked_recv(channel):
    rx = CanTransport(1, channel=channel, interface="virtual", subscribe=None)
    result = []
    t = threading.Thread(target=lambda: result.append(rx.recv(None)))
    t.start()
    time.sleep(0.05)
    t0 = time.monotonic()
    rx.close()
    rx.close()
    t.join(1.0)
    assert not t.is_alive() and result == [None]
    assert time.monotonic() - t0 < 1.0
    with pytest.raises(TransportClosed):
        rx.send(RawFrame(cmd(), b""))


def test_invalid_frames_are_refused(channel):
    with CanTransport(1, channel=channel, interface="virtual", subscribe=()) as tx:
        with pytest.raises(ValueError, match="11-bit"):
            tx.send(RawFrame(0x800, b""))
        with pytest.raises(ValueError, match="at most 8"):
            tx.send(RawFrame(cmd(), bytes(9)))


def test_open_transport_picks_can_from_config(channel):
    cfg = load_config(None, {"transport.kind": "can", "transport.can.interface": "virtual",
                             "transport.can.channel": channel, "robot_id": 4})
    with open_transport(cfg, "plant") as plant, open_transport(cfg, "controller") as ctrl:
        assert isinstance(plant, CanTransport) and plant.robot_id == 4
        ctrl.send(RawFrame(make_id(Function.SERVO_CMD_1, 4), b"\x01"))
        ctrl.send(RawFrame(make_id(Function.FEEDBACK_1, 4), b"\x02"))  # not for the plant
        f = plant.recv(5.0)
        assert f is not None and f.data == b"\x01"
        assert plant.recv(0.05) is None


def test_missing_socketcan_channel_is_a_clear_error():
    name = "vcanh4none"
    with pytest.raises(CanInterfaceError) as e:
        CanTransport(1, channel=name, interface="socketcan")
    msg = str(e.value)
    assert repr(name) in msg and "no such CAN interface" in msg
    assert f"ip link add dev {name} type vcan" in msg


def test_unknown_interface_names_the_allowed_ones():
    with pytest.raises(Exception, match="socketcan, virtual"):
        CanTransport(1, channel="x", interface="pcan")
