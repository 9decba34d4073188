"""Parity: plant/native/servo.c's calibration limits and pulse -> angle conversion vs common/robot.py (ServoCalibration,
Calibrations), through ctypes on servo.c compiled alone with the robot.h generated from common/robot.py
(parity.servo_c): many calibrations, pulses and parameter values, with NaN, infinities and the edges."""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from pydantic import ValidationError

from common import robot
from common.config import ConfigError, load_config
from common.robot import Calibrations, ServoCalibration
from parity.servo_c import CalC, ParamsC, cal_c, params_c
from plant.servo import ServoParams

INF, NAN = math.inf, math.nan


def _calibrations(rng: np.random.Generator, n: int) -> list[ServoCalibration]:
    """Valid calibrations: the envelope's edges and extremes first, then random ones."""
    lo, hi = robot.PULSE_MIN_US, robot.PULSE_MAX_US
    out = [ServoCalibration(name="default"),
           ServoCalibration(name="envelope", centre_us=lo, min_us=lo, max_us=hi, us_per_deg=robot.US_PER_DEG_MAX),
           ServoCalibration(name="top", centre_us=hi, min_us=np.nextafter(hi, 0.0), max_us=hi, sign=-1),
           ServoCalibration(name="fine", centre_us=1234.5678, us_per_deg=1e-6, sign=-1, min_us=1234.5, max_us=1300.25)]
    while len(out) < n:
        a, b = np.sort(rng.uniform(lo, hi, 2))
        out.append(ServoCalibration(name=f"r{len(out)}", min_us=a, max_us=b, centre_us=rng.uniform(a, b),
                                    us_per_deg=rng.uniform(0.0, robot.US_PER_DEG_MAX) or 1.0,
                                    sign=int(rng.choice([-1, 1]))))
    return out


def _pulses(rng: np.random.Generator, cal: ServoCalibration) -> np.ndarray:
    """Special values, each limit and its neighbours, the centre, then random pulses around the limits."""
    special = [NAN, INF, -INF, 0.0, -0.0, 5e-324, 1e308, -1e308, robot.PULSE_MIN_US, robot.PULSE_MAX_US]
    edges = [cal.min_us, cal.max_us, cal.centre_us]
    near = [np.nextafter(x, d) for x in edges[:2] for d in (-INF, INF)]
    return np.array(special + edges + near + list(rng.uniform(cal.min_us - 200.0, cal.max_us + 200.0, 24)))


def test_c_accepts_and_converts_each_pulse_as_robot_py(servo_lib) -> None:
    """servo_cal_accepts == Calibrations.accepts and servo_cal_angle_rad == Calibrations.angle_rad bit for bit
    (NaN for NaN, infinities for infinities), for 300 calibrations x 41 pulses; the scalar conversion agrees."""
    rng = np.random.default_rng(11)
    cals = _calibrations(rng, 300)
    pulses = np.stack([_pulses(rng, c) for c in cals], axis=1)            # (pulse, servo)
    vec = Calibrations(cals)
    acc_py, rad_py = vec.accepts(pulses), vec.angle_rad(pulses)
    acc_c, rad_c = np.zeros(pulses.shape, dtype=bool), np.zeros(pulses.shape)
    for k, cal in enumerate(cals):
        c = cal_c(cal)
        for i, p in enumerate(pulses[:, k]):
            acc_c[i, k] = servo_lib.servo_cal_accepts(ctypes.byref(c), float(p)) == 1
            rad_c[i, k] = servo_lib.servo_cal_angle_rad(ctypes.byref(c), float(p))
        np.testing.assert_array_equal(cal.angle_deg(pulses[:, k]), vec.angle_deg(pulses)[:, k])
    np.testing.assert_array_equal(acc_c, acc_py)
    np.testing.assert_array_equal(rad_c, rad_py)
    assert acc_py.any() and not acc_py.all() and np.isnan(rad_py).any() and np.isinf(rad_py).any()


def _check_c(lib, params: ParamsC, cal: CalC) -> tuple[bool, str]:
    err = ctypes.create_string_buffer(256)
    ok = lib.servo_check(ctypes.byref(params), ctypes.byref(cal), 1, err, 256) == 1
    return ok, err.value.decode()


def _valid_py(**fields) -> bool:
    try:
        ServoCalibration(name="x", **fields)
        return True
    except ValidationError:
        return False


def test_c_servo_check_accepts_exactly_the_calibrations_robot_py_accepts(servo_lib) -> None:
    """servo_check vs ServoCalibration's validation over 4000 calibrations drawn from edge values (the envelope's
    limits and their neighbours, NaN, infinities, zero and negative slopes, min >= max, centre outside)."""
    rng = np.random.default_rng(5)
    lo, hi, s_max = robot.PULSE_MIN_US, robot.PULSE_MAX_US, robot.US_PER_DEG_MAX
    pulse_pool = [lo, hi, np.nextafter(lo, 0.0), np.nextafter(hi, INF), 700.0, 1500.0, 2300.0, NAN, INF, -INF]
    slope_pool = [0.0, -1.0, 5e-324, 10.0, s_max, np.nextafter(s_max, INF), NAN, INF]
    p = params_c(ServoParams())
    pools = {"centre_us": pulse_pool, "min_us": pulse_pool, "max_us": pulse_pool, "us_per_deg": slope_pool,
             "sign": [-1, 1, 0, 2]}
    n_ok = 0
    for _ in range(4000):
        a, b = np.sort(rng.uniform(400.0, 2600.0, 2))             # a random calibration, perhaps outside the envelope
        f = {"centre_us": rng.uniform(a, b), "min_us": a, "max_us": b, "us_per_deg": rng.uniform(0.0, 60.0),
             "sign": int(rng.choice([-1, 1]))}
        for k in rng.choice(list(pools), size=rng.integers(0, 3), replace=False):   # then up to two edge values
            f[k] = rng.choice(pools[k])
        f = {k: int(v) if k == "sign" else float(v) for k, v in f.items()}
        ok_c, why = _check_c(servo_lib, p, CalC(f["centre_us"], f["us_per_deg"], float(f["sign"]), f["min_us"], f["max_us"]))
        assert ok_c == _valid_py(**f), f"{f}: C says {ok_c} ({why})"
        n_ok += ok_c
    assert 100 < n_ok < 3900                                # both outcomes exercised


@pytest.mark.parametrize("pwm_hz", [robot.PWM_HZ_MIN, robot.PWM_HZ_MAX, np.nextafter(robot.PWM_HZ_MIN, 0.0),
                                    np.nextafter(robot.PWM_HZ_MAX, INF), robot.DEFAULT_PWM_HZ, NAN, INF, 0.0])
def test_pwm_range_is_the_same_in_c_servo_params_and_the_config(servo_lib, pwm_hz: float) -> None:
    """The PWM frame rate range (common.robot) as servo_check, ServoParams and the config's plant.pwm_hz apply it."""
    ok_c, why = _check_c(servo_lib, ParamsC(pwm_hz, 6.2, 4.0, 0.001, 0.06, 1, 16), cal_c(ServoCalibration(name="x")))
    try:
        ServoParams(pwm_hz=pwm_hz)
        ok_params = True
    except ValueError as e:
        ok_params = False
        assert "pwm_hz" in str(e) and f"[{robot.PWM_HZ_MIN:g}, {robot.PWM_HZ_MAX:g}]" in str(e)
    try:
        load_config(overrides={"plant.pwm_hz": pwm_hz})
        ok_config = True
    except ConfigError as e:
        ok_config = False
        assert "plant.pwm_hz" in str(e)
    assert ok_c == ok_params == ok_config == (robot.PWM_HZ_MIN <= pwm_hz <= robot.PWM_HZ_MAX), why
    if not ok_c:
        assert "pwm_hz" in why and f"[{robot.PWM_HZ_MIN:g}, {robot.PWM_HZ_MAX:g}]" in why
