"""plant/servo.py's ServoArray on its C twin (servo.c): the same interface and, step for step, the same numbers
(tests/parity/test_servo_c_vs_servo_py.py), so MujocoPlant can run its physics steps in one C call
(steps.c) without leaving the servo model behind in Python.

    NativeServoArray(calibrations, params)   apply, step, reset, force_safe, status, counters: as ServoArray
    ServoC, ParamsC, CalC                    the ctypes mirror of servo.h's structs
"""
from __future__ import annotations

import ctypes
from typing import Sequence

import numpy as np

from common import robot
from common.robot import Calibrations, ServoCalibration
from plant.servo import LIMP, STATUS_NAMES, ServoParams

N_MAX, Q_MAX = len(robot.SERVOS), 1024
_D, _I, _U, _L = ctypes.c_double * N_MAX, ctypes.c_int * N_MAX, ctypes.c_ubyte * N_MAX, ctypes.c_longlong * N_MAX


class ParamsC(ctypes.Structure):
    _fields_ = [("pwm_hz", ctypes.c_double), ("speed_rad_s", ctypes.c_double), ("deadband_us", ctypes.c_double),
                ("delay_s", ctypes.c_double), ("timeout_s", ctypes.c_double), ("safe_state", ctypes.c_int),
                ("queue_len", ctypes.c_int)]


class CalC(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("centre_us", "us_per_deg", "sign", "min_us", "max_us")]


class ServoC(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("p", ParamsC), ("cal", CalC * N_MAX), ("q_t", ctypes.c_double * Q_MAX),
                ("q_pulse", _D * Q_MAX), ("q_valid", _U * Q_MAX), ("q_head", ctypes.c_int), ("q_count", ctypes.c_int),
                ("setpoint_rad", _D), ("target_rad", _D), ("target_us", _D), ("last_pulse_s", _D), ("status", _I),
                ("forced_limp", _U), ("accepted", _L), ("rejected", _L), ("timeouts", _L),
                ("queue_dropped", ctypes.c_longlong)]


def params_c(params: ServoParams) -> ParamsC:
    return ParamsC(params.pwm_hz, params.speed_rad_s, params.deadband_us, params.delay_s, params.timeout_s,
                   1 if params.safe_state == "limp" else 2, params.queue_len)


def cal_c(cal: ServoCalibration) -> CalC:
    return CalC(cal.centre_us, cal.us_per_deg, float(cal.sign), cal.min_us, cal.max_us)


class NativeServoArray:
    """N hobby servos in servo.c's ServoArray; the arrays below are views of the C struct (read, do not write)."""

    def __init__(self, calibrations: Sequence[ServoCalibration], params: ServoParams = ServoParams(), lib=None):
        from plant.native.build import library

        if not calibrations:
            raise ValueError("calibrations: need at least one servo")
        self.lib = lib or library()
        if self.lib.servo_sizeof() != ctypes.sizeof(ServoC):
            raise RuntimeError("plant/native: the ctypes mirror does not match servo.h")
        self.names = tuple(c.name for c in calibrations)
        self.params = params
        self.n = n = len(calibrations)
        self.cal = Calibrations(calibrations)
        self._p = params_c(params)
        self._cals = (CalC * N_MAX)(*[cal_c(c) for c in calibrations])
        self.c = ServoC()
        self.ptr = ctypes.addressof(self.c)
        self.setpoint_rad = np.ctypeslib.as_array(self.c.setpoint_rad)[:n]
        self.target_rad = np.ctypeslib.as_array(self.c.target_rad)[:n]
        self.target_us = np.ctypeslib.as_array(self.c.target_us)[:n]
        self.last_pulse_s = np.ctypeslib.as_array(self.c.last_pulse_s)[:n]
        self.status = np.ctypeslib.as_array(self.c.status)[:n]
        self.accepted = np.ctypeslib.as_array(self.c.accepted)[:n]
        self.rejected = np.ctypeslib.as_array(self.c.rejected)[:n]
        self.timeouts = np.ctypeslib.as_array(self.c.timeouts)[:n]
        self._in = np.zeros(N_MAX)
        self._in_ptr, self._in_n = self._in.ctypes.data, self._in[:n]
        self._status_key = b""
        self._names_key, self._names = None, ()
        self._enabled = np.ones(N_MAX, dtype=np.uint8)
        self._accepted = np.zeros(N_MAX, dtype=np.uint8)
        self._enabled_ptr, self._accepted_ptr = self._enabled.ctypes.data, self._accepted.ctypes.data
        self._enabled_n, self._accepted_n = self._enabled[:n], self._accepted[:n]
        self.power_version = 0
        self._powered = np.ones(n, dtype=bool)
        err = ctypes.create_string_buffer(256)
        if not self.lib.servo_check(ctypes.byref(self._p), self._cals, n, err, 256):
            raise ValueError(err.value.decode())
        self.lib.servo_init(self.ptr, ctypes.byref(self._p), self._cals, n, self._vec(np.zeros(n), "measured_rad"))
        self._power_changed()

    @property
    def queue_dropped(self) -> int:
        return int(self.c.queue_dropped)

    @property
    def forced_limp(self) -> np.ndarray:
        return np.ctypeslib.as_array(self.c.forced_limp)[:self.n].astype(bool)

    def _vec(self, x, name: str) -> int:
        """x as a C double[N_MAX] (its address), after ServoArray's shape check."""
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n,):
            raise ValueError(f"{name}: expected shape ({self.n},) for servos {list(self.names)}, got {a.shape}")
        self._in_n[:] = a
        return self._in_ptr

    def _power_changed(self) -> np.ndarray:
        key = self.status.tobytes()
        if key != self._status_key:      # a status changed: maybe the power
            self._status_key = key
            powered = self.status != LIMP
            if not np.array_equal(powered, self._powered):
                self._powered = powered
                self.power_version += 1
        return self._powered

    def reset(self, measured_rad) -> None:
        self.lib.servo_reset(self.ptr, self._vec(measured_rad, "measured_rad"))
        self.power_version += 1
        self._powered = self.status != LIMP
        self._status_key = self.status.tobytes()

    def next_frame_s(self, t_s: float) -> float:
        return self.lib.servo_next_frame_s(self.ptr, float(t_s))

    def apply(self, pulses_us, now_s: float, enabled=None) -> np.ndarray:
        en = None
        if enabled is not None:
            e = np.asarray(enabled)
            if e.shape != (self.n,):
                raise ValueError(f"enabled: expected shape ({self.n},) for servos {list(self.names)}, got {e.shape}")
            self._enabled_n[:] = e if e.dtype == bool else e.astype(float) != 0.0
            en = self._enabled_ptr
        self.lib.servo_apply(self.ptr, self._vec(pulses_us, "pulses_us"), en, float(now_s), self._accepted_ptr)
        return self._accepted_n.astype(bool)

    def step(self, dt_s: float, now_s: float, measured_rad) -> tuple[np.ndarray, np.ndarray]:
        self.lib.servo_step(self.ptr, float(dt_s), float(now_s), self._vec(measured_rad, "measured_rad"))
        return self.setpoint_rad, self._power_changed()

    def after_steps(self) -> None:
        """Physics steps ran in C (steps.c): bring the power state up to date."""
        self._power_changed()

    def force_safe(self, limp: bool = False) -> None:
        self.lib.servo_force_safe(self.ptr, int(bool(limp)))

    def status_names(self) -> tuple[str, ...]:
        key = self.status.tobytes()
        if key != self._names_key:        # read once per state snapshot; the status rarely changes
            self._names_key, self._names = key, tuple(STATUS_NAMES[s] for s in self.status)
        return self._names
