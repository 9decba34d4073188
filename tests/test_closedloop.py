"""The in-process closed loop (walk/closedloop.py) is the lock-step HIL run without the bus: the same
trajectory, bit for bit, as `redbot-hil run --mode lockstep` (three processes over Zenoh)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import load_config
from plant.process import Trajectory
from walk.closedloop import ClosedLoop, abs_power_sum

pytestmark = pytest.mark.integration   # real processes
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("root", ["boom", "planar"])
def test_in_process_lock_step_equals_the_hil_lock_step_run(tmp_path, root):
    seconds = 3.0
    traj = tmp_path / "hil.npz"
    p = subprocess.run([sys.executable, "-m", "redbot_hil", "run", "--mode", "lockstep", "--seconds", str(seconds),
                        "--root", root, "--json", "--trajectory", str(traj)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    hil = np.load(traj)
    loop = ClosedLoop(load_config(overrides={"plant.root": root}))
    loop.plant_side.trajectory = mine = Trajectory()
    walk = loop.run(seconds)
    assert np.array_equal(np.array(mine.qpos), hil["qpos"]) and np.array_equal(np.array(mine.qvel), hil["qvel"])
    assert walk.distance_m == pytest.approx(json.loads(p.stdout)["distance_m"], abs=1e-3)


def test_the_hil_lock_step_waits_for_the_body_state_the_reflexes_read(tmp_path):
    """With reflexes on the torso pitch and speed (read from BODY_STATE, sent after the feedback frames), the
    HIL lock step still gives the in-process trajectory bit for bit: the controller takes the plant's whole
    answer, not just its feedback, before the next command's ticks."""
    from controller.spiking.params import load_params, save_params
    from controller.spiking.source import from_params

    params = load_params(ROOT / "controller" / "data" / "gait_2hz_free.json")
    params.feedback = {**params.feedback, "reflexes": {**params.feedback["reflexes"], "pitch_kp": 0.5,
                                                       "pitch_kd": 0.05, "place_kv": 20.0}}
    path = tmp_path / "reflexes.json"
    save_params(params, path)
    seconds, traj = 3.0, tmp_path / "hil.npz"
    p = subprocess.run([sys.executable, "-m", "redbot_hil", "run", "--mode", "lockstep", "--seconds", str(seconds),
                        "--root", "planar", "--params", str(path), "--json", "--trajectory", str(traj)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    hil = np.load(traj)
    cfg = load_config(overrides={"plant.root": "planar"})
    loop = ClosedLoop(cfg, cpg=from_params(load_params(path), cfg))
    loop.plant_side.trajectory = mine = Trajectory()
    loop.run(seconds)
    assert np.array_equal(np.array(mine.qpos), hil["qpos"]) and np.array_equal(np.array(mine.qvel), hil["qvel"])


_F = st.one_of(st.floats(-50.0, 50.0), st.floats(allow_nan=True, allow_infinity=True))


@settings(max_examples=500, deadline=None)
@given(pairs=st.lists(st.tuples(_F, _F), min_size=1, max_size=10), extra=st.lists(_F, max_size=4), data=st.data())
def test_the_energys_power_sum_is_numpys(pairs, extra, data):
    """The loop's energy term (plain floats for fewer than 8 actuators) is numpy's sum of |force * qvel[dofs]|
    to the bit, for any dof order and extra dofs."""
    force = np.array([f for f, _ in pairs])
    order = data.draw(st.permutations(range(len(pairs) + len(extra))))
    qvel = np.zeros(len(pairs) + len(extra))
    qvel[list(order)] = [v for _, v in pairs] + list(extra)
    dofs = list(order[:len(pairs)])
    with np.errstate(invalid="ignore", over="ignore"):
        want = float(np.abs(force * qvel[dofs]).sum())
    got = abs_power_sum(force, qvel, dofs)
    assert got == want or (math.isnan(got) and math.isnan(want))
