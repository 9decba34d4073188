"""Parity: fmu/plant/servo.c vs the Python servo model it re-implements (plant/servo.py), through ctypes on servo.c
compiled alone."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from common.config import ServoCalibration
from fmu.build import compile_shared
from fmu.plant.build import HERE
from plant.servo import ServoArray, ServoParams


class _ParamsC(ctypes.Structure):
    _fields_ = [("pwm_hz", ctypes.c_double), ("speed_rad_s", ctypes.c_double), ("deadband_us", ctypes.c_double),
                ("delay_s", ctypes.c_double), ("timeout_s", ctypes.c_double), ("safe_state", ctypes.c_int),
                ("queue_len", ctypes.c_int)]


class _CalC(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("centre_us", "us_per_deg", "sign", "min_us", "max_us")]


N_MAX, Q_MAX = 6, 1024
D6, I6, U6, L6 = ctypes.c_double * N_MAX, ctypes.c_int * N_MAX, ctypes.c_ubyte * N_MAX, ctypes.c_longlong * N_MAX


class _ServoC(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("p", _ParamsC), ("cal", _CalC * N_MAX), ("q_t", ctypes.c_double * Q_MAX),
                ("q_pulse", D6 * Q_MAX), ("q_valid", U6 * Q_MAX), ("q_head", ctypes.c_int), ("q_count", ctypes.c_int),
                ("setpoint_rad", D6), ("target_rad", D6), ("target_us", D6), ("last_pulse_s", D6), ("status", I6),
                ("forced_limp", U6), ("accepted", L6), ("rejected", L6), ("timeouts", L6),
                ("queue_dropped", ctypes.c_longlong)]


@pytest.fixture(scope="module")
def servo_lib(tmp_path_factory):
    so = tmp_path_factory.mktemp("servo") / "servo.so"
    compile_shared([HERE / "servo.c"], so, [HERE], cflags=["-fvisibility=default"])
    lib = ctypes.CDLL(str(so))
    assert lib.servo_sizeof() == ctypes.sizeof(_ServoC)   # the ctypes mirror matches servo.h
    lib.servo_next_frame_s.restype = ctypes.c_double
    lib.servo_next_frame_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.servo_apply.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    lib.servo_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p]
    lib.servo_force_safe.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.servo_init.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_int, ctypes.c_void_p]
    lib.servo_check.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    return lib


CALS = (ServoCalibration(name="a"), ServoCalibration(name="b", centre_us=1450, us_per_deg=12.5, sign=-1, min_us=800, max_us=2100),
        ServoCalibration(name="c", centre_us=1600, us_per_deg=8.0), ServoCalibration(name="d", sign=-1, min_us=900))


def _c_servo(lib, params: ServoParams, cals, measured: np.ndarray) -> _ServoC:
    p = _ParamsC(params.pwm_hz, params.speed_rad_s, params.deadband_us, params.delay_s, params.timeout_s,
                 1 if params.safe_state == "limp" else 2, params.queue_len)
    c = (_CalC * N_MAX)(*[_CalC(x.centre_us, x.us_per_deg, float(x.sign), x.min_us, x.max_us) for x in cals])
    err = ctypes.create_string_buffer(256)
    assert lib.servo_check(ctypes.byref(p), c, len(cals), err, 256) == 1, err.value
    s = _ServoC()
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
    p = _ParamsC(10.0, 6.2, 4.0, 0.001, 0.06, 1, 16)
    c = (_CalC * N_MAX)(*[_CalC(1500, 10, 1, 700, 2300)] * N_MAX)
    err = ctypes.create_string_buffer(256)
    assert servo_lib.servo_check(ctypes.byref(p), c, 4, err, 256) == 0 and b"pwm_hz" in err.value
    p.pwm_hz = 50.0
    c[2].sign = 0.5
    assert servo_lib.servo_check(ctypes.byref(p), c, 4, err, 256) == 0 and b"servo 2 sign" in err.value
