"""Parity: plant/native/servo.c vs the Python servo model it re-implements (plant/servo.py), through ctypes on servo.c
compiled alone (parity.servo_c). Its calibration conversion and limits against common/robot.py:
test_servo_c_vs_robot_py.py."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from common.config import ServoCalibration
from parity.servo_c import N_MAX, CalC, ParamsC, ServoC, cal_c, params_c
from plant.servo import ServoArray, ServoParams

CALS = (ServoCalibration(name="a"), ServoCalibration(name="b", centre_us=1450, us_per_deg=12.5, sign=-1, min_us=800, max_us=2100),
        ServoCalibration(name="c", centre_us=1600, us_per_deg=8.0), ServoCalibration(name="d", sign=-1, min_us=900))


def _c_servo(lib, params: ServoParams, cals, measured: np.ndarray) -> ServoC:
    p = params_c(params)
    c = (CalC * N_MAX)(*[cal_c(x) for x in cals])
    err = ctypes.create_string_buffer(256)
    assert lib.servo_check(ctypes.byref(p), c, len(cals), err, 256) == 1, err.value
    s = ServoC()
    lib.servo_init(ctypes.byref(s), ctypes.byref(p), c, len(cals), (ctypes.c_double * N_MAX)(*measured))
    return s


@pytest.mark.parametrize("params", [
    ServoParams(),
    ServoParams(pwm_hz=333.0, safe_state="hold", deadband_us=10.0, delay_s=0.013, queue_len=2, timeout_s=0.03,
                speed_rad_s=2.0),
], ids=["default", "hold-short-queue"])
def test_c_servo_matches_python_servo_step_by_step(servo_lib, params: ServoParams) -> None:
    """servo.c vs plant/servo.py (ServoArray), step by step over 4000 steps with rejections, dead band, timeouts,
    queue overflow, watchdog and ESTOP: the same set-points, states and counters exactly."""
    rng = np.random.default_rng(7)
    n, dt = len(CALS), 0.001
    measured = rng.uniform(-0.5, 0.5, n)
    py = ServoArray(CALS, params)
    py.reset(measured)
    c = _c_servo(servo_lib, params, CALS, measured)
    base = np.array([x.centre_us for x in CALS])
    pulses = base.copy()
    checked_limp = checked_drop = 0
    for k in range(4000):
        now = k * dt
        if k % 997 == 500:                                 # watchdog / ESTOP
            limp = bool(k % 2)
            py.force_safe(limp)
            servo_lib.servo_force_safe(ctypes.byref(c), int(limp))
        gap = (k // 400) % 3 == 2                          # every third 0.4 s: silence, so the servos time out
        if not gap and rng.random() < 0.4:
            r = rng.random()
            if r < 0.3:
                pulses = pulses + rng.uniform(-6, 6, n)    # dithers around the dead band
            else:
                pulses = base + rng.uniform(-700, 700, n)  # some outside [min_us, max_us]
            if rng.random() < 0.05:
                pulses[rng.integers(n)] = np.nan
            enabled = rng.random(n) < 0.85
            t_arrive = now + (rng.uniform(0, dt) if rng.random() < 0.3 else 0.0)
            acc_py = py.apply(pulses, t_arrive, enabled)
            acc_c = (ctypes.c_ubyte * N_MAX)()
            servo_lib.servo_apply(ctypes.byref(c), (ctypes.c_double * N_MAX)(*pulses),
                                  (ctypes.c_ubyte * N_MAX)(*enabled.astype(np.uint8)), t_arrive, acc_c)
            assert list(acc_c[:n]) == acc_py.astype(int).tolist()
        measured = measured + rng.normal(0, 0.002, n)
        sp, _ = py.step(dt, now, measured)
        servo_lib.servo_step(ctypes.byref(c), dt, now, (ctypes.c_double * N_MAX)(*measured))
        np.testing.assert_array_equal(np.array(c.setpoint_rad[:n]), sp, err_msg=f"set-point at step {k}")
        assert list(c.status[:n]) == py.status.tolist(), f"status at step {k}"
        assert list(c.rejected[:n]) == py.rejected.tolist() and list(c.accepted[:n]) == py.accepted.tolist()
        assert list(c.timeouts[:n]) == py.timeouts.tolist() and c.queue_dropped == py.queue_dropped
        checked_limp += int((py.status == 1).any())
        checked_drop = py.queue_dropped
    assert checked_limp > 100 and py.timeouts.sum() > 0 and py.rejected.sum() > 0   # the run exercised those paths
    if params.queue_len == 2:
        assert checked_drop > 0
    assert servo_lib.servo_next_frame_s(ctypes.byref(c), 0.0201) == py.next_frame_s(0.0201)


def test_c_servo_check_names_the_bad_field(servo_lib) -> None:
    """servo.c's servo_check vs plant/servo.py's ServoParams and calibration checks: it refuses what they refuse,
    naming the field."""
    p = ParamsC(10.0, 6.2, 4.0, 0.001, 0.06, 1, 16)
    c = (CalC * N_MAX)(*[CalC(1500, 10, 1, 700, 2300)] * N_MAX)
    err = ctypes.create_string_buffer(256)
    assert servo_lib.servo_check(ctypes.byref(p), c, 4, err, 256) == 0 and b"pwm_hz" in err.value
    p.pwm_hz = 50.0
    c[2].sign = 0.5
    assert servo_lib.servo_check(ctypes.byref(p), c, 4, err, 256) == 0 and b"servo 2 sign" in err.value


def test_the_fmus_declared_servo_parameter_ranges_are_servo_params_rules() -> None:
    """fmu/plant/build.py's SERVO_PARAM_RANGES (what RedBotPlant.fmu declares and its setters enforce) vs
    plant/servo.py ServoParams: each bound is accepted, the next value beyond it refused. Two differences, both
    documented: a "> 0" rule is declared as >= the smallest normal double (so the FMU refuses the subnormals), and
    timeout_s = 0 means off in the FMU (held inputs), which ServoParams refuses."""
    import math

    from fmu.build import POSITIVE_MIN
    from fmu.plant.build import SERVO_PARAM_RANGES

    for name, (lo, hi) in SERVO_PARAM_RANGES.items():
        step = (lambda x, d: x + d) if name == "queue_len" else (lambda x, d: math.nextafter(x, d * math.inf))
        for bound, direction in ((lo, -1), (hi, 1)):
            if bound is None:
                continue
            if (name, bound) != ("timeout_s", 0.0):
                ServoParams(**{name: bound})
            with pytest.raises(ValueError):
                ServoParams(**{name: 0.0 if bound == POSITIVE_MIN else step(bound, direction)})
    with pytest.raises(ValueError):
        ServoParams(timeout_s=0.0)
