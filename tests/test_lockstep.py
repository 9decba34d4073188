"""Lock step over real Zenoh between real processes: the same command sequence gives bit-identical plant
trajectories (the plant's --trajectory dumps), a different one a different trajectory; the plant advances exactly
one command period per command, never without one, and answers a resent command again without advancing."""
from __future__ import annotations

import math
import select
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import stop_process

from bus.codec import Decoder, encode_command
from bus.frames import FeedbackAssembler, FeedbackFrame, PlantStatusFrame
from bus.ids import Function, make_id
from bus.recording import read_log
from bus.transports import open_transport
from common.config import load_config
from common.ports import free_port

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

ROBOT = 1
N_COMMANDS = 60          # 1.2 s of plant time at 50 commands/s
CHANGE_AT = 30           # the second sequence differs from this command on
COMMAND_PERIOD_MS = 20


def gait_pulses(k: int, knee_offset_us: float = 0.0) -> list[float]:
    """A walking-like hip/knee pattern, a pure function of the command index."""
    ph = 2 * math.pi * 1.5 * k * COMMAND_PERIOD_MS / 1000
    hip, knee = 150 * math.sin(ph), 300 + 250 * math.sin(ph - 1.2) + knee_offset_us
    return [1500 + hip, 1500 - hip, 1500 + knee, 1500 + 250 - 250 * math.sin(ph - 1.2)]




def start_plant(traj: Path, *extra: str) -> tuple[subprocess.Popen, int]:
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "plant", "--mode", "lockstep", "--listen", f"tcp/127.0.0.1:{port}",
                             "--trajectory", str(traj), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, port


def wait_ready(proc: subprocess.Popen) -> str:
    ready, _, _ = select.select([proc.stdout], [], [], 30.0)
    return proc.stdout.readline().strip() if ready else ""


class LockstepSender:
    """Command k, then wait for the feedback answering k (resend after 1 s, as the controller does)."""

    def __init__(self, port: int):
        cfg = load_config(overrides={"transport.zenoh.connect": [f"tcp/127.0.0.1:{port}"], "mode": "lockstep"})
        self.tr = open_transport(cfg, "controller")
        self.decoder = Decoder(ROBOT)
        self.assembler = FeedbackAssembler(4)
        self.status: list[PlantStatusFrame] = []
        self.resends = 0
        assert self.tr.wait_matched([make_id(Function.SERVO_CMD_0, ROBOT)], 10.0)

    def send(self, k: int, pulses: list[float]) -> None:
        for raw in encode_command(ROBOT, pulses, True, k):
            self.tr.send(raw)

    def next_feedback(self, timeout_s: float):
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            raw = self.tr.recv(left)
            f = None if raw is None else self.decoder.decode(raw)
            if isinstance(f, FeedbackFrame):
                fb = self.assembler.add(f)
                if fb is not None:
                    return fb
            elif isinstance(f, PlantStatusFrame):
                self.status.append(f)
        return None

    def step(self, k: int, pulses: list[float]):
        self.send(k, pulses)
        for _ in range(10):
            fb = self.next_feedback(1.0)
            if fb is not None and fb.seq == k:
                return fb
            self.resends += 1
            self.send(k, pulses)
        raise AssertionError(f"no feedback for command {k}")

    def statuses(self, n: int, timeout_s: float = 10.0) -> list[PlantStatusFrame]:
        """The next n status frames."""
        self.status.clear()
        end = time.monotonic() + timeout_s
        while len(self.status) < n and time.monotonic() < end:
            self.next_feedback(0.05)
        return self.status[:n]

    def close(self) -> None:
        self.tr.close()


def test_same_sequence_bit_identical_different_sequence_differs(tmp_path: Path) -> None:
    runs = {"a1": 0.0, "a2": 0.0, "b": 40.0}  # knee offset of the second half
    procs = {name: start_plant(tmp_path / f"{name}.npz") for name in runs}
    try:
        assert all(wait_ready(p) == "READY plant" for p, _ in procs.values())
        for name, offset in runs.items():
            proc, port = procs[name]
            s = LockstepSender(port)
            for k in range(N_COMMANDS):
                fb = s.step(k, gait_pulses(k, offset if k >= CHANGE_AT else 0.0))
                assert fb.seq == k
            if name == "a1":
                # never advances without a command: plant time stays at exactly N command periods
                st = s.statuses(2)
                assert [x.sim_time_ms for x in st] == [N_COMMANDS * COMMAND_PERIOD_MS] * 2
                # a resent command (lost feedback) is answered again, and plant time does not move
                s.assembler = FeedbackAssembler(4)  # as for a sender that never got the first answer
                s.send(N_COMMANDS - 1, gait_pulses(N_COMMANDS - 1))
                again = s.next_feedback(5.0)
                assert again is not None and again.seq == N_COMMANDS - 1 and again.angle_deg == fb.angle_deg
                assert s.statuses(1)[0].sim_time_ms == N_COMMANDS * COMMAND_PERIOD_MS
            s.close()
            rc, _, err = stop_process(proc, timeout_s=10)
            assert rc == 0, err
    finally:
        for proc, _ in procs.values():
            stop_process(proc, signal.SIGKILL)
    a1, a2, b = (np.load(tmp_path / f"{n}.npz") for n in runs)
    assert a1["qpos"].shape[0] == N_COMMANDS and a1["qpos"].shape[1] >= 5
    assert np.allclose(a1["time_s"], np.arange(1, N_COMMANDS + 1) * COMMAND_PERIOD_MS / 1000, rtol=0, atol=1e-9)
    assert np.ptp(a1["qpos"], axis=0).max() > 0.1  # it moved
    for key in ("qpos", "qvel", "time_s", "seq"):
        assert np.array_equal(a1[key], a2[key]), key  # bit-identical
    assert np.array_equal(a1["qpos"][:CHANGE_AT], b["qpos"][:CHANGE_AT])  # same commands so far
    assert not np.array_equal(a1["qpos"][CHANGE_AT:], b["qpos"][CHANGE_AT:])


def test_seconds_in_lockstep_is_plant_time_and_record_logs_the_frames(tmp_path: Path) -> None:
    proc, port = start_plant(tmp_path / "t.npz", "--seconds", "0.5", "--record", str(tmp_path / "t.log"))
    try:
        assert wait_ready(proc) == "READY plant"
        s = LockstepSender(port)
        for k in range(25):  # 25 x 20 ms = 0.5 s: the plant stops by itself after answering the last one
            s.step(k, gait_pulses(k))
        s.close()
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    d = np.load(tmp_path / "t.npz")
    assert d["seq"].tolist() == list(range(25)) and abs(d["time_s"][-1] - 0.5) < 1e-9
    functions = Counter(Function(raw.can_id >> 4) for raw in read_log(tmp_path / "t.log").frames)
    assert functions[Function.SERVO_CMD_0] == functions[Function.SERVO_CMD_1] == 25  # received
    assert functions[Function.FEEDBACK_0] == functions[Function.BODY_STATE] == 25    # sent
    assert functions[Function.STATUS_PLANT] >= 1
