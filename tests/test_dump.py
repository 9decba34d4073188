"""`redbot-hil dump`: decoded lines with signal names, rejected frames shown and counted."""
from __future__ import annotations

import io
import itertools
import os
import signal
import subprocess
import sys

import pytest

from bus import codec
from bus.dump import format_frame, run_dump
from bus.ids import Function, make_id
from bus.raw import RawFrame
from bus.transports.can import CanTransport
from bus.transports.zenoh import ZenohTransport

_names = itertools.count()


def test_format_frame_names_signals_and_says_why_a_frame_is_rejected():
    dec = codec.Decoder(robot_id=1, limits=[(700, 2300)] * 4)
    good = codec.encode_command(1, [1500, 1600, 1400, 1450], True, 7, stamp_us=1234)[0]
    line, ok = format_frame(RawFrame(good.can_id, good.data, 2_500_000_000), dec)
    assert ok and line.startswith("(2.500000) 011 [8] ")
    assert "SERVO_CMD_0" in line and "pulse0_us=1500" in line and "pulse1_us=1600" in line and "seq=7" in line
    line, ok = format_frame(RawFrame(good.can_id, b"\x01\x02\x03", 1), dec)
    assert not ok and "REJECTED length" in line and "011 [3] 01 02 03" in line
    over = RawFrame(good.can_id, good.data[:1] + bytes([good.data[1] | 0x0F]) + good.data[2:], 1)  # pulse0 > 2300
    line, ok = format_frame(over, dec)
    assert not ok and "REJECTED pulse_limit" in line
    assert dec.counters["ok"] == 1 and dec.counters["length"] == 1 and dec.counters["pulse_limit"] == 1


def test_run_dump_counts_decoded_and_rejected_frames():
    ch = f"dump-{next(_names)}"
    with CanTransport(1, channel=ch, interface="virtual", subscribe=()) as tx, \
            CanTransport(1, channel=ch, interface="virtual", subscribe=None) as rx:
        for f in codec.encode_feedback(1, [0.1, -0.2, 0.3, 0.0], True, False, 3, stamp_us=10):
            tx.send(f)
        tx.send(RawFrame(make_id(Function.FEEDBACK_0, 1), bytes(5)))
        out = io.StringIO()
        stats = run_dump(rx, codec.Decoder(robot_id=1), out, count=3)
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and "FEEDBACK_0" in lines[0] and "FEEDBACK_1" in lines[1] and "REJECTED length" in lines[2]
    assert stats.frames == 3 and stats.decoded == 2 and stats.rejected["length"] == 1
    assert "2 decoded, 1 rejected (length=1)" in stats.summary()


@pytest.mark.integration
def test_dump_process_prints_live_and_stops_cleanly_on_sigterm(free_port):
    ep = f"tcp/127.0.0.1:{free_port}"
    p = subprocess.Popen([sys.executable, "-m", "bus", "dump", "--listen", ep], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        with ZenohTransport(1, connect=[ep], subscribe=()) as z:
            frames = codec.encode_command(1, [1500, 1510, 1520, 1530], True, 42, stamp_us=99)
            assert z.wait_matched([f.can_id for f in frames], 20.0)
            for f in frames:
                z.send(f)
            z.send(RawFrame(0x7F1, bytes(8)))  # unknown function code
            lines = [p.stdout.readline() for _ in range(3)]
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert "SERVO_CMD_0" in lines[0] and "pulse1_us=1510" in lines[0] and "seq=42" in lines[0]
    assert "SERVO_CMD_1" in lines[1] and "pulse3_us=1530" in lines[1]
    assert "REJECTED unknown_id" in lines[2]
    assert p.returncode == 0 and "Traceback" not in err
    assert "3 frames, 2 decoded, 1 rejected (unknown_id=1)" in err
