"""The MuJoCo plant with its servo model in C (plant/native: servo.c and the step loop steps.c, through ctypes)
against the same plant with plant/servo.py: the same commands give the same trajectory bit for bit, with bad
pulses, timeouts, the watchdog and ESTOP, at 20 ms and at 1 ms per advance, with and without pushes; and the
fallback when no compiler is there."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from plant.disturbances import Disturbances, Push
from plant.mujoco_plant import MujocoPlant
from plant.native.build import library


def gait(k: int, n: int) -> np.ndarray:
    ph = 2 * math.pi * 1.5 * k * 0.02
    hip, knee = 200 * math.sin(ph), 300 + 250 * math.sin(ph - 1.2)
    return np.array([1500 + hip, 1500 - hip, 1500 + knee, 1500 + 550 - knee] + [1500 + 80 * math.sin(ph)] * (n - 4))


def drive(plant: MujocoPlant, n_commands: int, dt_s: float) -> list:
    """Commands with a NaN, an out-of-range pulse, a disabled servo, a silence (timeouts), a watchdog and an
    ESTOP; the state after every advance."""
    out, n = [], len(plant.servo_names)
    per = round(0.02 / dt_s)
    for k in range(n_commands):
        pulses, enabled = gait(k, n), None
        if k == 60:
            pulses[0] = np.nan
        if k == 61:
            pulses[1] = 2450.0
        if k == 70:
            enabled = np.array([True, False] + [True] * (n - 2))
        if not 150 <= k < 160:
            out.append(plant.apply_pulses(pulses, enabled).tolist())
        if k == 200:
            plant.force_safe()
        if k == 300:
            plant.force_safe(limp=True)
        for _ in range(per):
            st = plant.advance(dt_s)
        out.append((st.time_s, st.joint_angles_rad.tolist(), st.joint_velocities_rad_s.tolist(), st.x_m,
                    st.torso_pitch_rad, st.servo_status, st.foot_contacts.tolist(), st.pulses_rejected,
                    plant.data.qpos.tolist(), int(plant.model.opt.disableactuator)))
    return out


@pytest.mark.parametrize("root,dt_s,ankles", [("boom", 0.02, False), ("planar", 0.02, False), ("planar", 0.001, False),
                                             ("boom", 0.02, True)])
def test_the_c_servo_plant_is_the_python_one_bit_for_bit(root, dt_s, ankles):
    c = MujocoPlant(root=root, ankles_driven=ankles, servo_code="c")
    py = MujocoPlant(root=root, ankles_driven=ankles, servo_code="python")
    assert (c.servo_code, py.servo_code) == ("c", "python")
    a, b = drive(c, 400, dt_s), drive(py, 400, dt_s)
    assert a == b
    statuses = {s for row in b if isinstance(row, tuple) for s in row[5]}
    assert statuses == {"active", "limp"} and b[-1][7] == 2      # timeouts, ESTOP and both rejections happened
    assert c.servos.timeouts.tolist() == py.servos.timeouts.tolist() and c.servos.timeouts.sum() > 0
    assert abs(py.state().x_m) > 0.05 or root == "boom"
    feet = {tuple(row[6]) for row in b if isinstance(row, tuple)}       # the C contact scan saw what Python saw
    assert root == "boom" or {(True, False), (False, True), (True, True)} <= feet, feet


def test_with_pushes_the_steps_go_one_by_one_and_still_match():
    push = Disturbances(pushes=(Push(0.5, 0.3),))
    c = MujocoPlant(root="planar", servo_code="c", disturbances=push)
    py = MujocoPlant(root="planar", servo_code="python", disturbances=push)
    assert drive(c, 60, 0.02) == drive(py, 60, 0.02)
    assert c.pushes_applied == py.pushes_applied and c.pushes_applied


def test_without_a_compiler_auto_falls_back_and_c_is_refused(tmp_path):
    code = ("import json; from plant.mujoco_plant import MujocoPlant\n"
            "p = MujocoPlant(servo_code='auto'); out = {'auto': p.servo_code}\n"
            "try:\n    MujocoPlant(servo_code='c')\nexcept ValueError as e:\n    out['c'] = str(e)\n"
            "print(json.dumps(out))")
    env = {**os.environ, "CC": "/nonexistent/cc", "REDBOT_HIL_CACHE": str(tmp_path / "cache")}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["auto"] == "python"
    assert "plant.servo_code c" in out["c"] and "/nonexistent/cc" in out["c"]


def test_concurrent_first_builds_all_load_one_library(tmp_path):
    code = ("from plant.native.build import library, cache_dir; library(); "
            "print(sorted(p.name for p in cache_dir().iterdir()))")
    env = {**os.environ, "REDBOT_HIL_CACHE": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env) for _ in range(3)]
    outs = [p.communicate(timeout=180) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-500:] for o in outs]
    libs = [n for n in os.listdir(tmp_path / "cache")]
    assert len(libs) == 1 and libs[0].endswith(".so"), libs     # no half-written .part left behind


def test_the_library_is_the_one_the_servo_parity_tests_check():
    lib = library()
    assert lib is library() and lib.servo_sizeof() > 0
