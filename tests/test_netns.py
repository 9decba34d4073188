"""Several hosts through a Zenoh router, made from network namespaces by this test.

Three namespaces joined by veth pairs (router <-> controller, router <-> plant) with private
addresses that exist only inside them; the router (and the supervisor, its client over the
router namespace's loopback) in the first, the controller and the plant in the other two. All
roles are Zenoh clients of `redbot-hil router`. Namespaces share the host's CLOCK_MONOTONIC, so
the test and every role measure on one clock (common.clock).

- closed loop: 10 s (plant time, lock step: the same commands on both sides whatever the load of
  this shared host) across the namespaces walks as far as the same loop on one host's loopback
  (within 10 %), the supervisor counts zero lost frames and reports loop latency;
- router kill -9 + restart mid-run: plant and controller rejoin by themselves within 2 s of the
  new router's READY (first command at the plant, first feedback at the controller, from their
  --record logs), the plant's watchdog tripped during the gap (counted);
- secured profile (redbot-hil certs): clients without valid credentials cannot connect, an
  authenticated but unauthorised client can neither put servo commands nor receive them (the
  plant's log holds none from it), the authorised controller still drives the plant.

Namespaces (and with them the veth pairs) and processes are removed in teardown, also on failure.
Needs root and iproute2's `ip netns`; skipped with the missing piece named otherwise.
"""
from __future__ import annotations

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

from bus.ids import Function, split_id
from bus.recording import read_log
from common.clock import NS_PER_S, now_ns

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

PY = sys.executable
TAG = f"rb{os.getpid() % 100000}"
NS = {"router": f"{TAG}-r", "controller": f"{TAG}-c", "plant": f"{TAG}-p"}
# router side .1, the other end .2; 10.201.1.0/24 to the controller, 10.201.2.0/24 to the plant
ADDR = {"controller": ("10.201.1.1", "10.201.1.2"), "plant": ("10.201.2.1", "10.201.2.2")}
PORT = 7447
READY_TIMEOUT_S = 90.0
WALK_S = 10.0


def _missing() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which("ip") is None:
        return "iproute2 `ip` command not found"
    probe = f"{TAG}-probe"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode != 0:
        return f"`ip netns add` failed: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _ip(*args: str) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip()}")


def _teardown_netns() -> None:
    for ns in NS.values():
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.fixture(scope="module")
def netns():
    missing = _missing()
    if missing:
        pytest.skip(missing)
    _teardown_netns()
    try:
        for ns in NS.values():
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        for role, (r_addr, o_addr) in ADDR.items():
            a, b = f"v{role[0]}r", f"v{role[0]}o"
            _ip("link", "add", a, "netns", NS["router"], "type", "veth", "peer", "name", b, "netns", NS[role])
            _ip("-n", NS["router"], "addr", "add", f"{r_addr}/24", "dev", a)
            _ip("-n", NS[role], "addr", "add", f"{o_addr}/24", "dev", b)
            _ip("-n", NS["router"], "link", "set", a, "up")
            _ip("-n", NS[role], "link", "set", b, "up")
        yield NS
    finally:
        _teardown_netns()
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(ns in left for ns in NS.values()), left


class Proc:
    """One role process (optionally inside a namespace); stdout lines collected by a thread."""

    def __init__(self, name: str, argv: list[str], ns: str | None = None):
        prefix = ["ip", "netns", "exec", ns] if ns else []
        self.name = name
        self.p = subprocess.Popen(prefix + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  cwd=Path(__file__).resolve().parents[1])
        self.lines: list[str] = []
        self.err: list[str] = []
        self._ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("READY"):
                self._ready.set()

    def _read_err(self) -> None:
        for line in self.p.stderr:
            self.err.append(line.rstrip("\n"))

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> int:
        """common.clock time at which READY was seen."""
        deadline = time.monotonic() + timeout_s
        while not self._ready.wait(0.05):
            if self.p.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"{self.name} not ready (exit {self.p.poll()}): {self.err[-8:]}")
        return now_ns()

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 10.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        time.sleep(0.1)  # reader threads finish the last lines
        return self.p.returncode

    def json_line(self, prefix: str = "{") -> dict:
        for line in reversed(self.lines):
            if line.startswith(prefix):
                return json.loads(line)
        raise AssertionError(f"{self.name}: no JSON line in stdout {self.lines[-5:]} stderr:\n" + "\n".join(self.err[-80:]))

    def plant_summary(self) -> dict:
        return self.json_line('{"role": "plant"')


class Loop:
    """Router + supervisor + plant + controller, every role a Zenoh client of the router."""

    def __init__(self, tmp: Path, *, netns: bool, robot_id: int = 1, secured: dict | None = None):
        self.tmp, self.netns, self.robot_id, self.secured = tmp, netns, robot_id, secured or {}
        self.procs: dict[str, Proc] = {}
        if netns:
            self.ns = dict(NS, supervisor=NS["router"])
            self.listen = [f"tcp/{ADDR['controller'][0]}:{PORT}", f"tcp/{ADDR['plant'][0]}:{PORT}", f"tcp/127.0.0.1:{PORT}"]
            self.connect = {"controller": f"tcp/{ADDR['controller'][0]}:{PORT}", "plant": f"tcp/{ADDR['plant'][0]}:{PORT}",
                            "supervisor": f"tcp/127.0.0.1:{PORT}"}
        if self.secured:
            self.listen = [ep.replace("tcp/", "tls/") for ep in self.listen]
            self.connect = {k: v.replace("tcp/", "tls/") for k, v in self.connect.items()}

    def _role_args(self, role: str) -> list[str]:
        args = ["--robot-id", str(self.robot_id), "--zenoh-mode", "client", "--connect", self.connect[role]]
        if role in self.secured:
            args += ["-o", f"transport.zenoh.zenoh_config={json.dumps(str(self.secured[role]))}"]
        return args

    def start_router(self) -> int:
        argv = [PY, "-m", "redbot_hil", "router"]
        for ep in self.listen:
            argv += ["--listen", ep]
        if "router" in self.secured:
            argv += ["-o", f"transport.zenoh.zenoh_config={json.dumps(str(self.secured['router']))}"]
        self.procs["router"] = Proc("router", argv, self.ns["router"])
        return self.procs["router"].wait_ready()

    def start(self, role: str, *extra: str) -> int:
        argv = [PY, "-m", role, "--json", *self._role_args(role), *extra]
        self.procs[role] = Proc(role, argv, self.ns[role])
        return self.procs[role].wait_ready()

    def close(self) -> None:
        for role in ("plant", "controller", "supervisor", "router"):
            if role in self.procs:
                self.procs[role].stop()


def _netns_loop(tmp: Path, **kw) -> Loop:
    return Loop(tmp, netns=True, **kw)


def _loopback_loop(tmp: Path, port: int) -> Loop:
    loop = Loop.__new__(Loop)
    loop.tmp, loop.netns, loop.robot_id, loop.secured, loop.procs = tmp, False, 1, {}, {}
    loop.ns = {"router": None, "controller": None, "plant": None, "supervisor": None}
    loop.listen = [f"tcp/127.0.0.1:{port}"]
    loop.connect = {r: f"tcp/127.0.0.1:{port}" for r in ("controller", "plant", "supervisor")}
    return loop


def _walk(loop: Loop, seconds: float) -> dict:
    """Lock-step walk of `seconds` plant time (router, supervisor, plant, controller; the
    controller ends by itself); the supervisor's report."""
    try:
        loop.start_router()
        loop.start("supervisor", "--json", "--mode", "lockstep")
        loop.start("plant", "--mode", "lockstep")
        loop.start("controller", "--mode", "lockstep", "--seconds", str(seconds))
        assert loop.procs["controller"].p.wait(120) == 0, loop.procs["controller"].err[-5:]
        loop.procs["plant"].stop()
        loop.procs["controller"].stop()
        assert loop.procs["supervisor"].stop() == 0
        return loop.procs["supervisor"].json_line()
    finally:
        loop.close()


def test_closed_loop_across_namespaces_walks_as_on_one_host(netns, tmp_path, free_port):
    across = _walk(_netns_loop(tmp_path), WALK_S)
    local = _walk(_loopback_loop(tmp_path, free_port), WALK_S)
    print(f"distance across namespaces {across['distance_m']:.3f} m, one host {local['distance_m']:.3f} m; "
          f"loop latency p50/p99 across {across['loop_latency_us']['p50']:.0f}/{across['loop_latency_us']['p99']:.0f} us, "
          f"one host {local['loop_latency_us']['p50']:.0f}/{local['loop_latency_us']['p99']:.0f} us")
    assert across["fell"] is False and local["fell"] is False
    assert local["distance_m"] > 0.1
    assert abs(across["distance_m"] - local["distance_m"]) <= 0.10 * abs(local["distance_m"])
    assert across["frames_lost"] == 0, across["streams"]
    assert across["loop_latency_us"]["count"] >= WALK_S * 50  # every command answered (resends count too)
    assert across["loop_latency_us"]["p50"] > 0


def _first_after(log: Path, t_ns: int, functions: set[int]) -> int | None:
    """common.clock time of the first frame of `functions` in a --record log at or after t_ns."""
    times = [f.timestamp_ns for f in read_log(log).frames if split_id(f.can_id)[0] in functions and f.timestamp_ns >= t_ns]
    return min(times) if times else None


def test_router_restart_both_sides_rejoin_and_watchdog_covers_the_gap(netns, tmp_path):
    loop = _netns_loop(tmp_path)
    plant_log, ctrl_log = tmp_path / "plant.log", tmp_path / "controller.log"
    commands = {Function.SERVO_CMD_0, Function.SERVO_CMD_1, Function.SERVO_CMD_2}
    try:
        loop.start_router()
        loop.start("supervisor", "--json")
        loop.start("plant", "--record", str(plant_log))
        loop.start("controller", "--record", str(ctrl_log))
        time.sleep(3.0)
        loop.procs["router"].stop(signal.SIGKILL)
        killed_ns = now_ns()
        time.sleep(0.5)
        ready_ns = loop.start_router()
        time.sleep(3.0)
        loop.procs["plant"].stop()
        loop.procs["controller"].stop()
        loop.procs["supervisor"].stop()
        summary = loop.procs["plant"].plant_summary()
        report = loop.procs["supervisor"].json_line()
    finally:
        loop.close()
    at_plant = _first_after(plant_log, killed_ns, commands)
    at_ctrl = _first_after(ctrl_log, killed_ns, {Function.FEEDBACK_0})
    assert at_plant is not None and at_ctrl is not None, "the loop did not resume after the router restart"
    print(f"router down {(ready_ns - killed_ns) / 1e6:.0f} ms; after its READY: command at plant "
          f"+{(at_plant - ready_ns) / 1e6:.0f} ms, feedback at controller +{(at_ctrl - ready_ns) / 1e6:.0f} ms; "
          f"watchdog events {summary['watchdog_events']}")
    assert at_plant - ready_ns <= 2 * NS_PER_S
    assert at_ctrl - ready_ns <= 2 * NS_PER_S
    assert summary["watchdog_events"] >= 1
    assert report["watchdog_events"] >= 1
    assert summary["applied"] > 4.0 * 50  # about 6 s of 50 Hz commands, less the gap


INTRUDER = r"""
import json, signal, sys, threading, time
import zenoh
from bus.transports.zenoh import session_config
from bus.raw import RawFrame, to_wire
from bus.ids import Function, make_id
zcfg, endpoint, put_s = sys.argv[1], sys.argv[2], float(sys.argv[3])
out = {"opened": False, "sent": 0, "received": 0, "error": None}
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
try:
    s = zenoh.open(session_config("client", connect=[endpoint], zenoh_config=zcfg or None))
    out["opened"] = True
except zenoh.ZError as e:
    out["error"] = str(e).split(" at ")[0]
if out["opened"]:
    def got(sample):
        out["received"] += 1
    sub = s.declare_subscriber("redbot/1/servo/cmd", got, allowed_origin=zenoh.Locality.REMOTE)
    pub = s.declare_publisher("redbot/1/servo/cmd")
    frame = to_wire(RawFrame(make_id(Function.SERVO_CMD_0, 1), bytes([0xDC, 0x05, 0xDC, 0x05, 0, 0, 0, 0]), 0))
    end = time.monotonic() + put_s
    while time.monotonic() < end:
        pub.put(frame); out["sent"] += 1; time.sleep(0.005)
print("PUT-DONE", flush=True)
stop.wait(60)
print(json.dumps(out), flush=True)
"""


def test_secured_profile_only_the_authorised_controller_drives_the_plant(netns, tmp_path):
    from deploy.certs import write_security_profile

    hosts = [ADDR["controller"][0], ADDR["plant"][0], "127.0.0.1"]
    prof = write_security_profile(tmp_path / "certs", router_hosts=hosts, port=PORT)
    foreign = write_security_profile(tmp_path / "foreign", router_hosts=hosts, port=PORT)  # another CA
    ca_only = tmp_path / "ca_only.json5"
    ca_only.write_text(json.dumps({"transport": {"link": {"tls": {"root_ca_certificate": str(prof.ca)}}}}))
    secured = {"router": prof.router_json5, **{r: prof.sessions[f"{r}-1"] for r in ("controller", "plant", "supervisor")}}
    loop = _netns_loop(tmp_path, secured=secured)
    plant_log = tmp_path / "plant.log"
    intruders: dict[str, Proc] = {}
    cases = {"no certificate": ca_only, "other CA": foreign.sessions["controller-1"],
             "operator (not authorised)": prof.sessions["operator-1"]}
    try:
        loop.start_router()
        loop.start("supervisor", "--json")
        loop.start("plant", "--record", str(plant_log))
        for name, zcfg in cases.items():
            intruders[name] = Proc(name, [PY, "-c", INTRUDER, str(zcfg), loop.connect["controller"], "1.5"], NS["controller"])
        for p in intruders.values():
            deadline = time.monotonic() + 30
            while "PUT-DONE" not in p.lines:
                assert p.p.poll() is None and time.monotonic() < deadline, p.err[-5:]
                time.sleep(0.05)
        ctrl_start_ns = now_ns()
        loop.start("controller")
        time.sleep(3.0)
        loop.procs["plant"].stop()
        loop.procs["controller"].stop()
        loop.procs["supervisor"].stop()
        for p in intruders.values():
            p.stop()
        results = {name: p.json_line() for name, p in intruders.items()}
        summary = loop.procs["plant"].plant_summary()
        report = loop.procs["supervisor"].json_line()
    finally:
        for p in intruders.values():
            p.stop(signal.SIGKILL)
        loop.close()
    print(json.dumps(results))
    if "stuck_at_stop" in report:   # reported by the lifecycle's end watch: where the supervisor hung
        print("supervisor stuck at stop:", json.dumps(report["stuck_at_stop"]), *loop.procs["supervisor"].err, sep="\n")
    assert not results["no certificate"]["opened"] and not results["other CA"]["opened"]
    op = results["operator (not authorised)"]
    assert op["opened"] and op["sent"] > 100
    assert op["received"] == 0  # it subscribed to servo/cmd while the controller drove the plant
    cmds = {Function.SERVO_CMD_0, Function.SERVO_CMD_1, Function.SERVO_CMD_2, Function.ESTOP}
    received = [f for f in read_log(plant_log).frames if split_id(f.can_id)[0] in cmds]
    assert [f for f in received if f.timestamp_ns < ctrl_start_ns] == []  # nothing from the intruders
    assert len(received) > 100 and summary["applied"] > 100
    assert report["loop_latency_us"]["count"] > 100
