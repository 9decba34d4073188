"""The in-process closed loop (walk/closedloop.py) is the lock-step HIL run without the bus: the same
trajectory, bit for bit, as `redbot-hil run --mode lockstep` (three processes over Zenoh)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from common.config import load_config
from plant.process import Trajectory
from walk.closedloop import ClosedLoop

pytestmark = pytest.mark.integration   # real processes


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
