"""SIGTERM ends the supervisor promptly even while frames keep coming, and the report is still written.

Three flooder processes publish TICK_TIMING frames on the robot's status key as fast as zenoh-python
puts them, so frames are still arriving when SIGTERM comes (whether the supervisor's receive queue
also overflows depends on how busy the host is: the report counts it in `dropped`, printed here).
The post-stop drain used to be `while recv(0) is not None`, unbounded while a stream lasts; it is now
bounded (supervisor.process.DRAIN_MAX_S / DRAIN_MAX_FRAMES) and the exit no longer waits for Zenoh's
teardown (supervisor.cli.leave). On this host the old code also stopped under this flood (its loop
keeps up often enough to see an empty queue), so this is a guard, not a reproduction of the CI flake.
The bound (20 s) is generous: it is about ending at all, not about speed.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.ports import free_port

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

ROOT = Path(__file__).resolve().parents[1]
STOP_BOUND_S = 20.0
FLOODERS = 3   # processes, one put loop each

FLOODER = r"""
import sys, threading, zenoh
from bus.codec import encode
from bus.frames import TickTimingFrame
from bus.raw import to_wire
from bus.transports.zenoh import session_config
s = zenoh.open(session_config("peer", connect=[sys.argv[1]]))
payloads = [to_wire(encode(TickTimingFrame(1, (5, 6, 7, 8), k % 256))) for k in range(256)]
pub = s.declare_publisher("redbot/1/status")
def flood():
    k = 0
    while True:
        pub.put(payloads[k & 255]); k += 1
threading.Thread(target=flood, daemon=True).start()
print("FLOODING", flush=True)
sys.stdin.readline()
"""





def test_sigterm_ends_a_flooded_supervisor_and_the_report_is_written(procs, tmp_path):
    port = free_port()
    report = tmp_path / "report.json"
    sup = subprocess.Popen([sys.executable, "-m", "supervisor", "--listen", f"tcp/127.0.0.1:{port}",
                            "--report", str(report)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           cwd=ROOT)
    procs.append(sup)
    assert sup.stdout.readline().strip() == "READY supervisor", sup.stderr.read()
    for _ in range(FLOODERS):
        flood = subprocess.Popen([sys.executable, "-c", FLOODER, f"tcp/127.0.0.1:{port}"], stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True, cwd=ROOT)
        procs.append(flood)
        assert flood.stdout.readline().strip() == "FLOODING"
    time.sleep(3.0)
    t_sig_ns = time.monotonic_ns()
    sup.send_signal(signal.SIGTERM)
    try:
        rc = sup.wait(STOP_BOUND_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"supervisor still running {STOP_BOUND_S:g} s after SIGTERM while frames keep coming")
    assert rc == 0, sup.stderr.read()
    r = json.loads(report.read_text())
    assert r["streams"]["TICK_TIMING"]["received"] > 1000
    assert r["last_rx_ns"] > t_sig_ns - 500_000_000   # frames were still coming in when the signal came
    print(f"flood: {r['streams']['TICK_TIMING']['received']} frames received, {r['transport']['dropped']} dropped")
