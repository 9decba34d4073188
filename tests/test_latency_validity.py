"""Which latency figures the supervisor reports, from the roles' clock announcements (bus/hosts.py).

The supervisor in its own time namespace (`unshare --time --monotonic 1000`: its CLOCK_MONOTONIC
really is 1000 s ahead of the other roles') stands for a supervisor on another host: its one-way
and loop latency figures must be null with a reason, its clock-free figures (tick lateness, jitter,
frames) still there, and the controller's own loop latency (one clock) still reported.
The normal case (every role on this host: figures present and valid) is in tests/test_run.py.
"""
from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bus import hosts
from common.ports import free_port
from supervisor.process import apply_latency_validity
from supervisor.report import print_table

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

ROOT = Path(__file__).resolve().parents[1]
READY_TIMEOUT_S = 90.0
ONE_WAY = ("command_latency_us", "feedback_latency_us", "latency_us", "loop_latency_us")


def _time_ns_missing() -> str | None:
    if shutil.which("unshare") is None:
        return "util-linux `unshare` not found"
    r = subprocess.run(["unshare", "--time", "--monotonic", "1000", "--fork", "true"], capture_output=True, text=True)
    return None if r.returncode == 0 else f"cannot create a time namespace (unshare --time): {r.stderr.strip()}"


def _report(**figures) -> dict:
    return {k: {"count": 3, "p50": 10.0, "p99": 20.0, "max": 30.0} for k in ONE_WAY} | figures


def test_a_controller_on_another_clock_nulls_command_and_loop_latency_with_a_reason():
    own = hosts.clock_id()
    other = hosts.ClockId(own.boot_id, own.time_ns + "1", "elsewhere")
    r = apply_latency_validity(_report(), hosts.latency_validity(own, {"controller": [other], "plant": [own]}))
    assert r["command_latency_us"] is None and r["loop_latency_us"] is None and r["latency_us"] is None
    assert r["feedback_latency_us"]["count"] == 3                    # the plant shares the clock: kept
    assert r["latency_valid"] == {"command_latency_us": False, "feedback_latency_us": True, "latency_us": False,
                                  "loop_latency_us": False}
    assert "controller runs on another clock" in r["latency_na"]["loop_latency_us"]
    assert set(r["latency_na"]) == {"command_latency_us", "latency_us", "loop_latency_us"}
    buf = io.StringIO()
    print_table(r, file=buf)
    lines = {ln.split("│")[1].strip(): ln.split("│")[2].strip() for ln in buf.getvalue().splitlines() if ln.count("│") >= 3}
    assert lines["loop latency p50 / p99 / max (us)"].startswith("n/a (controller runs on another clock")
    assert lines["one-way latency p50 / p99 / max (us)"].startswith("n/a (")


def test_a_role_that_never_announced_is_not_valid_and_can_is_an_assumption():
    own = hosts.clock_id()
    r = apply_latency_validity(_report(), hosts.latency_validity(own, {"controller": [own]}))
    assert r["feedback_latency_us"] is None and "plant did not announce" in r["latency_na"]["feedback_latency_us"]
    assert r["command_latency_us"] is not None
    can = apply_latency_validity(_report(), hosts.assumed_single_host("can"))
    assert all(can["latency_valid"].values()) and can["latency_na"] == {}
    assert can["latency_clock"].startswith("assumed: CAN, single host")


# -- real processes --------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, ValueError, IndexError):
                pass
    return out


class Role:
    def __init__(self, argv: list[str]):
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.out: list[str] = []
        self.err: list[str] = []
        self.ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=lambda: self.err.extend(ln.rstrip() for ln in self.p.stderr), daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.out.append(line.rstrip())
            if line.startswith("READY"):
                self.ready.set()

    def wait_ready(self) -> None:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not self.ready.wait(0.05):
            assert self.p.poll() is None and time.monotonic() < deadline, self.err[-5:]

    def pids(self) -> list[int]:
        return [self.p.pid, *_children(self.p.pid)]   # unshare --fork: the role is its child

    def stop(self) -> int:
        for pid in reversed(self.pids()):
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        return self.p.wait(30)

    def json_line(self) -> dict:
        time.sleep(0.1)
        return json.loads(next(ln for ln in reversed(self.out) if ln.startswith("{")))


@pytest.fixture
def roles():
    started: list[Role] = []
    yield started
    for r in started:
        for pid in r.pids():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        r.p.wait()


def test_supervisor_on_another_clock_reports_no_one_way_latency_but_the_controller_its_loop(roles):
    missing = _time_ns_missing()
    if missing:
        pytest.skip(missing)
    ports = {r: free_port() for r in ("supervisor", "plant", "controller")}

    def argv(role: str) -> list[str]:
        a = [sys.executable, "-m", role, "--json", "--listen", f"tcp/127.0.0.1:{ports[role]}"]
        return a + [x for o in ports if o != role for x in ("--connect", f"tcp/127.0.0.1:{ports[o]}")]

    sup = Role(["unshare", "--time", "--monotonic", "1000", "--fork", *argv("supervisor")])
    roles.append(sup)
    sup.wait_ready()
    plant = Role(argv("plant"))
    roles.append(plant)
    plant.wait_ready()
    ctrl = Role(argv("controller") + ["--seconds", "3"])
    roles.append(ctrl)
    ctrl.wait_ready()
    assert ctrl.p.wait(60) == 0, ctrl.err[-5:]
    assert plant.stop() == 0 and sup.stop() == 0, sup.err[-5:]
    r, c = sup.json_line(), ctrl.json_line()
    assert r["latency_clocks"] == {"controller": "different-clock", "plant": "different-clock"}
    for key in ONE_WAY:
        assert r[key] is None and r["latency_valid"][key] is False, key
        assert "another clock" in r["latency_na"][key], key
    assert r["streams"]["FEEDBACK_0"]["received"] > 50       # the frames did arrive: only the clocks differ
    assert r["tick_lateness_us"]["count"] > 0 and r["command_jitter_us"]["count"] > 0   # clock-free figures stay
    assert c["loop_latency_us"]["count"] > 50 and c["loop_latency_us"]["p50"] > 0  # the controller's own round trip
