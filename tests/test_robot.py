"""The robot description (common/robot.py): it imports neither MuJoCo nor a role package, it agrees with the MJCF
(plant/models/redbot.xml), and its one pulse <-> angle conversion. The C side: tests/parity/test_servo_c_vs_robot_py.py."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from common import robot
from common.config import ConfigError, load_config
from common.robot import Calibrations, ServoCalibration, joint_range_deg, servos_for, with_defaults

ROLES = ("bus", "controller", "plant", "supervisor", "deploy", "fmu", "redbot_hil")


@pytest.mark.integration
def test_the_description_imports_no_mujoco_and_no_role_package() -> None:
    code = ("import sys, common.robot; print(sorted({m.split('.')[0] for m in sys.modules} & "
            f"{set(ROLES) | {'mujoco', 'fmpy'}!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_servo_names_order_and_joint_ranges_match_the_mjcf() -> None:
    """Actuators (= joints) in SERVOS order; joint range = actuator ctrlrange = JOINT_RANGE_DEG; the five-link
    variant keeps the first four; the feet exist."""
    import mujoco

    from plant.model import Variant, load_model

    m = load_model(Variant(root="planar", ankles_driven=True))
    names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(m.nu))
    assert names == robot.SERVOS == robot.SEVEN_LINK_SERVOS == servos_for(True)
    for a, name in enumerate(names):
        j = m.actuator_trnid[a, 0]
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) == name
        assert np.degrees(m.jnt_range[j]) == pytest.approx(joint_range_deg(name), abs=0.01)
        assert np.array_equal(m.actuator_ctrlrange[a], m.jnt_range[j])
    five = load_model(Variant(ankles_driven=False))
    assert tuple(mujoco.mj_id2name(five, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(five.nu)) == \
        robot.FIVE_LINK_SERVOS == servos_for(False) == robot.SERVOS[:4]
    assert robot.ANKLE_SERVOS == robot.SERVOS[4:]
    for g in robot.FOOT_GEOMS:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) >= 0


def test_boom_pitch_matches_the_mjcf_numeric() -> None:
    from plant.model import Variant, boom_pitch_rad, build_spec

    assert boom_pitch_rad(build_spec(Variant())) == pytest.approx(math.radians(robot.BOOM_PITCH_DEG), abs=1e-4)


def test_default_calibration_spans_the_hip_range_inside_the_envelope() -> None:
    d = ServoCalibration(name="left_hip")
    assert (d.centre_us, d.us_per_deg, d.sign, d.min_us, d.max_us) == (
        robot.DEFAULT_CENTRE_US, robot.DEFAULT_US_PER_DEG, robot.DEFAULT_SIGN, robot.DEFAULT_MIN_US, robot.DEFAULT_MAX_US)
    lo, hi = Calibrations([d]).angle_range_deg()
    assert (lo[0], hi[0]) == robot.JOINT_RANGE_DEG["hip"]
    assert robot.PULSE_MIN_US <= d.min_us < d.max_us <= robot.PULSE_MAX_US
    cfg = load_config()
    assert cfg.servos == with_defaults((), robot.FIVE_LINK_SERVOS)
    assert cfg.plant.pwm_hz == robot.DEFAULT_PWM_HZ


def test_calibration_envelope_edges_and_messages() -> None:
    """Any calibration may use the whole envelope; outside it the config names the key, the value and the limit."""
    ServoCalibration(name="x", centre_us=robot.PULSE_MIN_US, min_us=robot.PULSE_MIN_US, max_us=robot.PULSE_MAX_US,
                     us_per_deg=robot.US_PER_DEG_MAX)
    with pytest.raises(ConfigError, match=r"servos\.0\.min_us' = 499\.0: .*greater than or equal to 500"):
        load_config(overrides={"servos": [{"name": "left_hip", "min_us": 499.0}]})
    with pytest.raises(ConfigError, match=r"servos\.0\.us_per_deg' = 50\.5: .*less than or equal to 50"):
        load_config(overrides={"servos": [{"name": "left_hip", "us_per_deg": 50.5}]})
    with pytest.raises(ConfigError, match=r"servos' .*at most 6 items"):
        load_config(overrides={"servos": [{"name": f"s{k}"} for k in range(len(robot.SERVOS) + 1)]})


CALS = (ServoCalibration(name="a"), ServoCalibration(name="b", centre_us=1450, us_per_deg=12.5, sign=-1, min_us=800,
                                                     max_us=2100),
        ServoCalibration(name="c", centre_us=1500, us_per_deg=10, min_us=700.4, max_us=2000))


def test_forward_map_calibrates_replaces_nan_by_the_centre_rounds_then_clamps() -> None:
    cal = Calibrations(CALS)
    assert cal.pulse_us([23.0, 31.0, 10.0]).tolist() == [1730.0, 1450.0 - 12.5 * 31.0, 1600.0]
    assert cal.pulse_us([np.nan] * 3).tolist() == [1500.0, 1450.0, 1500.0]       # no command: centre
    assert cal.pulse_us([np.inf] * 3).tolist() == [2300.0, 800.0, 2000.0]
    assert cal.pulse_us([-1e9] * 3).tolist() == [700.0, 2100.0, 700.4]
    assert cal.pulse_us([0.05, 0.0, -79.97], round_us=True).tolist() == [1500.0, 1450.0, 700.4]  # ties to even
    assert cal.pulse_us([0.06, 0.0, 0.0], round_us=True)[0] == 1501.0
    for k, c in enumerate(CALS):                                                  # scalar = vectorised
        for a in (23.0, -1e9, np.nan, np.inf, 0.05):
            assert c.pulse_us(a) == cal.pulse_us(np.full(3, a))[k]
            assert c.pulse_us(a, round_us=True) == cal.pulse_us(np.full(3, a), round_us=True)[k]
    assert isinstance(CALS[0].pulse_us(1.0), float) and CALS[0].pulse_us([1.0, 2.0]).shape == (2,)


def test_inverse_map_undoes_the_forward_map_and_accepts_only_finite_pulses_inside_the_limits() -> None:
    cal = Calibrations(CALS)
    deg = np.array([23.0, -31.0, 12.5])
    p = cal.pulse_us(deg)
    assert cal.angle_deg(p) == pytest.approx(deg)
    np.testing.assert_array_equal(cal.angle_rad(p), np.radians(cal.angle_deg(p)))
    assert [c.angle_deg(x) for c, x in zip(CALS, p)] == cal.angle_deg(p).tolist()
    assert cal.accepts([700.0, 2100.0, 700.4]).all()
    assert not cal.accepts([np.nextafter(700.0, 0.0), np.nextafter(2100.0, 3000.0), 700.0]).any()
    assert not cal.accepts([np.nan, np.inf, -np.inf]).any()
    lo, hi = cal.angle_range_deg()
    assert lo.tolist() == pytest.approx([-80.0, -52.0, -79.96]) and hi.tolist() == pytest.approx([80.0, 52.0, 50.0])


def test_with_defaults_keeps_the_given_order_then_adds_the_missing_servos() -> None:
    given = (ServoCalibration(name="right_knee", centre_us=1450.0), ServoCalibration(name="left_hip"))
    out = with_defaults(given, robot.SEVEN_LINK_SERVOS)
    assert [c.name for c in out] == ["right_knee", "left_hip", "right_hip", "left_knee", "left_ankle", "right_ankle"]
    assert out[:2] == given and out[2] == ServoCalibration(name="right_hip")
    with pytest.raises(KeyError, match="elbow"):
        joint_range_deg("left_elbow")
