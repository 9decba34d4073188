"""`redbot-hil router` (deploy/router.py): a real router process on loopback with real client sessions."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
import tomllib

import pytest
import zenoh

from bus.transports.zenoh import session_config
from common.config import load_config
from deploy.router import DEFAULT_LISTEN, profile_path, router_config

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

PY = sys.executable


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "redbot_hil", "router", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _ready(p: subprocess.Popen, timeout_s: float = 30.0) -> str:
    box: list[str] = []
    t = threading.Thread(target=lambda: box.append(p.stdout.readline()), daemon=True)
    t.start()
    t.join(timeout_s)
    return box[0].strip() if box else ""



def test_router_forwards_between_clients_and_stops_on_sigterm(procs, free_port):
    ep = f"tcp/127.0.0.1:{free_port}"
    r = _start(["--listen", ep])
    procs.append(r)
    assert _ready(r) == "READY router"
    a = zenoh.open(session_config("client", connect=[ep]))
    b = zenoh.open(session_config("client", connect=[ep]))
    try:
        got = threading.Event()
        sub = b.declare_subscriber("redbot/1/servo/cmd", lambda s: got.set(), allowed_origin=zenoh.Locality.REMOTE)
        deadline = time.monotonic() + 10
        while not got.is_set() and time.monotonic() < deadline:
            a.put("redbot/1/servo/cmd", b"\x10\x00")
            got.wait(0.05)
        assert got.is_set(), "a client's put did not reach the other client through the router"
        assert len(a.info.routers_zid()) == 1
        sub.undeclare()
    finally:
        a.close()
        b.close()
    r.send_signal(signal.SIGTERM)
    assert r.wait(5) == 0
    assert "Traceback" not in r.stderr.read()


def test_router_on_a_busy_port_is_one_line_and_exit_2(procs, free_port):
    ep = f"tcp/127.0.0.1:{free_port}"
    first = _start(["--listen", ep])
    procs.append(first)
    assert _ready(first) == "READY router"
    second = _start(["--listen", ep])
    procs.append(second)
    assert second.wait(30) == 2
    err = second.stderr.read().strip().splitlines()
    assert len(err) == 1 and err[0].startswith("redbot-hil router: error:") and str(free_port) in err[0]


def test_router_defaults_listen_on_loopback_only():
    cfg = load_config(None, {})
    conf = router_config(cfg)
    import json

    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("listen/endpoints")) == list(DEFAULT_LISTEN) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


@pytest.mark.parametrize("name,mode", [("peer", "peer"), ("client", "client"), ("router", "router")])
def test_shipped_profiles_load_and_bind_nothing_beyond_loopback(name, mode):
    path = profile_path(name)
    cfg = load_config(path, {})
    z = cfg.transport.zenoh
    assert z.mode == mode and z.multicast_scouting is False
    for ep in (*z.listen, *z.connect):
        assert ep.startswith("tcp/127.0.0.1:"), ep
    assert tomllib.loads(path.read_text())  # plain TOML, readable by any tool


def test_unknown_profile_names_the_choices():
    with pytest.raises(ValueError, match="peer, client, router"):
        profile_path("mesh")


def test_router_seconds_ends_it_and_sigterm_does_not_wait_for_the_timer(procs, free_port):
    timed = _start(["--listen", f"tcp/127.0.0.1:{free_port}", "--seconds", "0.5"])
    procs.append(timed)
    assert _ready(timed) == "READY router"
    assert timed.wait(20) == 0
    long = _start(["--listen", f"tcp/127.0.0.1:{free_port}", "--seconds", "3600"])
    procs.append(long)
    assert _ready(long) == "READY router"
    long.send_signal(signal.SIGTERM)
    assert long.wait(10) == 0  # would block for an hour if the --seconds timer kept the process alive


def _health(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "redbot_hil", "health", *args], capture_output=True, text=True, timeout=60)


def test_health_answers_on_the_status_key_of_the_role(procs, free_port):
    from bus.codec import encode
    from bus.frames import PlantStatusFrame, ProcessState, WatchdogState
    from bus.transports import open_transport

    ep = f"tcp/127.0.0.1:{free_port}"
    client = ["--zenoh-mode", "client", "--connect", ep]
    assert _health("--role", "router", *client, "--timeout", "1").returncode == 1  # no router yet
    r = _start(["--listen", ep])
    procs.append(r)
    assert _ready(r) == "READY router"
    assert _health("--role", "router", *client).returncode == 0
    cfg = load_config(None, {"transport.zenoh.mode": "client", "transport.zenoh.connect": [ep]})
    plant_side = open_transport(cfg, "plant", subscribe=())
    stop = threading.Event()

    def publish() -> None:  # a real STATUS_PLANT frame at 10 Hz, as the plant sends it
        while not stop.wait(0.1):
            plant_side.send(encode(PlantStatusFrame(1, ProcessState.RUNNING, WatchdogState.OK, 0, 0, 0)))

    t = threading.Thread(target=publish, daemon=True)
    t.start()
    try:
        ok = _health("--role", "plant", *client)
        assert ok.returncode == 0 and "plant: healthy" in ok.stdout
        missing = _health("--role", "controller", *client, "--timeout", "1")
        assert missing.returncode == 1 and "no status" in missing.stdout
        other = _health("--role", "plant", "--robot-id", "2", *client, "--timeout", "1")
        assert other.returncode == 1  # robot 2's plant is not the one publishing
    finally:
        stop.set()
        t.join()
        plant_side.close()
