"""The boom-root RedBot walks under an open-loop gait sent through the servo model at 50 Hz (20 s simulated).

The gait and the runner are the benchmark's (bench/walk_open_loop.py), so the test and the printed figures agree.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("walk_open_loop", Path(__file__).parents[1] / "bench" / "walk_open_loop.py")
walk_open_loop = importlib.util.module_from_spec(_spec)
sys.modules["walk_open_loop"] = walk_open_loop  # dataclasses look their module up here
_spec.loader.exec_module(walk_open_loop)

MIN_DISTANCE_M = 1.0
FALL_HEIGHT_M = 0.12  # hip axis; standing height 0.197 m


@pytest.mark.parametrize("gait", [
    walk_open_loop.Gait(freq_hz=1.0),
    walk_open_loop.Gait(freq_hz=1.25),
    walk_open_loop.Gait(freq_hz=1.5),
    walk_open_loop.ProfileGait.human(freq_hz=1.0),
    walk_open_loop.ProfileGait.human(freq_hz=1.5),
], ids=["sine-1.0Hz", "sine-1.25Hz", "sine-1.5Hz", "human-1.0Hz", "human-1.5Hz"])
def test_boom_robot_walks_forward_without_falling(gait) -> None:
    r = walk_open_loop.walk("boom", seconds=20.0, gait=gait, fall_height_m=FALL_HEIGHT_M)
    assert r["sim_steps"] == 20_000
    assert not r["fell"], r
    assert r["min_torso_height_m"] > FALL_HEIGHT_M
    assert r["distance_m"] >= MIN_DISTANCE_M, r
    assert r["pitch_min_deg"] == r["pitch_max_deg"] == pytest.approx(15.0, abs=0.01)  # the boom holds the pitch
    assert r["pulses_rejected"] == 0  # the gait fits the servo range


def test_gait_amplitudes_are_in_the_human_range() -> None:
    g = walk_open_loop.Gait()
    samples = [g.angles_deg(2.0 + k / 200) for k in range(200)]  # after the ramp
    hips = [a[0] for a in samples]
    knees = [a[2] for a in samples]
    assert min(hips) == pytest.approx(-5.0, abs=0.5) and max(hips) == pytest.approx(35.0, abs=0.5)
    assert min(knees) == pytest.approx(0.0, abs=0.01) and max(knees) == pytest.approx(60.0, abs=0.5)
    # left and right are half a cycle apart
    half = 0.5 / g.freq_hz
    assert g.angles_deg(3.0)[0] == pytest.approx(g.angles_deg(3.0 + half)[1])
