"""fmu/plant/servo.c compiled alone (with the robot.h that fmu/plant/build.py generates from common/robot.py) and
its structs mirrored in ctypes, for the parity tests of servo.c against plant/servo.py and common/robot.py."""
from __future__ import annotations

import ctypes
from pathlib import Path

from common.robot import SERVOS, ServoCalibration
from fmu.build import compile_shared
from fmu.plant.build import HERE, robot_header
from plant.servo import ServoParams


class ParamsC(ctypes.Structure):
    _fields_ = [("pwm_hz", ctypes.c_double), ("speed_rad_s", ctypes.c_double), ("deadband_us", ctypes.c_double),
                ("delay_s", ctypes.c_double), ("timeout_s", ctypes.c_double), ("safe_state", ctypes.c_int),
                ("queue_len", ctypes.c_int)]


class CalC(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("centre_us", "us_per_deg", "sign", "min_us", "max_us")]


N_MAX, Q_MAX = len(SERVOS), 1024
D6, I6, U6, L6 = ctypes.c_double * N_MAX, ctypes.c_int * N_MAX, ctypes.c_ubyte * N_MAX, ctypes.c_longlong * N_MAX


class ServoC(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("p", ParamsC), ("cal", CalC * N_MAX), ("q_t", ctypes.c_double * Q_MAX),
                ("q_pulse", D6 * Q_MAX), ("q_valid", U6 * Q_MAX), ("q_head", ctypes.c_int), ("q_count", ctypes.c_int),
                ("setpoint_rad", D6), ("target_rad", D6), ("target_us", D6), ("last_pulse_s", D6), ("status", I6),
                ("forced_limp", U6), ("accepted", L6), ("rejected", L6), ("timeouts", L6),
                ("queue_dropped", ctypes.c_longlong)]


def params_c(params: ServoParams) -> ParamsC:
    return ParamsC(params.pwm_hz, params.speed_rad_s, params.deadband_us, params.delay_s, params.timeout_s,
                   1 if params.safe_state == "limp" else 2, params.queue_len)


def cal_c(cal: ServoCalibration) -> CalC:
    return CalC(cal.centre_us, cal.us_per_deg, float(cal.sign), cal.min_us, cal.max_us)


def load_servo_lib(out_dir: Path) -> ctypes.CDLL:
    """Generate robot.h into out_dir, compile servo.c there with every function visible, load it."""
    out_dir = Path(out_dir)
    (out_dir / "robot.h").write_text(robot_header())
    so = out_dir / "servo.so"
    compile_shared([HERE / "servo.c"], so, [HERE, out_dir], cflags=["-fvisibility=default"])
    lib = ctypes.CDLL(str(so))
    assert lib.servo_sizeof() == ctypes.sizeof(ServoC)   # the ctypes mirror matches servo.h
    lib.servo_next_frame_s.restype = ctypes.c_double
    lib.servo_next_frame_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.servo_apply.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    lib.servo_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p]
    lib.servo_force_safe.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.servo_init.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_int, ctypes.c_void_p]
    lib.servo_check.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.servo_cal_accepts.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.servo_cal_angle_rad.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.servo_cal_angle_rad.restype = ctypes.c_double
    return lib
