"""Zenoh transport between real sessions and real OS processes on loopback (free ports, no multicast).

Run as a script, this file is the peer process: `python test_zenoh_transport.py send|echo ENDPOINT N`.
"""
from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from bus.ids import Function, make_id
from bus.raw import RawFrame
from bus.transport import TransportClosed, TransportError
from bus.transports import open_transport
from bus.transports.zenoh import (
    RECEIVE_PATHS,
    ZenohTransport,
    _make_frame,
    frame_key,
    multicast_scouting_enabled,
    session_config,
    subscription_keys,
)
from common.config import FaultsConfig, PathFaults, load_config

CMD = make_id(Function.SERVO_CMD_0, 1)
FB = make_id(Function.FEEDBACK_0, 1)


def payload(i: int) -> bytes:
    return struct.pack("<IHBB", i, (i * 7919) & 0xFFFF, i & 0xFF, 0xA5)


# ----------------------------------------------------------------------------- peer process
def _peer_main(argv: list[str]) -> int:
    what, endpoint, n = argv[0], argv[1], int(argv[2])
    t = ZenohTransport(1, connect=[endpoint], subscribe=())
    if not t.wait_matched([CMD], 20.0):
        print("no subscriber", flush=True)
        return 1
    print("ready", flush=True)
    if what == "send":  # n frames back to back, then stay until killed
        for i in range(n):
            t.send(RawFrame(CMD, payload(i)))
        print("sent", flush=True)
        time.sleep(60)
    elif what == "stream":  # 1 kHz until killed
        i = 0
        while True:
            t.send(RawFrame(CMD, payload(i)))
            i += 1
            time.sleep(0.001)
    t.close()
    return 0


@pytest.fixture
def endpoint(free_port):
    return f"tcp/127.0.0.1:{free_port}"


@pytest.fixture
def peer():
    procs: list[subprocess.Popen] = []

    def start(what: str, endpoint: str, n: int = 0) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, __file__, what, endpoint, str(n)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        procs.append(p)
        line = p.stdout.readline().strip()
        assert line == "ready", f"peer did not start: {line!r} {p.stderr.read() if p.poll() is not None else ''}"
        return p

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


def _recv_n(t, n: int, timeout_s: float = 10.0) -> list[RawFrame]:
    got = []
    while len(got) < n:
        f = t.recv(timeout_s)
        if f is None:
            break
        got.append(f)
    return got


# ----------------------------------------------------------------------------- tests
def test_key_expressions_follow_robot_id_and_function():
    assert frame_key(make_id(Function.SERVO_CMD_2, 3)) == "redbot/3/servo/cmd"
    assert frame_key(make_id(Function.FEEDBACK_1, 15)) == "redbot/15/servo/state"
    assert frame_key(make_id(Function.STATUS_PLANT, 1)) == "redbot/1/status"
    assert frame_key(0x7F1) == "redbot/1/other"
    assert subscription_keys(2, None) == ["redbot/2/**"]
    assert subscription_keys(2, ("servo/cmd", "status"), any_robot=True) == ["redbot/*/servo/cmd", "redbot/*/status"]


def test_session_config_has_multicast_scouting_off_and_explicit_endpoints(endpoint):
    cfg = load_config(None, {"transport.zenoh.listen": [endpoint]})
    with open_transport(cfg, "plant") as t:
        assert isinstance(t, ZenohTransport)
        assert multicast_scouting_enabled(t) is False
        assert json.loads(t.config.get_json("listen/endpoints")) == [endpoint]
        assert json.loads(t.config.get_json("connect/endpoints")) == []
        assert json.loads(t.config.get_json("mode")) == "peer"
    assert json.loads(session_config().get_json("scouting/multicast/enabled")) is False


def test_two_processes_all_frames_arrive_in_order_with_exact_values(endpoint, peer):
    n = 1000
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",)) as rx:
        peer("send", endpoint, n)
        got = _recv_n(rx, n)
        assert [f.can_id for f in got] == [CMD] * n
        assert [f.data for f in got] == [payload(i) for i in range(n)]
        assert all(f.timestamp_ns > 0 for f in got)
        assert rx.recv(0.2) is None  # nothing extra, no duplicates
        assert rx.counters.received == n and rx.counters.dropped == 0 and rx.counters.wire_errors == 0


def test_close_returns_within_one_second_with_peer_connected(endpoint, peer):
    rx = ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",))
    peer("stream", endpoint)
    assert rx.recv(10.0) is not None
    def reader():
        while not rx.closed:
            rx.recv(None)

    blocked = threading.Thread(target=reader)
    blocked.start()
    t0 = time.monotonic()
    rx.close()
    rx.close()  # idempotent
    assert time.monotonic() - t0 < 1.0
    blocked.join(1.0)
    assert not blocked.is_alive()  # a recv(None) blocked in another thread was woken by close()
    assert rx.recv(0.0) is None


def test_peer_that_disappears_mid_stream_gives_timeouts_not_errors(endpoint, peer):
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",)) as rx:
        p = peer("stream", endpoint)
        assert len(_recv_n(rx, 50)) == 50
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
        while rx.recv(0.3) is not None:  # frames already on the way, then silence
            pass
        assert rx.recv(0.2) is None
        for i in range(100):  # sending with nobody there neither raises nor blocks
            rx.send(RawFrame(FB, payload(i)))
        t0 = time.monotonic()
    assert time.monotonic() - t0 < 1.0


@pytest.mark.integration
def test_stuck_peer_neither_blocks_the_sender_for_long_nor_delays_close(endpoint, peer):
    """A receiver that stops reading (SIGSTOP: the TCP buffers fill) stalls sends at most about 1 s."""
    rx = subprocess.Popen([sys.executable, "-m", "bus", "dump", "--listen", endpoint], stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
    try:
        with ZenohTransport(1, connect=[endpoint], subscribe=()) as tx:
            assert tx.wait_matched([CMD], 20.0)
            rx.send_signal(signal.SIGSTOP)
            worst = 0.0
            for i in range(100_000):
                t0 = time.monotonic()
                tx.send(RawFrame(CMD, payload(i)))
                worst = max(worst, time.monotonic() - t0)
            assert worst < 3.0  # bounded by the 1 s wait_before_close, never forever
            t0 = time.monotonic()
        assert time.monotonic() - t0 < 1.0
    finally:
        rx.kill()
        rx.wait(timeout=10)


@pytest.mark.integration
def test_sender_survives_receiver_process_killed(endpoint):
    # the receiver is a separate process (a dump tool) that we kill while we stream to it
    rx = subprocess.Popen([sys.executable, "-m", "bus", "dump", "--listen", endpoint], stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
    try:
        with ZenohTransport(1, connect=[endpoint], subscribe=()) as tx:
            assert tx.wait_matched([CMD], 20.0)
            for i in range(200):
                tx.send(RawFrame(CMD, payload(i)))
            rx.kill()
            rx.wait(timeout=10)
            for i in range(2000):
                tx.send(RawFrame(CMD, payload(i)))
            assert tx.counters.sent == 2200
            t0 = time.monotonic()
        assert time.monotonic() - t0 < 1.0
    finally:
        if rx.poll() is None:
            rx.kill()
        rx.wait(timeout=10)


def test_full_receive_queue_drops_newest_and_counts(endpoint):
    n, size = 300, 10
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",), queue_size=size) as rx, \
            ZenohTransport(1, connect=[endpoint], subscribe=()) as tx:
        assert tx.wait_matched([CMD], 20.0)
        for i in range(n):
            tx.send(RawFrame(CMD, payload(i)))
        deadline = time.monotonic() + 20
        while rx.counters.dropped < n - size and time.monotonic() < deadline:
            time.sleep(0.01)
        assert rx.counters.dropped == n - size
        got = _recv_n(rx, n, timeout_s=0.3)
        assert [f.data for f in got] == [payload(i) for i in range(size)]


def test_own_frames_are_not_received_and_other_robots_are_filtered(endpoint):
    with ZenohTransport(1, listen=[endpoint], subscribe=None) as a:
        assert a.wait_matched([CMD], 0.3) is False  # its own subscriber does not count
        b = ZenohTransport(1, connect=[endpoint], subscribe=None)
        assert a.wait_matched([CMD], 20.0)
        a.send(RawFrame(make_id(Function.SERVO_CMD_0, 2), b"robot2"))  # b listens to robot 1 only
        a.send(RawFrame(CMD, b"robot1"))
        got = b.recv(10.0)
        assert got is not None and got.data == b"robot1"
        assert b.recv(0.3) is None
        assert a.recv(0.3) is None  # a never sees its own frames
        b.close()


def test_bad_payload_on_the_wire_is_counted_and_skipped(endpoint):
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",)) as rx:
        raw = zenoh.open(session_config(connect=[endpoint]))
        try:
            pub = raw.declare_publisher("redbot/1/servo/cmd", congestion_control=zenoh.CongestionControl.BLOCK)
            deadline = time.monotonic() + 20
            while not pub.matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.01)
            pub.put(b"\x11")                            # too short for an identifier
            pub.put(b"\xff\xff" + b"\x00" * 8)          # identifier beyond 11 bits
            pub.put(b"\x11\x00" + b"\x00" * 9)          # 9 data bytes
            pub.put(CMD.to_bytes(2, "little") + b"ok")  # a good one
            f = rx.recv(10.0)
            assert f is not None and (f.can_id, f.data) == (CMD, b"ok")
            assert rx.counters.wire_errors == 3
        finally:
            raw.close()


def test_client_mode_without_router_and_busy_port_are_clear_errors(endpoint):
    with pytest.raises(TransportError, match="client"):
        ZenohTransport(1, mode="client", connect=[endpoint])
    with ZenohTransport(1, listen=[endpoint]):
        with pytest.raises(TransportError, match="Address already in use"):
            ZenohTransport(1, listen=[endpoint])


def test_invalid_frames_are_refused_before_the_wire(endpoint):
    with ZenohTransport(1, listen=[endpoint], subscribe=()) as t:
        with pytest.raises(ValueError, match="11-bit"):
            t.send(RawFrame(0x800, b""))
        with pytest.raises(ValueError, match="at most 8"):
            t.send(RawFrame(CMD, bytes(9)))
        assert t.counters.sent == 0


def test_each_identifier_goes_to_its_own_key_also_after_the_first_send(endpoint):
    """Publishers are cached per identifier: interleaved frames of two topics and two robots
    still reach only the subscribers of their own key."""
    cmd2 = make_id(Function.SERVO_CMD_0, 2)
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/state",)) as rx, \
            ZenohTransport(1, connect=[endpoint], subscribe=()) as tx:
        assert tx.wait_matched([FB], 20.0)
        for i in range(3):
            tx.send(RawFrame(CMD, payload(i)))   # robot 1 servo/cmd: not subscribed
            tx.send(RawFrame(FB, payload(i)))    # robot 1 servo/state: subscribed
            tx.send(RawFrame(cmd2, payload(i)))  # robot 2: not subscribed
        got = _recv_n(rx, 3)
        assert [(f.can_id, f.data) for f in got] == [(FB, payload(i)) for i in range(3)]
        assert rx.recv(0.3) is None


# ----------------------------------------------------------------------------- the fast paths
def test_frames_made_by_the_receive_path_are_ordinary_raw_frames():
    f = _make_frame(CMD, b"\x01\x02", 42)
    assert type(f) is RawFrame and f == RawFrame(CMD, b"\x01\x02", 42) and hash(f) == hash(RawFrame(CMD, b"\x01\x02", 42))
    with pytest.raises(AttributeError):
        f.can_id = 1  # still frozen


@pytest.mark.parametrize("path", ["direct", "thread"])
def test_both_callback_paths_keep_order_count_drops_and_wire_errors(endpoint, path):
    """The default (callback in Zenoh's thread) and zenoh-python's callback thread: same rules."""
    size = 10
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",), queue_size=size, receive_path=path) as rx, \
            ZenohTransport(1, connect=[endpoint], subscribe=()) as tx:
        assert rx.receive_path == path and RECEIVE_PATHS[0] == "direct"
        assert tx.wait_matched([CMD], 20.0)
        raw = tx.session.declare_publisher("redbot/1/servo/cmd", congestion_control=zenoh.CongestionControl.BLOCK)
        raw.put(b"\x11")  # undecodable: counted, never queued
        t0 = time.monotonic_ns()
        for i in range(30):
            tx.send(RawFrame(CMD, payload(i)))
        deadline = time.monotonic() + 20
        while rx.counters.dropped + rx.counters.wire_errors < 21 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert (rx.counters.dropped, rx.counters.wire_errors) == (20, 1)
        got = _recv_n(rx, size, timeout_s=1.0)
        assert [f.data for f in got] == [payload(i) for i in range(size)]
        assert all(t0 < f.timestamp_ns <= time.monotonic_ns() for f in got)  # arrival stamps, this clock
        assert rx.recv(0.2) is None and rx.counters.received == size


def test_a_recv_with_a_timeout_waits_that_long_on_the_direct_path(endpoint):
    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",)) as rx:
        t0 = time.monotonic()
        assert rx.recv(0.2) is None
        assert 0.19 <= time.monotonic() - t0 < 1.0
        assert rx.recv(0) is None


def test_send_fast_path_keeps_the_general_rules(endpoint):
    """After the first frame of an identifier, sends skip the general path; what they do must not change:
    the same bytes for bytes-like data, the same errors, the recorder and the fault injector honoured."""
    sent_to_recorder = []

    class Sink:
        def write(self, frame, *, is_rx=True):
            sent_to_recorder.append((frame.can_id, bytes(frame.data), is_rx))

    with ZenohTransport(1, listen=[endpoint], subscribe=("servo/cmd",)) as rx, \
            ZenohTransport(1, connect=[endpoint], subscribe=()) as tx:
        assert tx.wait_matched([CMD], 20.0)
        tx.send(RawFrame(CMD, b"first"))  # fills the per-identifier cache
        tx.send(RawFrame(CMD, bytearray(b"ba")))
        tx.send(RawFrame(CMD, memoryview(b"mv")))
        tx.send(RawFrame(CMD, [1, 2, 3]))  # bytes() of the general path accepts it: so does the fast one
        with pytest.raises(ValueError, match="at most 8"):
            tx.send(RawFrame(CMD, bytes(9)))
        assert [f.data for f in _recv_n(rx, 4)] == [b"first", b"ba", b"mv", b"\x01\x02\x03"]
        assert tx.counters.sent == 4

        tx.recorder = Sink()  # set after the first send: still every frame recorded
        tx.send(RawFrame(CMD, b"rec"))
        assert sent_to_recorder == [(CMD, b"rec", False)]
        tx.recorder = None

        tx.inject(FaultsConfig(cmd=PathFaults(loss=1.0)), 0.02)  # every command lost from now on
        for i in range(5):
            tx.send(RawFrame(CMD, payload(i)))
        assert tx.faults_report()["cmd"]["lost"] == 5
        assert [f.data for f in _recv_n(rx, 1, timeout_s=0.3)] == [b"rec"]
        assert tx.counters.sent == 5
    with pytest.raises(TransportClosed):
        tx.send(RawFrame(CMD, b"late"))


if __name__ == "__main__":
    sys.exit(_peer_main(sys.argv[1:]))
