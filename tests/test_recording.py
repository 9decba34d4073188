"""Recording to python-can logs (.log, .blf) and replay with original timing or --fast."""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time

import can
import pytest

from bus.ids import Function, make_id
from bus.raw import RawFrame
from bus.recording import Recorder, RecordingError, read_log, replay
from bus.transports.can import CanTransport
from bus.transports.zenoh import ZenohTransport
from common.clock import now_ns

_names = itertools.count()
CMD = make_id(Function.SERVO_CMD_0, 1)
FB = make_id(Function.FEEDBACK_0, 1)
GAPS_MS = (0, 30, 5, 60, 1, 40, 20, 0, 80, 10)  # irregular on purpose


def _pair():
    ch = f"rec-{next(_names)}"
    return (CanTransport(1, channel=ch, interface="virtual", subscribe=()),
            CanTransport(1, channel=ch, interface="virtual", subscribe=None))


def _offsets_ns(frames):
    return [f.timestamp_ns - frames[0].timestamp_ns for f in frames]


@pytest.mark.parametrize("ext", [".log", ".blf"])
def test_recorder_writes_what_python_can_reads_back(tmp_path, ext):
    path = tmp_path / f"x{ext}"
    t0 = 5_000_123_456_000  # ns; CLOCK_MONOTONIC-like
    frames = [RawFrame(make_id(Function.SERVO_CMD_0 + i % 3, 1 + i % 2), bytes(range(i % 9)), t0 + i * 1_234_000)
              for i in range(200)]
    with Recorder(path) as rec:
        for i, f in enumerate(frames):
            rec.write(f, is_rx=i % 2 == 0)
    assert rec.counters.written == 200 and rec.counters.lost == 0
    back = read_log(path)
    assert [(f.can_id, f.data) for f in back.frames] == [(f.can_id, f.data) for f in frames]
    assert back.is_rx == [i % 2 == 0 for i in range(200)]
    # offsets between frames survive to the microsecond (.log prints %f seconds)
    assert all(abs(a - b) <= 1_000 for a, b in zip(_offsets_ns(back.frames), _offsets_ns(frames)))
    if ext == ".log":  # candump -L keeps absolute times
        assert abs(back.frames[0].timestamp_ns - t0) <= 1_000
        assert path.read_text().splitlines()[0].split()[1:] == ["can0", "011#", "R"]  # candump -L line, rx


def test_record_to_on_a_transport_then_replay_keeps_timing(tmp_path):
    first, second = tmp_path / "first.log", tmp_path / "second.blf"
    tx, rx = _pair()
    with Recorder(first) as rec:
        rx.recorder = rec  # same as open_transport(..., record_to=rec)
        for i, gap in enumerate(GAPS_MS):
            time.sleep(gap / 1000)
            tx.send(RawFrame(CMD if i % 2 else FB, i.to_bytes(2, "little")))
            assert rx.recv(5.0) is not None
    tx.close(), rx.close()
    original = read_log(first).frames
    assert len(original) == len(GAPS_MS)

    tx, rx = _pair()
    with Recorder(second) as rec:
        rx.recorder = rec
        stats = replay(original, tx)
        got = [rx.recv(5.0) for _ in original]
    tx.close(), rx.close()
    assert stats.sent == len(original) and None not in got
    replayed = read_log(second).frames
    assert [(f.can_id, f.data) for f in replayed] == [(f.can_id, f.data) for f in original]
    # each frame's offset from the first, on the recorded timestamps: never early (the gaps are
    # kept; a fast replay would put every frame near 0), and late by less than a loaded 2-core
    # host can stall a process (absolute deadlines, so lateness does not accumulate)
    pairs = list(zip(_offsets_ns(replayed), _offsets_ns(original)))
    assert all(b - 1_000_000 <= a <= b + 150_000_000 for a, b in pairs), pairs


def test_fast_replay_ignores_the_original_gaps(tmp_path):
    frames = [RawFrame(CMD, bytes([i]), i * 100_000_000) for i in range(10)]  # 0.9 s of recording
    tx, rx = _pair()
    t0 = now_ns()
    stats = replay(frames, tx, fast=True)
    elapsed = now_ns() - t0
    got = [rx.recv(5.0) for _ in frames]
    tx.close(), rx.close()
    assert stats.sent == 10 and [g.data for g in got] == [bytes([i]) for i in range(10)]
    assert elapsed < 450_000_000  # far below the recording's 900 ms span


def test_recorder_counts_every_frame_it_could_not_write(tmp_path):
    path = tmp_path / "tiny.log"
    rec = Recorder(path, queue_size=1)
    n = 20_000
    for i in range(n):
        rec.write(RawFrame(CMD, i.to_bytes(4, "little"), i + 1))
    c = rec.close()
    rec.write(RawFrame(CMD, b"late", 1))  # after close: counted too
    assert c.written + c.dropped == n + 1 and c.dropped >= 1
    assert len(path.read_text().splitlines()) == c.written


def test_bad_log_files_are_clear_errors(tmp_path):
    with pytest.raises(RecordingError, match="unknown extension '.foo'"):
        Recorder(tmp_path / "x.foo")
    with pytest.raises(RecordingError, match="does not exist"):
        read_log(tmp_path / "missing.log")
    bad = tmp_path / "bad.log"
    bad.write_text("this is not a candump line\n")
    with pytest.raises(RecordingError, match="cannot be read"):
        read_log(bad)


def test_read_log_skips_frames_that_are_not_redbot_frames(tmp_path):
    path = tmp_path / "mixed.log"
    with can.Logger(path) as w:
        w.on_message_received(can.Message(timestamp=1.0, arbitration_id=0x1ABCDEF, is_extended_id=True, data=b"x"))
        w.on_message_received(can.Message(timestamp=1.1, arbitration_id=CMD, is_extended_id=False, data=b"ok"))
        w.on_message_received(can.Message(timestamp=1.2, arbitration_id=CMD, is_extended_id=False, is_remote_frame=True))
    log = read_log(path)
    assert [(f.can_id, f.data) for f in log.frames] == [(CMD, b"ok")] and log.skipped == 2


def _cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "bus", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kw)


@pytest.mark.integration
def test_record_and_replay_commands_over_zenoh(tmp_path, free_port):
    """`redbot-hil record` (process) captures frames; SIGTERM flushes; `redbot-hil replay` plays them back."""
    ep = f"tcp/127.0.0.1:{free_port}"
    out = tmp_path / "cap.log"
    rec = _cli("record", str(out), "--listen", ep)
    try:
        assert "record: zenoh" in rec.stderr.readline()
        with ZenohTransport(1, connect=[ep], subscribe=()) as z:
            assert z.wait_matched([CMD], 20.0)
            for i in range(100):
                z.send(RawFrame(CMD, i.to_bytes(2, "little")))
            time.sleep(0.3)
        rec.send_signal(signal.SIGTERM)
        try:
            _, err = rec.communicate(timeout=20)
        except subprocess.TimeoutExpired:   # the role's own stack dump (common.lifecycle) says where it hangs
            rec.kill()
            pytest.fail(f"record did not stop within 20 s of SIGTERM; its stderr:\n{rec.communicate()[1]}")
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    assert rec.returncode == 0 and "Traceback" not in err
    assert "100 frames written" in err and "lost: 0 queue full, 0 write errors" in err
    assert [f.data for f in read_log(out).frames] == [i.to_bytes(2, "little") for i in range(100)]

    with ZenohTransport(1, listen=[ep], subscribe=("servo/cmd",)) as z:
        rp = _cli("replay", str(out), "--fast", "--connect", ep)
        try:
            got = []
            while len(got) < 100 and (f := z.recv(20.0)) is not None:
                got.append(f)
            _, err = rp.communicate(timeout=30)
        finally:
            if rp.poll() is None:
                rp.kill()
                rp.wait()
    assert rp.returncode == 0, err
    assert [f.data for f in got] == [i.to_bytes(2, "little") for i in range(100)]
    assert "100/100 frames sent" in err


@pytest.mark.integration
def test_record_command_rejects_unknown_extension(tmp_path):
    p = _cli("record", str(tmp_path / "x.pcap"), "--listen", "tcp/127.0.0.1:1")
    _, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "unknown extension '.pcap'" in err and "Traceback" not in err
