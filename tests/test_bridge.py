"""CAN <-> Zenoh bridge: virtual CAN bus, real Zenoh sessions on loopback; no loops, no duplicates."""
from __future__ import annotations

import itertools
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from bus.bridge import Bridge
from bus.ids import Function, make_id
from bus.raw import RawFrame
from bus.transports.can import CanTransport
from bus.transports.zenoh import ZenohTransport

_names = itertools.count()
CMD = make_id(Function.SERVO_CMD_0, 1)
FB = make_id(Function.FEEDBACK_0, 1)


@pytest.fixture
def rig(free_port):
    """(bridge, can_peer, zenoh_peer): a bridge for robot 1 with one peer on each side."""
    ch = f"bridge-{next(_names)}"
    ep = f"tcp/127.0.0.1:{free_port}"
    can_side = CanTransport(1, channel=ch, interface="virtual", subscribe=None)
    zen_side = ZenohTransport(1, listen=[ep], subscribe=None)
    can_peer = CanTransport(1, channel=ch, interface="virtual", subscribe=None, any_robot=True)
    zen_peer = ZenohTransport(1, connect=[ep], subscribe=None, any_robot=True)
    bridge = Bridge(can_side, zen_side).start()
    assert zen_side.wait_matched([CMD, FB], 20.0) and zen_peer.wait_matched([CMD, FB], 20.0)
    yield bridge, can_peer, zen_peer
    bridge.stop()
    for t in (can_side, zen_side, can_peer, zen_peer):
        t.close()


def drain(t, timeout_s: float = 0.3) -> list[RawFrame]:
    out = []
    while (f := t.recv(timeout_s)) is not None:
        out.append(f)
    return out


def recv_n(t, n: int) -> list[RawFrame]:
    out = []
    while len(out) < n and (f := t.recv(10.0)) is not None:
        out.append(f)
    return out


def test_can_to_zenoh_once_and_not_back(rig):
    bridge, can_peer, zen_peer = rig
    sent = [RawFrame(CMD, i.to_bytes(2, "little") + b"cmd") for i in range(300)]
    for f in sent:
        can_peer.send(f)
    got = recv_n(zen_peer, len(sent))
    assert [(f.can_id, f.data) for f in got] == [(f.can_id, f.data) for f in sent]
    assert drain(zen_peer) == []  # no duplicates
    assert drain(can_peer) == []  # did not come back to CAN
    assert bridge.counters.can_to_zenoh == 300 and bridge.counters.zenoh_to_can == 0


def test_zenoh_to_can_once_and_not_back(rig):
    bridge, can_peer, zen_peer = rig
    sent = [RawFrame(FB, i.to_bytes(2, "little") + b"fb") for i in range(300)]
    for f in sent:
        zen_peer.send(f)
    got = recv_n(can_peer, len(sent))
    assert [(f.can_id, f.data) for f in got] == [(f.can_id, f.data) for f in sent]
    assert drain(can_peer) == []
    assert drain(zen_peer) == []
    assert bridge.counters.zenoh_to_can == 300 and bridge.counters.can_to_zenoh == 0


def test_both_directions_at_once_and_other_robots_stay_on_their_bus(rig):
    bridge, can_peer, zen_peer = rig
    n = 500

    def from_can():
        for i in range(n):
            can_peer.send(RawFrame(CMD, i.to_bytes(4, "little")))
            can_peer.send(RawFrame(make_id(Function.SERVO_CMD_0, 2), b"robot2"))  # not this bridge's robot

    th = threading.Thread(target=from_can)
    th.start()
    for i in range(n):
        zen_peer.send(RawFrame(FB, i.to_bytes(4, "little")))
    th.join()
    on_zenoh = recv_n(zen_peer, n)
    on_can = [f for f in recv_n(can_peer, n)]
    assert [f.data for f in on_zenoh] == [i.to_bytes(4, "little") for i in range(n)]
    assert [f.data for f in on_can] == [i.to_bytes(4, "little") for i in range(n)]
    assert drain(zen_peer) == [] and drain(can_peer) == []
    assert bridge.counters.can_to_zenoh == n and bridge.counters.zenoh_to_can == n


@pytest.mark.integration
def test_bridge_command_with_missing_can_interface_exits_2_with_one_line():
    p = subprocess.run([sys.executable, "-m", "bus", "bridge", "--interface", "socketcan", "--channel", "vcanh4none",
                        "--listen", "tcp/127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "'vcanh4none'" in p.stderr and "ip link add dev vcanh4none type vcan" in p.stderr


@pytest.mark.integration
def test_bridge_process_copies_and_stops_cleanly_on_sigterm(free_port):
    """`redbot-hil bridge` as its own process (virtual CAN inside it): counts what it copied, exits 0 on SIGTERM."""
    ep = f"tcp/127.0.0.1:{free_port}"
    p = subprocess.Popen([sys.executable, "-m", "bus", "bridge", "--interface", "virtual", "--channel", "solo",
                          "--listen", ep], stderr=subprocess.PIPE, text=True)
    try:
        assert "bridge: robot 1" in p.stderr.readline()
        with ZenohTransport(1, connect=[ep], subscribe=()) as z:
            assert z.wait_matched([FB], 20.0)
            for i in range(50):
                z.send(RawFrame(FB, bytes([i])))
            z.send(RawFrame(make_id(Function.FEEDBACK_0, 3), b"robot3"))
            time.sleep(0.5)  # let the bridge read them before the signal (it reports its counts on exit)
        p.send_signal(signal.SIGTERM)
        err = p.communicate(timeout=10)[1]
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0 and "Traceback" not in err
    assert re.search(r"'zenoh_to_can': 50\b", err), err
