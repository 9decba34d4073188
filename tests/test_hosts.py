"""bus/hosts.py: clock announcements between real processes. A process in its own time namespace
(`unshare --time --monotonic 1000`, whose CLOCK_MONOTONIC really is 1000 s ahead) stands for a
role on another host: its clock must be reported as different, a plain process's as the same."""
from __future__ import annotations

import shutil
import subprocess
import sys
import time

import pytest
import zenoh

from bus import hosts
from bus.transports.zenoh import session_config

ANNOUNCER = r"""
import sys, time, zenoh
from bus.transports.zenoh import session_config
from bus import hosts
s = zenoh.open(session_config("peer", connect=[sys.argv[1]]))
tok = hosts.announce(s, 1, sys.argv[2])
print("MONO", time.monotonic(), flush=True)
sys.stdin.readline()
"""


def _time_ns_missing() -> str | None:
    if shutil.which("unshare") is None:
        return "util-linux `unshare` not found"
    r = subprocess.run(["unshare", "--time", "--monotonic", "1000", "--fork", "true"], capture_output=True, text=True)
    return None if r.returncode == 0 else f"cannot create a time namespace: {r.stderr.strip()}"


@pytest.fixture
def listener(free_port):
    ep = f"tcp/127.0.0.1:{free_port}"
    s = zenoh.open(session_config("peer", listen=[ep]))
    procs: list[subprocess.Popen] = []
    yield s, ep, procs
    for p in procs:
        p.kill()
        p.wait()
    s.close()


def _announcer(ep: str, role: str, prefix: list[str]) -> subprocess.Popen:
    p = subprocess.Popen([*prefix, sys.executable, "-c", ANNOUNCER, ep, role], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    return p


def test_other_time_namespace_is_a_different_clock_same_host_is_the_same(listener):
    missing = _time_ns_missing()
    if missing:
        pytest.skip(missing)
    s, ep, procs = listener
    procs.append(_announcer(ep, "controller", ["unshare", "--time", "--monotonic", "1000", "--fork"]))
    procs.append(_announcer(ep, "plant", []))
    mono = {}
    for p, role in zip(procs, ("controller", "plant")):
        mono[role] = float(p.stdout.readline().split()[1])
    assert mono["controller"] - time.monotonic() > 900  # the other clock really is not comparable
    deadline = time.monotonic() + 10
    peers = {}
    while time.monotonic() < deadline and set(peers) != {"controller", "plant"}:
        peers = hosts.peer_clocks(s, 1, timeout_s=0.5)
    v = hosts.latency_validity(hosts.clock_id(), peers)
    assert v["controller"] == "different-clock" and v["plant"] == "same-clock"
    assert v["valid"] == {"command_latency": False, "feedback_latency": True, "loop_latency": False}
    assert "controller's own report" in v["latency_clock"]


def test_a_role_that_did_not_announce_is_unknown_never_valid():
    own = hosts.clock_id()
    v = hosts.latency_validity(own, {"plant": [own]})
    assert v["controller"] == "unknown" and v["valid"]["command_latency"] is False and v["valid"]["feedback_latency"]


def test_same_clock_needs_boot_id_and_time_namespace():
    a = hosts.ClockId("b1", "7", "h1")
    assert a.same_clock(hosts.ClockId("b1", "7", "container"))  # a container on this host: same clock
    assert not a.same_clock(hosts.ClockId("b2", "7", "h1"))
    assert not a.same_clock(hosts.ClockId("b1", "8", "h1"))
    assert not hosts.ClockId("", "7").same_clock(hosts.ClockId("", "7"))  # no boot id: never assumed


def test_announcement_keys_round_trip_and_bad_role_is_refused():
    cid = hosts.ClockId("e6fe29ea-ea39", "4026531834", "robot/lab")
    role, back = hosts.parse_key(hosts._key(3, "plant", cid))
    assert role == "plant" and back.boot_id == cid.boot_id and back.time_ns == cid.time_ns
    assert hosts.parse_key("redbot/3/servo/cmd") is None
    with pytest.raises(ValueError, match="allowed"):
        hosts.announce(None, 1, "intruder")


def test_watcher_remembers_a_role_after_its_token_is_gone(listener):
    s, ep, procs = listener
    watcher = hosts.ClockWatcher(s, 1)
    p = _announcer(ep, "plant", [])
    procs.append(p)
    p.stdout.readline()
    deadline = time.monotonic() + 10
    while "plant" not in watcher.clocks() and time.monotonic() < deadline:
        time.sleep(0.05)
    p.stdin.write("\n")
    p.stdin.flush()
    p.wait(10)
    time.sleep(0.3)
    assert hosts.peer_clocks(s, 1, timeout_s=0.5).get("plant") is None  # gone now
    assert watcher.clocks()["plant"] == [hosts.clock_id()]  # but remembered, with this host's clock
    watcher.close()
