"""MuJoCo RedBot plant: variants, joint conventions, determinism, step validation, bad pulses, limp/hold."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from common.config import ServoCalibration, load_config
from plant.base import PlantState, steps_for
from plant.model import Variant, load_model
from plant.mujoco_plant import MujocoPlant
from plant.servo import ServoParams

FRAME_S = 0.02


def pulses_for(plant: MujocoPlant, **angles_deg: float) -> np.ndarray:
    """Pulses for the given joint angles [deg] (others 0), in the plant's servo order."""
    return plant.servos.cal.pulse_us(np.array([angles_deg.get(n, 0.0) for n in plant.servo_names]))


def drive(plant: MujocoPlant, seconds: float, **angles_deg: float) -> PlantState:
    st = plant.state()
    for _ in range(round(seconds / FRAME_S)):
        plant.apply_pulses(pulses_for(plant, **angles_deg))
        st = plant.advance(FRAME_S)
    return st


def body_pos(plant: MujocoPlant, name: str) -> np.ndarray:
    return plant.data.xpos[mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, name)].copy()


def body_mat(plant: MujocoPlant, name: str) -> np.ndarray:
    return plant.data.xmat[mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, name)].reshape(3, 3).copy()


# Standing hip height: upright (planar) 0.085 + 0.085 + 0.027 m; on the boom the torso is held 15 deg forward, so
# the straight legs lean back 15 deg and the foot rests on its toe: 0.17 cos 15 + (0.007 cos 15 + 0.04 sin 15 + 0.02).
@pytest.mark.parametrize("root,ankles,n_servos,pitch_free,height_m,pitch_deg", [
    ("boom", False, 4, False, 0.2012, 15.0), ("planar", False, 4, True, 0.197, 0.0),
    ("boom", True, 6, False, 0.2012, 15.0), ("planar", True, 6, True, 0.197, 0.0),
])
def test_variants_load_and_stand(root: str, ankles: bool, n_servos: int, pitch_free: bool, height_m: float,
                                 pitch_deg: float) -> None:
    m = load_model(Variant(root=root, ankles_driven=ankles))
    assert m.nu == n_servos
    assert (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "root_pitch") >= 0) == pitch_free
    assert (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left_ankle") >= 0) == ankles
    plant = MujocoPlant(root=root, ankles_driven=ankles)
    st = drive(plant, 0.3)  # all joints at 0: straight legs
    assert len(st.joint_names) == n_servos and st.joint_angles_rad.shape == (n_servos,)
    assert st.torso_height_m == pytest.approx(height_m, abs=0.002)
    assert math.degrees(st.torso_pitch_rad) == pytest.approx(pitch_deg, abs=1.0)
    assert st.foot_contacts.tolist() == [True, True]
    assert st.servo_status == ("active",) * n_servos
    assert np.abs(st.joint_angles_rad).max() < math.radians(2.0)
    assert st.time_s == pytest.approx(0.3)


def test_total_mass_in_small_biped_range() -> None:
    m = load_model(Variant(ankles_driven=True))
    assert 1.0 <= m.body_mass.sum() <= 2.0


def test_positive_hip_moves_foot_forward_and_positive_knee_flexes_backward() -> None:
    plant = MujocoPlant(root="boom")
    drive(plant, 0.5, left_hip=30.0)
    st = plant.state()
    assert math.degrees(st.joint_angles_rad[plant.servo_names.index("left_hip")]) == pytest.approx(30.0, abs=3.0)
    foot_in_torso = body_mat(plant, "torso").T @ (body_pos(plant, "left_foot") - body_pos(plant, "left_thigh"))
    assert foot_in_torso[0] > 0.05  # ankle ahead of the hip
    plant.reset()
    drive(plant, 0.5, left_knee=40.0)
    st = plant.state()
    assert math.degrees(st.joint_angles_rad[plant.servo_names.index("left_knee")]) == pytest.approx(40.0, abs=3.0)
    ankle_in_thigh = body_mat(plant, "left_thigh").T @ (body_pos(plant, "left_foot") - body_pos(plant, "left_shank"))
    assert ankle_in_thigh[0] < -0.03  # the shank folds backward


def test_foot_contacts_follow_the_lifted_foot() -> None:
    plant = MujocoPlant(root="boom")
    st = drive(plant, 0.5, right_hip=40.0, right_knee=40.0)  # shank vertical, foot level and 2 cm up
    assert st.foot_contacts.tolist() == [True, False]
    st = drive(plant, 0.5)
    assert st.foot_contacts.tolist() == [True, True]


def test_positive_ankle_is_dorsiflexion() -> None:
    plant = MujocoPlant(root="boom", ankles_driven=True)
    drive(plant, 0.5, left_knee=40.0, left_ankle=20.0)  # foot in the air
    rel = body_mat(plant, "left_shank").T @ body_mat(plant, "left_foot")
    toe_up = math.degrees(math.atan2(rel[2, 0], rel[0, 0]))
    assert toe_up == pytest.approx(20.0, abs=3.0)


def test_planar_root_reports_pitch_forward_positive() -> None:
    plant = MujocoPlant(root="planar")
    # both hips flexed with the feet on the ground: the torso bows forward by about the hip angle
    st = drive(plant, 0.3, left_hip=20.0, right_hip=20.0)
    assert math.degrees(st.torso_pitch_rad) == pytest.approx(20.0, abs=5.0)


def test_same_inputs_give_bit_identical_trajectories() -> None:
    def trajectory(plant: MujocoPlant) -> np.ndarray:
        plant.reset()
        rows = []
        for k in range(100):
            t = k * FRAME_S
            plant.apply_pulses(pulses_for(plant, left_hip=20 * math.sin(7 * t), right_hip=-20 * math.sin(7 * t),
                                          left_knee=30 + 30 * math.sin(7 * t), right_knee=30 - 30 * math.sin(7 * t)))
            plant.advance(FRAME_S)
            rows.append(np.concatenate([plant.data.qpos, plant.data.qvel]))
        return np.array(rows)

    a = MujocoPlant(root="planar")
    first = trajectory(a)
    assert np.ptp(first[:, 0]) > 0.001  # it moved
    assert np.array_equal(first, trajectory(MujocoPlant(root="planar")))  # a fresh plant
    assert np.array_equal(first, trajectory(a))  # the same plant after reset()


@pytest.mark.parametrize("dt", [0.0015, 0.0, -0.001, float("nan"), float("inf"), 0.0005])
def test_advance_rejects_dt_not_a_whole_multiple(dt: float) -> None:
    plant = MujocoPlant()
    with pytest.raises(ValueError, match="dt_s"):
        plant.advance(dt)
    assert plant.time_s == 0.0


def test_advance_accepts_whole_multiples_with_other_physics_step() -> None:
    assert steps_for(0.02, 0.002) == 10
    plant = MujocoPlant(physics_dt_s=0.002)
    assert plant.advance(0.006).time_s == pytest.approx(0.006)
    with pytest.raises(ValueError, match="dt_s"):
        plant.advance(0.001)


@pytest.mark.parametrize("bad", [float("nan"), float("-inf"), 5000.0, 100.0])
def test_bad_pulses_never_reach_an_actuator(bad: float) -> None:
    plant = MujocoPlant(root="boom", servo_params=ServoParams(timeout_s=10.0))  # no limp during the test
    i = plant.servo_names.index("left_hip")
    drive(plant, 0.3, left_hip=10.0)
    ctrl_before = plant.data.ctrl[plant._act[i]]
    pulses = pulses_for(plant, left_hip=10.0)
    pulses[i] = bad
    for _ in range(5):
        accepted = plant.apply_pulses(pulses)
        assert not accepted[i] and accepted.sum() == len(pulses) - 1
        st = plant.advance(FRAME_S)
        assert np.isfinite(plant.data.ctrl).all()
        assert plant.data.ctrl[plant._act[i]] == ctrl_before
    assert st.pulses_rejected == 5
    assert math.degrees(st.joint_angles_rad[i]) == pytest.approx(10.0, abs=2.0)


def test_pulse_out_of_configured_limits_is_rejected() -> None:
    cal = ServoCalibration(name="left_hip", min_us=1400, max_us=1600)
    plant = MujocoPlant(calibrations=(cal,))
    accepted = plant.apply_pulses(np.array([1650.0, 1500.0, 1500.0, 1500.0]))
    assert accepted.tolist() == [False, True, True, True]


def test_limp_after_timeout_switches_actuators_off_then_resumes() -> None:
    plant = MujocoPlant(root="boom", servo_params=ServoParams(safe_state="limp", timeout_s=0.06))
    drive(plant, 0.3)
    st = plant.advance(0.1)  # no pulses for 100 ms
    assert st.servo_status == ("limp",) * 4
    assert np.all(plant.data.actuator_force == 0.0)
    st = drive(plant, 0.5)
    assert st.servo_status == ("active",) * 4
    assert np.abs(plant.data.actuator_force).max() > 0.0


def test_hold_after_timeout_keeps_joints_powered() -> None:
    plant = MujocoPlant(root="boom", servo_params=ServoParams(safe_state="hold", timeout_s=0.06))
    drive(plant, 0.3, left_knee=20.0, right_knee=20.0)
    st = plant.advance(0.5)
    assert st.servo_status == ("hold",) * 4
    assert np.degrees(st.joint_angles_rad[2:]) == pytest.approx([20.0, 20.0], abs=3.0)
    assert st.torso_height_m > 0.17


def test_from_config_uses_plant_settings_and_servo_order() -> None:
    cfg = load_config(overrides=["plant.root='planar'", "plant.safe_state='hold'", "plant.pwm_hz=100.0"])
    plant = MujocoPlant.from_config(cfg)
    assert plant.variant.root == "planar"
    assert plant.servo_names == tuple(s.name for s in cfg.servos)
    assert plant.servos.params.safe_state == "hold" and plant.servos.params.pwm_hz == 100.0
    assert plant.servos.params.timeout_s == pytest.approx(3 / 50.0)


def test_unknown_servo_name_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="left_ankle"):
        MujocoPlant(ankles_driven=False, calibrations=(ServoCalibration(name="left_ankle"),))
