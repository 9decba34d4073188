"""The free planar RedBot walks without its boom: the bundled free gaits (2, 1.5 and 1 Hz, and the 1.5 Hz gait
walked from the bundled human-gait network re-fitted to the plan) through `redbot-hil run` (three real
processes over Zenoh on loopback) in lock step, and at a finer physics step; lost frames are not survived by
these lock-step gaits (a strict xfail that says so); the gait evolved under loss, with every command sent
twice, walks through 10 % loss and 5 ms more on every frame in real time. Over CAN: tests/vcan (lock step in
the user-mode kernel).
In real time the lock-step 2 and 1.5 Hz gaits walked 60 s in some runs and fell in others (2 Hz: 2 of 3 runs,
one fall at 5.1 s; 1.5 Hz: 1 of 2, one fall at 47.8 s; the gait from the human-gait network: 4 of 5, one fall
at 4.8 s; docs/feedback.md, docs/walk.md): a command that slips a servo frame topples them. The gaits that
take a held command (the 2 Hz gait evolved under loss, it slowed to 1.5 Hz, the 1 Hz gait) are the ones run in
real time here."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "controller" / "data"
GAITS = {"2hz": DATA / "gait_2hz_free.json", "1p5hz": DATA / "gait_1p5hz_free.json", "1hz": DATA / "gait_1hz_free.json",
         "lossy": DATA / "gait_2hz_lossy.json", "1p5hz_lossy": DATA / "gait_1p5hz_lossy.json",
         "from_human": DATA / "gait_1p5hz_from_human.json"}   # the bundled network, re-fitted to the plan, walked
WALK_S, MIN_DISTANCE_M = 60, 10.0


def run(tmp_path, *args, gait="2hz", timeout=400) -> dict:
    cmd = [sys.executable, "-m", "redbot_hil", "run", "--params", str(GAITS[gait]), "--root", "planar", "--json", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=timeout)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def walked(rep: dict) -> bool:
    return rep["fell"] is False and rep["distance_m"] >= MIN_DISTANCE_M


@pytest.fixture(scope="module", params=sorted(GAITS))
def gait(request) -> str:
    return request.param


_lockstep: dict[str, dict] = {}


@pytest.fixture
def lockstep(gait, tmp_path_factory) -> dict:
    if gait not in _lockstep:
        _lockstep[gait] = run(tmp_path_factory.mktemp("lockstep"), "--mode", "lockstep", "--seconds", str(WALK_S),
                              gait=gait)
    return _lockstep[gait]


def test_the_free_gait_walks_60_s_in_lock_step_the_same_every_time(gait, lockstep, tmp_path):
    assert lockstep["root"] == "planar" and walked(lockstep), (lockstep["distance_m"], lockstep["fell_at_s"])
    assert lockstep["run"]["params"].endswith(GAITS[gait].name)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for path in (a, b):
        run(tmp_path, "--mode", "lockstep", "--seconds", str(WALK_S), "--trajectory", str(path), gait=gait)
    with np.load(a) as first, np.load(b) as second:
        assert first["qpos"].shape[0] == WALK_S * 50          # one state per command (50 Hz)
        for k in ("seq", "time_s", "qpos", "qvel"):           # the plant's state, bit for bit
            assert np.array_equal(first[k], second[k]), k


def test_the_walk_is_the_models_not_the_physics_steps(gait, lockstep, tmp_path):
    """Half the physics step (0.5 ms): still walks, and as far within 5 %."""
    fine = run(tmp_path, "--mode", "lockstep", "--seconds", str(WALK_S), "-o", "plant.physics_dt_s=0.0005", gait=gait)
    assert walked(fine), (fine["distance_m"], fine["fell_at_s"])
    assert fine["distance_m"] == pytest.approx(lockstep["distance_m"], rel=0.05)


@pytest.mark.xfail(strict=True, reason="not met yet (docs/feedback.md): with 10 % of the frames lost the free gait "
                   "falls within about 5 s; a lost frame discards its whole command, so all four servos hold")
def test_it_keeps_walking_with_a_tenth_of_the_frames_lost(tmp_path):
    rep = run(tmp_path, "--seconds", str(WALK_S), "--fault", "loss=0.1")
    assert walked(rep), (rep["distance_m"], rep["fell_at_s"])
    for path in ("cmd", "fb"):
        f = rep["faults"][path]
        assert f["injected"]["lost"] > 0 and f["observed"]["loss_exact"] is True, (path, f)


@pytest.mark.parametrize("gait", ["1hz", "1p5hz_lossy", "lossy"])
def test_in_real_time_over_zenoh_the_gaits_that_take_a_held_command_walk_60_s(tmp_path, gait, lockstep):
    """1.0, 1.5 and 2.0 Hz free planar in real time (three processes, Zenoh on loopback), within 5 % of the same
    gait's lock-step distance (docs/feedback.md)."""
    rep = run(tmp_path, "--seconds", str(WALK_S), gait=gait)
    assert walked(rep), (rep["distance_m"], rep["fell_at_s"])
    assert rep["distance_m"] == pytest.approx(lockstep["distance_m"], rel=0.05)


def test_with_every_command_sent_twice_the_lossy_gait_walks_through_a_tenth_lost_and_5_ms_more(tmp_path):
    """gait_2hz_lossy.json, real time over Zenoh, 10 % of the frames lost and 5 ms added on both paths,
    controller.command_repeat 2: a command is lost only when both copies of one of its frames are, and the
    supervisor's seq gaps are those frames exactly (docs/walk.md: 100 of 100 unseen fault seeds in the model)."""
    rep = run(tmp_path, "--seconds", str(WALK_S), "--fault", "loss=0.1", "--fault", "delay_ms=5",
              "-o", "controller.command_repeat=2", gait="lossy")
    assert walked(rep), (rep["distance_m"], rep["fell_at_s"])
    cmd, fb = rep["faults"]["cmd"], rep["faults"]["fb"]
    assert cmd["injected"]["copies"] == 2 and cmd["injected"]["lost"] > 0.08 * cmd["injected"]["frames"]
    assert 0 < cmd["observed"]["lost"] < 0.2 * cmd["injected"]["lost"]      # most lost copies had a twin
    for f in (cmd, fb):     # the 5 ms on both paths; the transport's own share (a loaded host: 0.6 ms) on top
        assert f["observed"]["loss_exact"] is True, f
        assert 5.0 <= f["observed"]["one_way_latency_ms"]["p50"] < 7.0, f
    assert rep["roles"]["plant"]["report"]["assembler"]["repeat"] > cmd["injected"]["frames"] / 4
