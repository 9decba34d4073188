"""plant/native's servo.c, the library the MuJoCo plant itself loads (plant.native.build.library), and its structs
mirrored in ctypes (plant.native.servo), for the parity tests of servo.c against plant/servo.py and common/robot.py."""
from __future__ import annotations

import ctypes

from plant.native.build import library
from plant.native.servo import N_MAX, CalC, ParamsC, ServoC, cal_c, params_c

__all__ = ["N_MAX", "CalC", "ParamsC", "ServoC", "cal_c", "params_c", "load_servo_lib"]


def load_servo_lib() -> ctypes.CDLL:
    lib = library()
    assert lib.servo_sizeof() == ctypes.sizeof(ServoC)   # the ctypes mirror matches servo.h
    return lib
