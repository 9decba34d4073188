"""`redbot-hil run`: three real role processes over real Zenoh on loopback, the report, bad input, clean stops."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.roleargs import RUN_FILE

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

RUN = [sys.executable, "-m", "redbot_hil", "run"]
REDBOT_HIL = str(Path(sys.executable).with_name("redbot-hil"))   # the console script README's commands use
REQUIRED_KEYS = ("distance_m", "fell", "duration_s", "ticks", "missed_ticks", "tick_lateness_us", "latency_us",
                 "loop_latency_us", "command_jitter_us", "frames_sent", "frames_received", "frames_lost",
                 "watchdog_events", "deadline_misses", "late_commands", "streams", "latency_clock")


def children_of(pid: int) -> list[int]:
    """PIDs whose parent is pid (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:   # a zombie is gone for our purpose (it runs nothing) but should have been reaped by its parent
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


@pytest.fixture
def run_proc(tmp_path):
    """Start `redbot-hil run ...` in a scratch directory (its run file goes there) and end it (and any role it
    left) by PID in teardown."""
    started: list[subprocess.Popen] = []
    roles: set[int] = set()

    def start(*args: str) -> subprocess.Popen:
        p = subprocess.Popen([*RUN, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        started.append(p)
        return p

    start.roles = roles
    yield start
    for p in started:
        roles.update(children_of(p.pid))
        if p.poll() is None:
            p.kill()
            p.wait()
    for pid in roles:
        if not gone(pid):
            os.kill(pid, signal.SIGKILL)


def test_a_short_realtime_run_reports_every_figure(run_proc):
    p = run_proc("--seconds", "5", "--json")
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, out                   # one JSON object, nothing else on stdout
    r = json.loads(lines[0])
    for k in REQUIRED_KEYS:
        assert k in r, k
    for k in ("tick_lateness_us", "latency_us", "loop_latency_us"):
        assert {"p50", "p99", "max"} <= set(r[k]) and r[k]["count"] > 0, k
    # every role announced its clock (bus/hosts.py): one host, one clock, every latency figure valid
    assert r["latency_clocks"] == {"controller": "same-clock", "plant": "same-clock"}
    assert r["latency_valid"] == dict.fromkeys(("command_latency_us", "feedback_latency_us", "latency_us",
                                                "loop_latency_us"), True) and r["latency_na"] == {}
    # the controller ran for the asked 5 s (it is stopped after them), the supervisor saw commands meanwhile
    assert 5.0 <= r["roles"]["controller"]["report"]["duration_s"] < 30.0
    assert 0 < r["duration_s"] <= r["roles"]["controller"]["report"]["duration_s"] + 0.5
    # loopback TCP is reliable: nothing lost, every stream seen, nobody restarted
    assert r["frames_lost"] == 0, r["streams"]
    assert r["frames_sent"] == r["frames_received"]
    for name in ("SERVO_CMD_0", "SERVO_CMD_1", "FEEDBACK_0", "FEEDBACK_1", "BODY_STATE", "TICK_TIMING"):
        assert r["streams"][name]["received"] > 0 and r["streams"][name]["restarts"] == 0, name
    # every tick the controller timed reached the supervisor (but the last partial batch of < 4), and
    # a tick late by more than a period for the supervisor (whole us) is one for the controller (ns)
    ctrl = r["roles"]["controller"]["report"]
    assert 0 <= ctrl["tick_lateness_us"]["count"] - r["ticks"] < 4
    assert r["missed_ticks_timing"] <= ctrl["missed_ticks"]
    # the controller's wake-up figures (cyclictest's measure) reach the report: wake-ups + caught-up ticks = ticks
    assert ctrl["wakeup_lateness_us"]["count"] + ctrl["ticks_caught_up"] == ctrl["ticks"]
    assert ctrl["wakeups_late_1ms"] <= ctrl["missed_ticks"]
    assert r["fell"] is False and r["distance_m"] is not None
    # every command the plant answered was matched to its feedback
    assert r["loop_latency_us"]["count"] >= r["streams"]["FEEDBACK_0"]["received"] - 2
    assert all(codes == [0] for codes in (r["roles"][k]["exit_codes"] for k in ("supervisor", "plant", "controller")))
    assert all(gone(r["roles"][k]["pid"]) for k in ("supervisor", "plant", "controller"))


def _bad(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*RUN, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, needle", [
    (("--transport", "carrier-pigeon"), "--transport"),
    (("--plant", "gazebo"), "--plant"),
    (("--plant", "fmu:/nonexistent/robot.fmu"), "does not exist"),
    (("--params", "/nonexistent/params.json"), "--params"),
    (("-o", "controller.tick_hz=-5"), "controller.tick_hz"),
    (("-o", "plant.watchdog_periods=0"), "plant.watchdog_periods"),
    (("--seconds", "0"), "--seconds"),
    (("--mode", "fast"), "--mode"),
    (("--viewer",), "--viewer"),
    (("--video", "out.mp4"), "--video"),
])
def test_bad_input_is_one_line_and_exit_code_2(args, needle):
    env_display = os.environ.get("DISPLAY")
    if args == ("--viewer",) and env_display:
        pytest.skip("a display exists here: --viewer is not a bad-input case")
    r = _bad("--seconds", "1", *args) if "--seconds" not in args else _bad(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_a_params_file_that_is_not_one_is_refused(tmp_path):
    bad = tmp_path / "params.json"
    bad.write_text('{"format": "something else"}')
    r = _bad("--seconds", "1", "--params", str(bad))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "params" in r.stderr


def test_a_port_in_use_is_refused_before_any_process_starts():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        free = []
        for _ in range(2):
            t = socket.socket()
            t.bind(("127.0.0.1", 0))
            free.append(t)
        ports = [busy] + [t.getsockname()[1] for t in free]
        for t in free:
            t.close()
        r = _bad("--seconds", "1", "--ports", ",".join(map(str, ports)))
    assert r.returncode == 2 and f"port {busy}" in r.stderr and "in use" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_role_that_refuses_its_input_gives_exit_code_2(run_proc):
    # a servo the model lacks: only the plant can tell (when it builds the model); it exits 2 before
    # READY and run ends the role already running
    p = run_proc("--seconds", "2", "-o", 'servos=[{name="tail"}]')
    out, err = p.communicate(timeout=180)
    assert p.returncode == 2, (out, err)
    line, = err.strip().splitlines()
    assert line.startswith("redbot-hil run: error: plant: --plant mujoco: servos ['tail']"), line
    assert "Traceback" not in err
    run_proc.roles.update(children_of(p.pid))
    assert children_of(p.pid) == []


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupting_run_ends_every_role_and_prints_the_partial_report(run_proc, sig, code, tmp_path):
    p = run_proc("--seconds", "120", "--json")
    deadline = time.monotonic() + 120
    kids: list[int] = []
    while time.monotonic() < deadline:          # wait until all three roles run
        kids = children_of(p.pid)
        if len(kids) >= 3 and all(Path(f"/proc/{k}/cmdline").exists() for k in kids):
            break
        time.sleep(0.2)
    assert len(kids) >= 3, "the roles never started"
    run_proc.roles.update(kids)
    _wait_for(tmp_path / RUN_FILE, p)          # every role READY
    time.sleep(1.0)
    p.send_signal(sig)
    out, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert all(gone(k) for k in kids)
    r = json.loads(out)                          # one JSON line: the partial report
    assert r["interrupted"]["signal"] == signal.Signals(sig).name and r["interrupted"]["during"] == "the run"
    assert 0.5 < r["interrupted"]["after_s"] < 60 and r["frames_received"] > 0 and r["distance_m"] is not None
    assert not (tmp_path / RUN_FILE).exists()


def _wait_for(path: Path, p: subprocess.Popen, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, "the roles never became ready"
        time.sleep(0.2)


def test_readme_set_reaches_a_run_in_the_same_directory_and_ctrl_c_prints_the_partial_report(run_proc, tmp_path):
    from common.config import load_config

    p = run_proc("--seconds", "120")
    _wait_for(tmp_path / RUN_FILE, p)
    peers = load_config(tmp_path / RUN_FILE).transport.zenoh.peers   # the run file is a config file
    assert set(peers) == {"supervisor", "plant", "controller"}
    tool = dict(capture_output=True, text=True, cwd=tmp_path, timeout=120)
    # README's command, exactly as written
    r = subprocess.run([REDBOT_HIL, "set", "--freq", "2.0", "--phase", "45", "--wait", "10"], **tool)
    assert r.returncode == 0 and "answers: accepted, swapped" in r.stdout, (r.stdout, r.stderr)
    r = subprocess.run([REDBOT_HIL, "dump", "--count", "5"], **tool)
    assert r.returncode == 0 and len(r.stdout.splitlines()) == 5, r.stderr
    r = subprocess.run([REDBOT_HIL, "record", str(tmp_path / "r.log"), "--count", "5"], **tool)
    assert r.returncode == 0 and (tmp_path / "r.log").stat().st_size > 0, r.stderr
    # a second run in the same directory would take the run file: refused
    r = subprocess.run([REDBOT_HIL, "run", "--seconds", "1"], **tool)
    assert r.returncode == 2 and "another `redbot-hil run` is running there" in r.stderr, r.stderr
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert out.splitlines()[0].startswith("interrupted after ") and "(SIGINT): partial report" in out.splitlines()[0]
    assert out.splitlines()[1].startswith("walked ")
    assert f"roles ready: supervisor {peers['supervisor']}, plant {peers['plant']}" in err
    assert not (tmp_path / RUN_FILE).exists()
    # the run has ended: set says where it looked and fails
    r = subprocess.run([REDBOT_HIL, "set", "--freq", "2.0", "--phase", "45"], **tool)
    assert r.returncode == 1 and "no controller of robot 1 subscribed" in r.stderr, r.stderr


def test_plain_run_prints_a_table_writes_plots_and_a_video(run_proc, tmp_path):
    from redbot_hil.run import gl_backend

    gif = tmp_path / "walk.gif"
    video = ["--video", str(gif)] if gl_backend() is not None else []   # checked apart below
    p = run_proc("--seconds", "2", "--plot", str(tmp_path / "plots"), *video)
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("walked ") and "did not fall" in lines[0], out      # the verdict first
    assert lines[1].startswith("gait      1.5 Hz, knee lag 45 deg") and lines[2].startswith("mode      realtime")
    assert f"wrote {tmp_path / 'plots' / 'latency_histogram.png'}" in lines
    assert "tick lateness p99" in out and "frames sent / received / lost" in out
    assert "controller wake-up lateness p50 / p99 / max" in out and "caught up without sleeping" in out
    for name in ("latency_histogram.png", "tick_lateness.png"):
        assert (tmp_path / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (tmp_path / "plots" / name).stat().st_size > 1000
    if not video:
        pytest.skip("no offscreen GL backend (EGL or OSMesa) for MuJoCo on this host: --video not checked")
    from PIL import Image

    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 10     # 25 fps over the answered commands


def test_supervisor_alone_reports_an_empty_bus_and_refuses_a_busy_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = subprocess.run([sys.executable, "-m", "supervisor", "--seconds", "0.5", "--json",
                        "--listen", f"tcp/127.0.0.1:{port}"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    ready, line = r.stdout.strip().splitlines()
    assert ready == "READY supervisor"
    rep = json.loads(line)
    assert rep["frames_received"] == 0 and rep["ticks"] == 0 and rep["distance_m"] is None
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "supervisor", "--seconds", "0.5", "--listen", f"tcp/127.0.0.1:{busy}"],
                           capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "in use" in r.stderr, r.stderr


def test_lockstep_run_answers_every_command(run_proc):
    p = run_proc("--mode", "lockstep", "--seconds", "2", "--json")
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    r = json.loads(out)
    assert r["run"]["mode"] == "lockstep" and r["config"]["mode"] == "lockstep"
    n = 2 * r["config"]["command_hz"]                      # S seconds of plant time, one command per period
    assert r["streams"]["SERVO_CMD_0"]["received"] == n
    assert r["streams"]["FEEDBACK_0"]["received"] == n and r["loop_latency_us"]["count"] == n
    assert r["frames_lost"] == 0 and r["watchdog_events"] == 0
    assert r["ticks"] == 0                                 # no deadlines in lock step, so no TICK_TIMING
    assert r["roles"]["plant"]["report"]["sim_time_s"] == pytest.approx(2.0)


@pytest.mark.skipif(Path("/sys/class/net/vcan0").exists(), reason="vcan0 exists here: --transport can is valid")
def test_can_without_a_can_channel_is_refused():
    r = _bad("--seconds", "1", "--transport", "can")
    assert r.returncode == 2 and "vcan0" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cyclictest_baseline_measures_its_window():
    import shutil

    from supervisor.baseline import Cyclictest

    if shutil.which("cyclictest") is None:
        pytest.skip("rt-tests (cyclictest) is not installed")
    c = Cyclictest(interval_us=1000)
    c.start()
    time.sleep(1.5)
    b = c.stop()
    assert b["available"] is True, b
    assert 0 < b["samples"] <= b["wakeups_expected"] + 5
    assert b["p50_us"] is not None and b["p50_us"] <= b["max_us"]
    assert c.proc.poll() is not None                    # ended with the window


def test_an_fmu_the_plant_cannot_use_is_refused(tmp_path):
    fmu = tmp_path / "robot.fmu"
    fmu.write_bytes(b"not a zip")
    r = _bad("--seconds", "1", "--plant", f"fmu:{fmu}", timeout=120)
    assert r.returncode == 2, r.stderr
    line, = r.stderr.strip().splitlines()
    assert "plant" in line and "fmu" in line.lower() and "Traceback" not in r.stderr
