"""The controller as a real process over real Zenoh on loopback (free ports), with a tiny fake plant where one is needed.

The fake plant (`fake_plant`, run as its own process) answers every complete command with feedback
for its seq through the real transport; the real MuJoCo plant process is tested elsewhere.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import stop_process

from bus.codec import Decoder, encode_feedback
from bus.frames import (
    CommandAssembler,
    ControllerStatusFrame,
    ProcessState,
    ServoCommandFrame,
    TickTimingFrame,
    seq_diff,
)
from bus.transports.zenoh import ZenohTransport
from common.clock import now_ns
from common.config import load_config
from common.ports import free_ports

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

PY = sys.executable
ROOT = Path(__file__).resolve().parents[1]
CFG = load_config()


def ep(port):
    return f"tcp/127.0.0.1:{port}"


def fake_plant(listen: int, connect: int, drop_first: int = 0) -> None:
    """Answer each complete command with feedback of its seq (angles = pulses through the default calibration).

    drop_first: lose that many command frames first (as a lossy link would)."""
    tr = ZenohTransport(1, listen=[ep(listen)], connect=[ep(connect)], subscribe=("servo/cmd",))
    dec, asm = Decoder(robot_id=1, limits=CFG.servos), CommandAssembler(4)
    signal.signal(signal.SIGTERM, lambda *_: (tr.close(), os._exit(0)))
    print("READY plant", flush=True)
    dropped = 0
    while True:
        raw = tr.recv(0.5)
        f = None if raw is None else dec.decode(raw)
        if isinstance(f, ServoCommandFrame) and dropped < drop_first:
            dropped += 1
            print(f"drop {f.seq}", flush=True)
            continue
        cmd = asm.add(f) if isinstance(f, ServoCommandFrame) else None
        if cmd is None:
            continue
        print(f"cmd {cmd.seq}", flush=True)
        angles = [np.radians((p - 1500) / 10.0) for p in cmd.pulse_us]
        for r in encode_feedback(1, angles, True, False, cmd.seq):
            tr.send(r)


def start(args, **kw):
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, **kw)


def start_plant(listen, connect, drop_first=0):
    code = (f"import sys; sys.path.insert(0, {str(ROOT / 'tests')!r}); from test_controller_process import fake_plant; "
            f"fake_plant({listen}, {connect}, {drop_first})")
    p = start([PY, "-c", code])
    assert p.stdout.readline().strip() == "READY plant"
    return p


def start_controller(listen, connect, *extra):
    p = start([PY, "-m", "controller", "--json", "--listen", ep(listen),
               *[a for c in connect for a in ("--connect", ep(c))], *extra])
    line = p.stdout.readline().strip()
    assert line == "READY controller", p.stderr.read()
    return p


def stop(p, sig=signal.SIGTERM, timeout=10.0):
    return stop_process(p, sig, timeout)


def report_of(out):
    return json.loads(out.strip().splitlines()[-1])



def listen_frames(tr, seconds):
    dec = Decoder(robot_id=1, limits=CFG.servos)
    frames, end = [], now_ns() + int(seconds * 1e9)
    while now_ns() < end:
        raw = tr.recv(0.05)
        if raw is not None:
            f = dec.decode(raw)
            assert f is not None, dec.last_error
            frames.append(f)
    return frames


def test_realtime_commands_status_and_timing_on_the_bus_then_sigterm_exits_0(procs):
    pc, pl = free_ports(2)
    tr = ZenohTransport(1, listen=[ep(pl)], subscribe=None)
    try:
        c = start_controller(pc, [pl], "--no-reconfig")
        procs.append(c)
        frames = listen_frames(tr, 1.5)
        t0 = time.monotonic()
        rc, out, err = stop(c)
        stop_s = time.monotonic() - t0
        frames += listen_frames(tr, 0.3)
    finally:
        tr.close()
    assert rc == 0 and "Traceback" not in err, err
    assert stop_s < 1.0, f"SIGTERM took {stop_s:.2f} s"
    cmds = [f for f in frames if isinstance(f, ServoCommandFrame)]
    asm = CommandAssembler(4)
    vectors = [v for f in cmds if (v := asm.add(f)) is not None]
    assert len(vectors) >= 20, asm.counters
    steps = [seq_diff(b.seq, a.seq) for a, b in zip(vectors, vectors[1:])]
    # +1 per command; the transport may drop a frame on a loaded host (congestion DROP), never reorder
    assert all(d >= 1 for d in steps) and steps.count(1) >= 0.9 * len(steps), steps
    for v in vectors:   # decoded with the servo limits above; enabled, inside min_us..max_us
        assert all(v.enabled) and all(s.min_us <= p <= s.max_us for p, s in zip(v.pulse_us, CFG.servos))
    gaps_us = np.diff([v.stamp_us for v in vectors]) % (1 << 24)
    assert np.median(gaps_us) == pytest.approx(1e6 / CFG.controller.command_hz, abs=1000)   # 50 Hz deadlines
    timing = [f for f in frames if isinstance(f, TickTimingFrame)]
    tsteps = [(b.seq - a.seq) % 256 for a, b in zip(timing, timing[1:])]
    assert len(timing) > 100 and tsteps.count(1) >= 0.9 * len(tsteps), tsteps
    status = [f for f in frames if isinstance(f, ControllerStatusFrame)]
    assert status and all(b.ticks > a.ticks for a, b in zip(status, status[1:-1]))
    assert status[-1].state == ProcessState.STOPPING and status[-2].state == ProcessState.RUNNING, status[-3:]
    rep = report_of(out)
    assert rep["commands"] + rep["commands_skipped"] == rep["ticks"] // 20
    assert rep["tick_lateness_us"]["count"] == rep["ticks"] == rep["timing_frames"] * 4 + rep["ticks"] % 4
    # cyclictest's measure beside it: every tick is either a wake-up or ran without sleeping (caught up)
    w = rep["wakeup_lateness_us"]
    assert w["count"] + rep["ticks_caught_up"] == rep["ticks"] and w["count"] > 0.5 * rep["ticks"], (w, rep)
    assert rep["ticks_caught_up"] >= rep["caught_up"] and rep["deadlines_dropped"] >= 0
    assert 0 <= w["p50"] <= w["p90"] <= w["p99"] <= w["p99.9"] <= w["max"] <= rep["tick_lateness_us"]["max"] + 1
    assert 0 <= rep["wakeups_late_1ms"] <= min(w["count"], rep["missed_ticks"])   # a late wake-up is a missed tick


@pytest.mark.parametrize("content, what", [(None, "no such file"), ("{not json", "not valid JSON"),
                                           ('{"format": "other"}', "format")])
def test_bad_params_file_is_one_line_and_exit_2(tmp_path, content, what):
    path = tmp_path / "params.json"
    if content is not None:
        path.write_text(content)
    r = subprocess.run([PY, "-m", "controller", "--params", str(path), "--listen", ep(free_ports(1)[0])],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and what in lines[0] and str(path) in lines[0], r.stderr


def test_port_in_use_is_one_line_and_exit_2():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        r = subprocess.run([PY, "-m", "controller", "--no-reconfig", "--listen", ep(s.getsockname()[1])],
                           capture_output=True, text=True, cwd=ROOT, timeout=60)
    finally:
        s.close()
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_lockstep_waits_for_feedback_and_resends_after_timeout(procs):
    pc, pp = free_ports(2)
    # the first command is lost on the way (both its group frames): the controller must wait, then resend it
    plant = start_plant(pp, pc, drop_first=2)
    procs.append(plant)
    c = start_controller(pc, [pp], "--mode", "lockstep", "--seconds", "0.4", "--no-reconfig")
    procs.append(c)
    out, err = c.communicate(timeout=120)   # --seconds 0.4 of plant time: it stops by itself
    rc = c.returncode
    assert rc == 0, err
    rep = report_of(out)
    assert rep["mode"] == "lockstep" and rep["commands"] == 20 and rep["resends"] >= 1
    assert rep["feedback"] >= 20 and rep["tick_lateness_us"] is None
    _, pout, _ = stop(plant)
    lines = pout.splitlines()
    assert lines[:3] == ["drop 0", "drop 0", "cmd 0"]   # seq 0 lost, then its resend applied
    seqs = [int(line.split()[1]) for line in lines if line.startswith("cmd ")]
    assert seqs == list(range(20))                      # nothing advanced before its feedback came


def test_controller_keeps_ticking_when_the_plant_is_killed_and_resumes_when_it_returns(procs):
    pc, pp = free_ports(2)
    c = start_controller(pc, [pp], "--no-reconfig")
    procs.append(c)
    plant = start_plant(pp, pc)
    procs.append(plant)
    time.sleep(1.0)
    plant.send_signal(signal.SIGKILL)
    plant.wait(5)
    time.sleep(1.5)                                  # > 10 command periods without feedback: loop lost
    plant2 = start_plant(pp, pc)
    procs.append(plant2)
    time.sleep(1.5)
    rc, out, err = stop(c)
    assert rc == 0 and "Traceback" not in err
    _, pout, _ = stop(plant2)
    rep = report_of(out)
    assert rep["loop_lost"] >= 1 and rep["loop_resumed"] >= 1
    assert pout.count("cmd ") > 10                  # the restarted plant was served
    assert rep["ticks"] >= 0.5 * rep["duration_s"] * 1000  # it kept ticking through the plant's absence
    assert rep["commands"] + rep["commands_skipped"] == rep["ticks"] // 20


def test_gait_set_from_the_cli_is_rejected_or_swapped_and_reported(procs):
    pc, ps = free_ports(2)
    c = start_controller(pc, [], "-o", "controller.tick_hz=1000")
    procs.append(c)
    base = [PY, "-m", "redbot_hil", "set", "--phase", "45", "--listen", ep(ps), "--connect", ep(pc), "--json"]
    # set itself refuses what the network cannot reach (the network's range, not the frame's) ...
    refused = subprocess.run(base + ["--freq", "4.0"], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert refused.returncode == 2 and "argument --freq: '4.0': allowed: 0.5..3.5 Hz" in refused.stderr
    # ... and the controller refuses it from any other sender: GAIT_SET through the function behind `set`
    from controller.runtime.reconfigurator import request_gait

    tr = ZenohTransport(1, listen=[ep(ps)], connect=[ep(pc)], subscribe=("gait/set",))
    try:
        matched, answers = request_gait(tr, 1, 4.0, 45.0, 7, wait_s=20)
    finally:
        tr.close()
    assert matched and [a.state.name.lower() for a in answers] == ["rejected"]
    good = subprocess.run(base + ["--freq", "2.0", "--request-id", "8", "--wait", "120"], capture_output=True,
                          text=True, cwd=ROOT, timeout=180)
    assert good.returncode == 0, good.stdout + good.stderr
    assert json.loads(good.stdout)["answers"] == ["accepted", "swapped"]
    rc, out, err = stop(c)
    assert rc == 0, err
    rec = report_of(out)["reconfig"]
    assert (rec["requests"], rec["rejected"], rec["swapped"], rec["last_swapped_id"]) == (2, 1, 1, 8)
    assert abs(rec["frequency_hz"] - 2.0) < 0.04 and rec["swaps"][0]["done_tick"] > rec["swaps"][0]["blend_start_tick"]
