"""Parity: plant_core.c (RedBotPlant.fmu, through plant/fmu_plant.py's FmuPlant or fmpy) vs the MuJoCo plant it
re-implements (plant/mujoco_plant.py's MujocoPlant, with plant/model.py's variants).

Stated tolerance for FMU vs native trajectories: 1e-9 (rad, m). Both run the same MuJoCo build on the same model
(same MJCF, same deletions, same servo arithmetic), so they agree bit for bit here; the tolerance only leaves room
for a different libm on another machine over short runs.
"""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from conftest import stop_process

from common.config import ServoCalibration
from common.robot import FIVE_LINK_SERVOS
from plant.fmu_plant import FmuPlant
from plant.mujoco_plant import MujocoPlant
from plant.servo import ServoParams

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

TOL = 1e-9


def gait(k: int, n: int = 4) -> np.ndarray:
    ph = 2 * math.pi * 1.5 * k * 0.02
    hip, knee = 200 * math.sin(ph), 300 + 250 * math.sin(ph - 1.2)
    p = [1500 + hip, 1500 - hip, 1500 + knee, 1500 + 550 - knee]
    return np.array(p + [1500 + 80 * math.sin(ph)] * (n - 4))


def run_both(fp, mp, n_commands: int, faults: bool = True) -> float:
    """Same commands to both plants; returns the largest state difference. Servo status, contacts and rejection
    counts must agree exactly."""
    worst = 0.0
    n = len(fp.servo_names)
    for k in range(n_commands):
        pulses, enabled = gait(k, n), None
        if faults and k == 60:
            pulses[0] = np.nan
        if faults and k == 61:
            pulses[1] = 2450.0                      # above max_us
        if faults and k == 70:
            enabled = np.array([True, False] + [True] * (n - 2))
        if faults and 150 <= k < 160:               # silence: servos time out to their safe state
            pulses = None
        if pulses is not None:
            assert fp.apply_pulses(pulses, enabled).tolist() == mp.apply_pulses(pulses, enabled).tolist()
        if faults and k == 200:
            fp.force_safe(), mp.force_safe()
        if faults and k == 300:
            fp.force_safe(limp=True), mp.force_safe(limp=True)
        a, b = fp.advance(0.02), mp.advance(0.02)
        assert a.time_s == b.time_s
        assert a.servo_status == b.servo_status, (k, a.servo_status, b.servo_status)
        assert a.foot_contacts.tolist() == b.foot_contacts.tolist(), k
        assert a.pulses_rejected == b.pulses_rejected
        worst = max(worst, float(np.abs(a.joint_angles_rad - b.joint_angles_rad).max()),
                    float(np.abs(a.joint_velocities_rad_s - b.joint_velocities_rad_s).max()) * 0.02,
                    abs(a.x_m - b.x_m), abs(a.torso_height_m - b.torso_height_m), abs(a.torso_pitch_rad - b.torso_pitch_rad))
    return worst


def test_fmu_plant_follows_the_native_plant_in_lock_step(plant_fmu) -> None:
    """plant_core.c (FmuPlant) vs plant/mujoco_plant.py (MujocoPlant): the same commands, with faults, give the same
    trajectory, servo states, contacts and rejection counts over 10 s, and again after reset."""
    _, fmu = plant_fmu
    fp, mp = FmuPlant(fmu), MujocoPlant()
    try:
        assert fp.servo_names == mp.servo_names
        worst = run_both(fp, mp, 500)            # 10 s, with NaN, out-of-range, disabled, timeout, watchdog, ESTOP
        assert worst <= TOL
        assert abs(mp.state().x_m) > 0.1            # the gait moved the robot (so the comparison means something)
        assert fp.state().pulses_rejected == 2
        # reset: back to the initial state, and the same commands give the same trajectory again
        fp.reset(), mp.reset()
        assert fp.state().time_s == 0.0 and fp.state().pulses_rejected == 0
        assert run_both(fp, mp, 50, faults=False) <= TOL
    finally:
        fp.close()


@pytest.mark.parametrize("root, ankles", [("planar", False), ("planar", True), ("boom", True)])
def test_fmu_variants_match_the_native_variants(fmu2, root: str, ankles: bool) -> None:
    """plant_core.c vs plant/mujoco_plant.py for the other variants (plant/model.py's deletions built in C), with
    calibrations and servo parameters set."""
    cals = (ServoCalibration(name="right_knee", centre_us=1550.0, sign=-1), ServoCalibration(name="left_hip", us_per_deg=12.0))
    sp = ServoParams(pwm_hz=100.0, safe_state="hold", timeout_s=0.05)
    fp = FmuPlant(fmu2, root=root, ankles_driven=ankles, calibrations=cals, servo_params=sp)
    mp = MujocoPlant(root=root, ankles_driven=ankles, calibrations=cals, servo_params=sp)
    try:
        assert fp.servo_names == mp.servo_names and len(fp.servo_names) == (6 if ankles else 4)
        assert run_both(fp, mp, 100) <= TOL
    finally:
        fp.close()


def test_plant_process_with_fmu_gives_the_native_trajectory_over_zenoh(fmu2, tmp_path) -> None:
    """plant_core.c vs plant/mujoco_plant.py in the plant process (`--plant fmu:PATH` vs native), over Zenoh."""
    import mujoco
    from test_lockstep import LockstepSender, gait_pulses, start_plant, wait_ready

    from plant.model import Variant, load_model

    n = 40
    runs = {"native": (), "fmu": ("--plant", f"fmu:{fmu2}")}
    procs = {name: start_plant(tmp_path / f"{name}.npz", *extra) for name, extra in runs.items()}
    try:
        for name, (proc, port) in procs.items():
            assert wait_ready(proc) == "READY plant", proc.stderr.read() if proc.poll() is not None else name
            s = LockstepSender(port)
            for k in range(n):
                assert s.step(k, gait_pulses(k)).seq == k
            s.close()
            rc, _, err = stop_process(proc, timeout_s=15)
            assert rc == 0, err
    finally:
        for proc, _ in procs.values():
            stop_process(proc, signal.SIGKILL)
    native, fmu = np.load(tmp_path / "native.npz"), np.load(tmp_path / "fmu.npz")
    m = load_model(Variant())
    qadr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in FIVE_LINK_SERVOS]
    assert fmu["seq"].tolist() == native["seq"].tolist() == list(range(n))
    assert np.array_equal(fmu["time_s"], native["time_s"])
    assert np.ptp(native["qpos"][:, qadr], axis=0).max() > 0.1                   # it moved
    assert np.abs(fmu["qpos"] - native["qpos"][:, qadr]).max() <= TOL


def test_fmpy_simulates_5_s_like_the_native_plant_with_held_centre_pulses(plant_fmu) -> None:
    """plant_core.c vs plant/mujoco_plant.py under fmpy's simulate_fmu, which holds the inputs' start values (centre
    pulses): the FMU must match MujocoPlant fed the same pulse every 20 ms, to rounding."""
    from fmpy import simulate_fmu

    from plant.mujoco_plant import MujocoPlant

    _, fmu = plant_fmu
    out = ["left_hip_angle_rad", "right_knee_angle_rad", "torso_height_m", "torso_pitch_rad", "x_m",
           "left_foot_contact", "right_foot_contact", "pulses_rejected"]
    res = simulate_fmu(str(fmu), stop_time=5.0, step_size=0.02, output_interval=0.02, output=out)
    assert len(res) == 251 and res["time"][-1] == pytest.approx(5.0)
    native = MujocoPlant()
    for k in range(1, 251):
        native.apply_pulses(np.full(4, 1500.0))
        st = native.advance(0.02)
        if k % 50 == 0:
            row = res[k]
            assert row["left_hip_angle_rad"] == pytest.approx(st.joint_angles_rad[0], abs=1e-12)
            assert row["right_knee_angle_rad"] == pytest.approx(st.joint_angles_rad[3], abs=1e-12)
            assert row["torso_height_m"] == pytest.approx(st.torso_height_m, abs=1e-12)
            assert row["x_m"] == pytest.approx(st.x_m, abs=1e-12)
            assert row["torso_pitch_rad"] == pytest.approx(st.torso_pitch_rad, abs=1e-12)
            assert bool(row["left_foot_contact"]) == st.foot_contacts[0]
    assert res["torso_height_m"][-1] > 0.19 and res["pulses_rejected"][-1] == 0   # stands on the boom
