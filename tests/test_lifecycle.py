"""common.lifecycle.run_role: a role that hangs in its loop or its close after SIGTERM still writes its
report (marked stuck_at_stop, with the main thread's stack) and leaves; a role that stops cleanly is
not marked. Real processes and real signals."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.lifecycle import STOP_REPORT_S

ROOT = Path(__file__).resolve().parents[1]
ROLE = """
import sys, threading, time
from common.lifecycle import Role, run_role

HANG = sys.argv[1]   # "none", "loop" (ignores the stop), "close" (blocks in close)

class Demo(Role):
    name = "demo"
    def __init__(self):
        self.ticks = 0
    def loop(self, stop):
        while HANG == "loop" or not stop.is_set():
            self.ticks += 1
            time.sleep(0.01)
    def close(self):
        if HANG == "close":
            threading.Event().wait()     # a library's teardown that never returns
    def report(self):
        return {"ticks": self.ticks}

run_role(Demo(), sys.argv[2], json_out=True)
"""


def _run(hang: str, report: Path) -> tuple[int, list[dict], str, float]:
    p = subprocess.Popen([sys.executable, "-c", ROLE, hang, str(report)], cwd=ROOT, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.readline().strip() == "READY demo"
    time.sleep(0.3)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        out, err = p.communicate(timeout=STOP_REPORT_S + 20)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        raise AssertionError(f"{hang}: did not leave after SIGTERM; stderr {err[-2000:]}") from None
    wall = time.monotonic() - t0
    return p.returncode, [json.loads(ln) for ln in out.splitlines() if ln.startswith("{")], err, wall


def test_a_clean_stop_is_not_marked(tmp_path):
    rc, lines, err, wall = _run("none", tmp_path / "r.json")
    assert rc == 0 and len(lines) == 1, err
    assert lines[0]["ticks"] > 0 and "stuck_at_stop" not in lines[0]
    assert json.loads((tmp_path / "r.json").read_text()) == lines[0]
    assert wall < STOP_REPORT_S   # it did not wait for the watch


@pytest.mark.parametrize("hang", ["loop", "close"])
def test_a_role_stuck_after_the_stop_still_reports_and_leaves(tmp_path, hang):
    rc, lines, err, wall = _run(hang, tmp_path / "r.json")
    assert rc == 1, err
    assert len(lines) == 1, (lines, err)              # one report: the watch's, not a second from main
    rep = lines[0]
    assert rep["role"] == "demo" and rep["ticks"] > 0
    stuck = rep["stuck_at_stop"]
    assert stuck["phase"] == hang and stuck["after_s"] == STOP_REPORT_S
    assert any(("in loop" if hang == "loop" else "in close") in ln for ln in stuck["stack"]), stuck["stack"]
    assert json.loads((tmp_path / "r.json").read_text()) == rep   # the file too
    assert f"still in {hang}" in err and "Thread 0x" in err       # every thread's stack on stderr
    assert STOP_REPORT_S - 0.5 < wall < STOP_REPORT_S + 10


WAITER = """
import sys
from common.lifecycle import Stop
stop = Stop().install()
print("READY", flush=True)
n = 0
while not stop.wait(0):    # the main thread inside the Event's lock most of the time
    n += 1
print("stopped", n, flush=True)
"""


def test_sigterm_while_the_main_thread_waits_on_the_stop_never_deadlocks():
    """A handler that set the Event itself deadlocked here in about half the runs: the signal lands while the
    main thread holds the Event's lock inside wait()."""
    for run in range(8):
        p = subprocess.Popen([sys.executable, "-c", WAITER], cwd=ROOT, text=True, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE)
        assert p.stdout.readline().strip() == "READY"
        time.sleep(0.2)
        p.send_signal(signal.SIGTERM)
        try:
            out, err = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            raise AssertionError(f"run {run}: still waiting 10 s after SIGTERM; stderr {err[-1500:]}") from None
        assert p.returncode == 0 and out.startswith("stopped"), (run, out, err)


RAISER = """
import time
from common.lifecycle import STOP_REPORT_S, Role, run_role

class Broken(Role):
    name = "broken"
    def loop(self, stop):
        raise RuntimeError("the loop failed")
    def report(self):
        return {}

try:
    run_role(Broken(), None, json_out=True)
except RuntimeError as e:
    print("raised", e, flush=True)
time.sleep(STOP_REPORT_S + 1.0)   # the end watch must not take an error for a hang and end the process
print("alive", flush=True)
"""


def test_a_role_whose_loop_raises_is_ended_by_the_error_not_by_the_end_watch():
    p = subprocess.run([sys.executable, "-c", RAISER], cwd=ROOT, text=True, capture_output=True,
                       timeout=STOP_REPORT_S + 30)
    lines = p.stdout.splitlines()
    assert lines[-2:] == ["raised the loop failed", "alive"] and p.returncode == 0, (p.stdout, p.stderr)
    assert "stuck_at_stop" not in p.stdout
