"""Faults and disturbances through `redbot-hil run` (three real processes over Zenoh on loopback): what the
senders injected against what the supervisor saw, the controller's open-loop fallback, pushes and slope, and
the flags' bad input."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.integration

RUN = [sys.executable, "-m", "redbot_hil", "run"]


def run(tmp_path, *args, timeout=240):
    p = subprocess.run([*RUN, *args, "--json"], capture_output=True, text=True, cwd=tmp_path, timeout=timeout)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_supervisor_sees_the_injected_loss_frame_by_frame_and_the_added_delay(tmp_path):
    rep = run(tmp_path, "--seconds", "6", "--fault", "cmd:loss=0.1", "--fault", "fb:delay_ms=5")
    cmd, fb = rep["faults"]["cmd"], rep["faults"]["fb"]
    assert cmd["injected"]["lost"] > 10                               # ~60 of ~600 command frames
    assert cmd["observed"]["lost"] == cmd["observed"]["lost_expected"] > 0
    assert fb["observed"]["loss_exact"] is True                       # gaps = unanswered commands, nothing else
    assert fb["injected"]["mean_delay_ms"] == pytest.approx(5.0)
    added = fb["observed"]["one_way_latency_ms"]["p50"] - cmd["observed"]["one_way_latency_ms"]["p50"]
    assert abs(added - 5.0) < 0.5, (fb["observed"], cmd["observed"])


def test_a_command_burst_is_lost_whole_and_the_controller_falls_back_to_open_loop(tmp_path):
    rep = run(tmp_path, "--seconds", "5", "--fault", "cmd:burst=300ms@2s")
    cmd = rep["faults"]["cmd"]
    assert cmd["injected"]["lost_in_bursts"] == 2 * 15                # 15 commands of 2 frames at 50 Hz
    assert cmd["observed"]["loss_exact"] is True
    assert rep["fallbacks"]["count"] >= 1                             # no feedback for 300 ms > timeout 0.1 s
    assert 0.1 <= rep["fallbacks"]["open_loop_s"] <= 0.5
    assert rep["watchdog_events"], "the plant's watchdog protects the servos while no command comes"


def test_lock_step_with_faults_and_disturbances_is_deterministic(tmp_path):
    args = ("--mode", "lockstep", "--seconds", "3", "--root", "planar", "--push", "0.2@1", "--slope-deg", "2",
            "--friction", "0.8", "--fault", "cmd:loss=0.05", "--fault", "fb:loss=0.05")
    a, b = run(tmp_path, *args), run(tmp_path, *args)
    assert a["distance_m"] == b["distance_m"] and a["fell_at_s"] == b["fell_at_s"]
    assert a["faults"]["cmd"]["injected"] == b["faults"]["cmd"]["injected"]
    assert a["faults"]["cmd"]["injected"]["lost"] > 0
    assert (a["root"], a["slope_deg"], a["friction"]) == ("planar", 2.0, 0.8)
    assert a["pushes"][0]["applied"] and a["pushes"][0]["time_s"] == 1.0 and a["pushes"][0]["impulse_ns"] == 0.2
    assert a["feedback_age_us"]["count"] > 0


@pytest.mark.parametrize("args, needles", [
    (("--push", "0.5@20", "--seconds", "10"), ["--push", "20", "ends at 10"]),
    (("--push", "0.5"), ["--push", "IMPULSE_NS@TIME_S"]),
    (("--slope-deg", "15"), ["--slope-deg", "-10..10"]),
    (("--friction", "0"), ["--friction", "0.05..5"]),
    (("--fault", "loss=1.5"), ["--fault", "0..1"]),
    (("--fault", "burst=50ms"), ["--fault", "LENGTH@START"]),
])
def test_bad_disturbance_and_fault_flags_are_one_line_exit_2(tmp_path, args, needles):
    p = subprocess.run([*RUN, *args], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    for n in needles:
        assert n in lines[0], lines[0]
