"""The plant process (plant/process.py) as a real OS process over real Zenoh on loopback, driven by a small
command sender in the test through the project's transport and codec: READY line, feedback answering each
seq, BODY_STATE, out-of-range pulses rejected and never applied, watchdog trip and resume (timed on plant
time from the --trajectory dump), ESTOP, SIGTERM, bad arguments."""
from __future__ import annotations

import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bus.codec import Decoder, encode, encode_command
from bus.frames import (
    BodyStateFrame,
    EStopFrame,
    FeedbackAssembler,
    FeedbackFrame,
    PlantStatusFrame,
    ProcessState,
    WatchdogState,
)
from bus.ids import Function, make_id
from bus.transports import open_transport
from common.clock import Deadlines
from common.config import load_config
from common.ports import free_port

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

ROBOT = 1
COMMAND_PERIOD_S = 0.02                       # controller.command_hz = 50 (default config)
STAND = (1500, 1500, 1500, 1500)              # hips, knees straight (servo order: l_hip, r_hip, l_knee, r_knee)
CROUCH = (1800, 1800, 2100, 2100)             # hips 30 deg, knees 60 deg (10 us/deg)
WATCHDOG_PERIODS = 10
WAIT_S = 10.0                                 # hang guard for waits on the bus, never a speed claim




class PlantProcess:
    """`python -m plant` listening on its own free port; ended by its PID."""

    def __init__(self, *extra: str):
        self.port = free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "plant", "--listen", f"tcp/127.0.0.1:{self.port}", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 30.0)
        self.ready_line = self.proc.stdout.readline().strip() if ready else ""

    def stop(self) -> tuple[int, str]:
        """SIGTERM; returns (exit code, stderr)."""
        self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        return self.proc.returncode, err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


class Sender:
    """The controller's side of the bus, minimal: sends commands and ESTOPs, collects what the plant publishes."""

    def __init__(self, plant_port: int):
        cfg = load_config(overrides={"transport.zenoh.connect": [f"tcp/127.0.0.1:{plant_port}"], "robot_id": ROBOT})
        self.tr = open_transport(cfg, "controller")
        self.decoder = Decoder(ROBOT)
        self.assembler = FeedbackAssembler(4)
        self.feedback: dict[int, object] = {}
        self.body: dict[int, BodyStateFrame] = {}
        self.status: list[PlantStatusFrame] = []
        self.seq = 0
        assert self.tr.wait_matched([make_id(Function.SERVO_CMD_0, ROBOT)], WAIT_S), "plant never subscribed"

    def close(self) -> None:
        self.tr.close()

    def command(self, pulses_us, enabled=True) -> int:
        """Send one command (encoded without limits, so out-of-range pulses reach the wire); returns its seq."""
        seq = self.seq
        for raw in encode_command(ROBOT, list(pulses_us), enabled, seq):
            self.tr.send(raw)
        self.seq += 1
        return seq

    def estop(self, engage: bool) -> None:
        for _ in range(3):  # ESTOP goes out three times (docs/frames.md)
            self.tr.send(encode(EStopFrame(ROBOT, engage, reason=1)))

    def pump(self, timeout_s: float = 0.0) -> None:
        end = time.monotonic() + timeout_s
        while True:
            raw = self.tr.recv(max(0.0, end - time.monotonic()))
            if raw is None:
                return
            f = self.decoder.decode(raw)
            if isinstance(f, FeedbackFrame):
                fb = self.assembler.add(f)
                if fb is not None:
                    self.feedback[fb.seq] = fb
            elif isinstance(f, BodyStateFrame):
                self.body[f.seq] = f
            elif isinstance(f, PlantStatusFrame):
                self.status.append(f)

    def stream(self, pulses_us, seconds: float) -> list[int]:
        """Commands at the command rate for `seconds`, as a real-time controller would send them."""
        seqs, ticker = [], Deadlines(COMMAND_PERIOD_S)
        for _ in range(round(seconds / COMMAND_PERIOD_S)):
            ticker.wait()
            seqs.append(self.command(pulses_us))
            self.pump(0.0)
        return seqs

    def wait(self, predicate, timeout_s: float = WAIT_S) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.pump(0.02)
        return predicate()

    def last_status(self) -> PlantStatusFrame:
        return self.status[-1]

    def angles_deg(self, seq: int) -> np.ndarray:
        return np.array(self.feedback[seq].angle_deg)


@pytest.fixture(scope="module")
def hold_plant():
    """A real-time plant whose safe state is hold (so only an ESTOP makes it limp), with a sender."""
    p = PlantProcess("-o", 'plant.safe_state="hold"')
    try:
        assert p.ready_line == "READY plant"
        s = Sender(p.port)
        yield p, s
        s.close()
    finally:
        p.kill()


def test_feedback_answers_each_seq_and_body_state_stands(hold_plant) -> None:
    _, s = hold_plant
    seqs = s.stream(STAND, 0.6)
    assert s.wait(lambda: all(k in s.feedback and k in s.body for k in seqs))
    assert s.feedback[seqs[-1]].seq == seqs[-1]
    body = s.body[seqs[-1]]
    assert 170 <= body.height_mm <= 215  # hip axis of the standing RedBot, about 0.2 m
    assert body.contact_left and body.contact_right
    assert np.abs(s.angles_deg(seqs[-1])).max() < 5.0
    assert s.wait(lambda: s.status and s.last_status().watchdog == WatchdogState.OK)
    assert s.last_status().state == ProcessState.RUNNING


def test_out_of_range_pulse_is_counted_and_never_applied(hold_plant) -> None:
    _, s = hold_plant
    s.stream(STAND, 0.3)
    assert s.wait(lambda: s.status)
    rejected0 = s.last_status().rejected
    # knees at 2400 us (> max_us 2300) in group 1; group 0 asks the hips for 30 deg, which must not be applied alone
    bad = []
    for _ in range(25):
        bad.append(s.command((1800, 1800, 2400, 2400)))
        s.pump(COMMAND_PERIOD_S)
    assert s.wait(lambda: s.last_status().rejected >= rejected0 + 25)
    assert s.last_status().rejected == rejected0 + 25  # one rejected frame per bad command
    good = s.command(STAND)
    assert s.wait(lambda: good in s.feedback)
    assert not any(k in s.feedback for k in bad)
    hips_knees = s.angles_deg(good)
    assert np.abs(hips_knees).max() < 5.0, f"a rejected pulse moved a joint: {hips_knees}"


def test_estop_limps_at_once_latches_and_releases(hold_plant) -> None:
    _, s = hold_plant
    crouch = s.stream(CROUCH, 0.8)
    assert s.wait(lambda: crouch[-1] in s.body)
    height_crouch = s.body[crouch[-1]].height_mm
    assert s.angles_deg(crouch[-1])[2:] == pytest.approx([60, 60], abs=5)
    s.estop(True)
    assert s.wait(lambda: s.last_status().state == ProcessState.ESTOP)
    during = s.stream(CROUCH, 0.8)  # answered, not applied: the robot falls limp although safe_state is hold
    assert s.wait(lambda: during[-1] in s.body)
    assert s.body[during[-1]].height_mm < height_crouch - 50
    assert s.last_status().state == ProcessState.ESTOP  # latched while commands keep coming
    s.estop(False)
    assert s.wait(lambda: s.last_status().state == ProcessState.RUNNING)
    after = s.stream(CROUCH, 1.0)
    assert s.wait(lambda: after[-1] in s.body)
    assert s.body[after[-1]].height_mm == pytest.approx(height_crouch, abs=15)
    assert s.angles_deg(after[-1])[2:] == pytest.approx([60, 60], abs=5)


def test_watchdog_trips_after_its_periods_of_plant_time_and_resumes(tmp_path: Path) -> None:
    traj = tmp_path / "rt.npz"
    timeout_s = WATCHDOG_PERIODS * COMMAND_PERIOD_S
    # safe_state limp (default). More periods than the default 3, so that a test sender starved by a loaded host
    # rarely trips it by accident; every trip is accounted for exactly below, accidental or not
    p = PlantProcess("--trajectory", str(traj), "-o", f"plant.watchdog_periods={WATCHDOG_PERIODS}")
    try:
        assert p.ready_line == "READY plant"
        s = Sender(p.port)
        assert s.wait(lambda: s.status)
        assert s.last_status().watchdog == WatchdogState.IDLE
        crouch = s.stream(CROUCH, 0.8)
        assert s.wait(lambda: crouch[-1] in s.body)
        # the sender stops: the plant trips on its own and says so
        assert s.wait(lambda: s.last_status().watchdog == WatchdogState.TRIPPED)
        tripped = s.last_status()
        assert tripped.state == ProcessState.SAFE and tripped.watchdog_events >= 1
        assert s.wait(lambda: s.last_status().sim_time_ms >= tripped.sim_time_ms + 500)
        s.seq, s.assembler = 0, FeedbackAssembler(4)  # a restarted controller: seq from 0 again
        s.body.clear()
        s.feedback.clear()
        first = s.command(CROUCH)  # resume; it was limp meanwhile, so the robot lies low when this is answered
        assert s.wait(lambda: first in s.body)
        assert s.body[first].height_mm < 120  # crouching it stands about 190 mm high
        assert s.wait(lambda: s.last_status().watchdog == WatchdogState.OK)
        again = s.stream(CROUCH, 1.0)
        assert s.wait(lambda: again[-1] in s.body and s.status[-1].rx_ns > s.body[again[-1]].rx_ns)
        assert s.body[again[-1]].height_mm > 170  # driven again: back up
        final = s.last_status()
        s.close()
        rc, err = p.stop()
        assert rc == 0, err
    finally:
        p.kill()
    d = np.load(traj)
    applied, trips, resumes = d["applied_s"], d["watchdog_trip_s"], d["watchdog_resume_s"]
    assert d["seq"].tolist()[: len(crouch)] == crouch
    # on plant time: one trip in every gap between commands of at least timeout_s, exactly timeout_s after the
    # command before it, a resume at the command after it; at most one more after the last command
    gaps = np.flatnonzero(np.diff(applied) >= timeout_s - 1e-9)
    inner, tail = trips[trips < applied[-1]], trips[trips > applied[-1]]
    assert np.allclose(inner, applied[gaps] + timeout_s, rtol=0, atol=1e-9) and len(inner) == len(gaps) >= 1
    assert np.allclose(resumes, applied[gaps + 1], rtol=0, atol=1e-9) and len(resumes) == len(gaps)
    assert len(tail) <= 1 and np.allclose(tail, applied[-1] + timeout_s, rtol=0, atol=1e-9)
    deliberate = applied[len(crouch) - 1] + timeout_s
    assert np.isclose(trips, deliberate, rtol=0, atol=1e-9).sum() == 1
    # the status counts the same trips, and says RUNNING once commands flow again
    assert final.watchdog_events == (trips <= final.sim_time_ms / 1000 + 1e-6).sum()
    assert final.state == ProcessState.RUNNING
    assert "plant: stopped" in err


def test_sigterm_before_any_command_exits_0_with_a_summary(tmp_path: Path) -> None:
    traj = tmp_path / "empty.npz"
    p = PlantProcess("--trajectory", str(traj))
    try:
        assert p.ready_line == "READY plant"
        rc, err = p.stop()
        assert rc == 0, err
        assert err.strip().splitlines()[-1].startswith("plant: stopped: ")
        assert "Traceback" not in err and "internal error" not in err
    finally:
        p.kill()
    with np.load(traj) as t:               # no command answered: an empty trajectory, still written
        assert t["seq"].shape == (0,) and t["qpos"].shape[0] == 0


@pytest.mark.parametrize("args,names", [
    (["--plant", "foo"], "--plant"),
    (["--plant", "fmu:/nonexistent/redbot.fmu"], "does not exist"),
    (["--root", "sideways"], "--root"),
    (["-o", "plant.physics_dt_s=5"], "plant.physics_dt_s"),
    (["-o", 'plant.safe_state="floppy"'], "plant.safe_state"),
    (["--seconds", "-1"], "--seconds"),
    (["--trajectory", "/nonexistent/dir/t.npz"], "--trajectory"),
    (["--nonsense"], "--nonsense"),
    (["--listen", "PORT_IN_USE"], "Address already in use"),
])
def test_bad_arguments_exit_2_with_one_line(args: list[str], names: str) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        args = [a.replace("PORT_IN_USE", f"tcp/127.0.0.1:{busy.getsockname()[1]}") for a in args]
        r = subprocess.run([sys.executable, "-m", "plant", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0], r.stderr
    assert r.stdout == ""


def test_redbot_hil_plant_subcommand_is_the_same_role() -> None:
    exe = Path(sys.executable).with_name("redbot-hil")
    r = subprocess.run([str(exe), "plant", "--root", "sideways"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["redbot-hil plant: error: argument --root: invalid choice: 'sideways' "
                                             "(choose from 'boom', 'planar') (see redbot-hil plant --help)"]


def test_watchdog_state_machine_on_plant_time() -> None:
    from plant.watchdog import CommandWatchdog

    wd = CommandWatchdog(0.06)
    assert wd.state == WatchdogState.IDLE and not wd.check(10.0)  # no command yet: nothing to time out
    wd.command(1.0)
    trips = [k for k in range(1, 100) if wd.check(1.0 + k * 0.001)]
    assert trips == [60] and wd.state == WatchdogState.TRIPPED and wd.events == 1  # at 60 ms, once
    assert wd.command(1.2) and wd.state == WatchdogState.OK  # resumes, and says so
    assert not wd.command(1.21)
    assert not wd.check(1.21 + 0.059) and wd.check(1.21 + 0.06)
    assert wd.events == 2 and wd.trips_s == pytest.approx([1.06, 1.27]) and wd.resumes_s == [1.2]
    assert wd.trip_last_frame_s == [1.0, 1.21]    # each trip names the frame it timed out from
    with pytest.raises(ValueError, match="timeout_s"):
        CommandWatchdog(0.0)


def test_watchdog_is_kept_by_a_lone_frame_but_only_a_command_resumes_it() -> None:
    from plant.watchdog import CommandWatchdog

    wd = CommandWatchdog(0.06)
    wd.feed(1.0)                                  # IDLE: a lone frame does not arm it
    assert wd.state == WatchdogState.IDLE
    wd.command(1.0)
    wd.feed(1.05)                                 # one group of a command whose other frame was lost
    assert not wd.check(1.1) and wd.check(1.11)   # timed from the frame, not from the last complete command
    assert wd.trip_last_frame_s == [1.05]
    wd.feed(1.2)
    assert wd.state == WatchdogState.TRIPPED      # the servos are safe until a whole command drives them
    assert wd.command(1.2) and wd.state == WatchdogState.OK


def test_a_lossy_bus_does_not_trip_the_watchdog_while_frames_come(tmp_path: Path) -> None:
    """Three commands in a row each missing one of its two frames: no complete command for 60 ms, but the
    controller is alive, so the plant holds its servos' last targets instead of going limp."""
    from plant.process import PlantRole, make_plant

    class Sink:
        def send(self, raw) -> None:
            pass

    cfg = load_config(None, {"mode": "realtime"})
    role = PlantRole(cfg, make_plant(cfg))
    role.transport = Sink()
    full = encode_command(cfg.robot_id, [1500.0] * 4, True, 0)
    role.step_realtime(full)
    steps = role.steps_per_command
    for seq in range(1, 6):                      # five commands, each losing a different frame
        half = encode_command(cfg.robot_id, [1500.0] * 4, True, seq)[seq % 2]
        role.step_realtime([half])
        for _ in range(steps - 1):
            role.step_realtime([])
    assert role.watchdog.events == 0 and role.counters.applied == 1
    for _ in range(3 * steps):                   # then nothing at all: it trips after 3 command periods
        role.step_realtime([])
    assert role.watchdog.events == 1
