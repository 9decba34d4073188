"""Hobby-servo model for an array of servos: pulse width in, position set-point and power state out.

Pure and stateful, written so that it ports line by line to C (fixed-size arrays, no allocation per step):

    apply(pulses_us, now_s, enabled)   a command arrives: validate, queue for the next PWM frame
    step(dt_s, now_s, measured_rad)    once per physics step: latch due pulses, dead band, timeout,
                                       speed limit; returns (set-point [rad], powered mask)

What is modelled, and why (sources in docs/plant.md):
- calibration: the target angle is common.robot.Calibrations.angle_rad(pulse), the inverse of the controller's map;
- a pulse that Calibrations.accepts refuses (not finite, outside [min_us, max_us]) is counted, never applied;
- transport delay, then the PWM frame: a pulse takes effect at the first frame boundary k / pwm_hz at or after
  arrival + delay (the pulse generator latches new widths only at a frame start); the latest pulse wins;
- dead band: a pulse within deadband_us of the pulse in effect does not move the target;
- speed limit: the set-point slews towards the target at no more than speed_rad_s (the servo's no-load speed);
- the servo's internal position loop and its stall torque are the MuJoCo position actuator (plant/models/redbot.xml);
- no valid pulse for longer than timeout_s: the servo goes LIMP (unpowered; the set-point follows the measured
  angle, so it resumes from where it is) or HOLDs (keeps driving to its last target), per safe_state; it becomes
  ACTIVE again when the next valid pulse takes effect. Before its first pulse a servo is in the safe state.
- force_safe(limp): the plant's command watchdog or an ESTOP puts every servo in the safe state at once (pending
  and in-effect pulses forgotten); limp=True makes it LIMP whatever safe_state says (ESTOP), until a new pulse.

C twin: plant/native/servo.c (tests/parity/test_servo_c_vs_servo_py.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from common import robot
from common.robot import Calibrations, ServoCalibration

ACTIVE, LIMP, HOLD = 0, 1, 2
STATUS_NAMES = ("active", "limp", "hold")
_TIME_EPS_S = 1e-9  # float tolerance on frame boundaries and due times


@dataclass(frozen=True)
class ServoParams:
    """Servo-model parameters shared by all servos of an array (defaults: a standard-size metal-gear hobby servo)."""

    pwm_hz: float = robot.DEFAULT_PWM_HZ   # PWM frame rate, in [robot.PWM_HZ_MIN, robot.PWM_HZ_MAX]
    speed_rad_s: float = 6.2      # no-load speed 0.17 s / 60 deg
    deadband_us: float = 4.0      # typical datasheet dead-band width 3-5 us
    delay_s: float = 0.001        # transport delay from command arrival to the pulse generator
    timeout_s: float = 0.06       # no valid pulse for this long -> safe state (3 frames at 50 Hz)
    safe_state: Literal["limp", "hold"] = "limp"
    queue_len: int = 16           # pending (delayed) commands kept; the oldest is dropped and counted when full

    def __post_init__(self) -> None:
        checks = (
            ("pwm_hz", robot.PWM_HZ_MIN <= self.pwm_hz <= robot.PWM_HZ_MAX, f"in [{robot.PWM_HZ_MIN:g}, {robot.PWM_HZ_MAX:g}]"),
            ("speed_rad_s", self.speed_rad_s > 0 and math.isfinite(self.speed_rad_s), "> 0"),
            ("deadband_us", 0.0 <= self.deadband_us <= 50.0, "in [0, 50]"),
            ("delay_s", 0.0 <= self.delay_s <= 1.0, "in [0, 1]"),
            ("timeout_s", 0.0 < self.timeout_s <= 60.0, "in (0, 60]"),
            ("safe_state", self.safe_state in ("limp", "hold"), "'limp' or 'hold'"),
            ("queue_len", isinstance(self.queue_len, int) and 1 <= self.queue_len <= 1024, "an int in [1, 1024]"),
        )
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"servo parameter {name} = {getattr(self, name)!r}: must be {allowed}")


class ServoArray:
    """N hobby servos with one calibration each and shared ServoParams."""

    def __init__(self, calibrations: Sequence[ServoCalibration], params: ServoParams = ServoParams()):
        if not calibrations:
            raise ValueError("calibrations: need at least one servo")
        self.names = tuple(c.name for c in calibrations)
        self.params = params
        self.n = n = len(calibrations)
        self.cal = Calibrations(calibrations)
        k = params.queue_len
        self._q_t = np.zeros(k)                    # due time of each pending command [s]
        self._q_pulse = np.zeros((k, n))
        self._q_valid = np.zeros((k, n), dtype=bool)
        self.reset(np.zeros(n))

    def reset(self, measured_rad: np.ndarray) -> None:
        """Power-on state: no pulse yet (safe state), set-point and target at the measured angles, counters zero."""
        measured = self._vector(measured_rad, "measured_rad")
        self.setpoint_rad = measured.copy()
        self.target_rad = measured.copy()
        self.target_us = np.full(self.n, np.nan)           # pulse in effect (NaN: none yet)
        self.last_pulse_s = np.full(self.n, -np.inf)        # when the last valid pulse took effect
        self.status = np.full(self.n, self._safe_code())
        self._all_active = False                            # cached status summary, recomputed on any change
        self._settled = False                               # every set-point is at its target (no slew to do)
        self._limp = self.status == LIMP
        self._any_limp = bool(self._limp.any())
        self._powered = ~self._limp
        self.power_version = getattr(self, "power_version", 0) + 1   # changes whenever _powered does
        self._oldest_pulse_s = -np.inf                      # last_pulse_s.min(): all alive while now is near it
        self.accepted = np.zeros(self.n, dtype=np.int64)
        self.rejected = np.zeros(self.n, dtype=np.int64)
        self.timeouts = np.zeros(self.n, dtype=np.int64)    # ACTIVE -> safe-state transitions
        self.forced_limp = np.zeros(self.n, dtype=bool)     # limp (ESTOP) until the next valid pulse takes effect
        self.queue_dropped = 0
        self._q_head = 0
        self._q_count = 0

    def _safe_code(self) -> int:
        return LIMP if self.params.safe_state == "limp" else HOLD

    def _vector(self, x: np.ndarray, name: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n,):
            raise ValueError(f"{name}: expected shape ({self.n},) for servos {list(self.names)}, got {a.shape}")
        return a

    def next_frame_s(self, t_s: float) -> float:
        """First PWM frame boundary at or after t_s."""
        k = math.ceil(t_s * self.params.pwm_hz - _TIME_EPS_S)
        return k / self.params.pwm_hz

    def apply(self, pulses_us: np.ndarray, now_s: float, enabled: np.ndarray | None = None) -> np.ndarray:
        """A command arrives at now_s. Returns the mask of pulses accepted; bad ones are counted in `rejected`.

        A servo with enabled False gets no pulse in this command (not a rejection).
        """
        with np.errstate(invalid="ignore"):
            pulses = self._vector(pulses_us, "pulses_us")
            send = np.ones(self.n, dtype=bool) if enabled is None else self._vector(enabled, "enabled") != 0.0
            valid = send & self.cal.accepts(pulses)
        self.rejected += send & ~valid
        self.accepted += valid
        if valid.any():
            k = self.params.queue_len
            if self._q_count == k:  # full: drop the oldest pending command
                self._q_head = (self._q_head + 1) % k
                self._q_count -= 1
                self.queue_dropped += 1
            slot = (self._q_head + self._q_count) % k
            self._q_t[slot] = self.next_frame_s(now_s + self.params.delay_s)
            self._q_pulse[slot] = np.where(valid, pulses, 0.0)
            self._q_valid[slot] = valid
            self._q_count += 1
        return valid

    def step(self, dt_s: float, now_s: float, measured_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance the servos over [now_s, now_s + dt_s). Returns (set-point [rad], powered mask); views, do not keep."""
        k = self.params.queue_len
        while self._q_count and self._q_t[self._q_head] <= now_s + _TIME_EPS_S:
            h = self._q_head
            self._latch(self._q_pulse[h], self._q_valid[h], self._q_t[h])
            self._q_head = (h + 1) % k
            self._q_count -= 1
        limit = self.params.timeout_s + _TIME_EPS_S
        if not (self._all_active and now_s - self._oldest_pulse_s <= limit):   # some status changes or stays safe
            alive = (now_s - self.last_pulse_s) <= limit
            self.timeouts += (self.status == ACTIVE) & ~alive
            self.status = np.where(alive, ACTIVE, self._safe_code())
            self.status[self.forced_limp] = LIMP
            self._all_active = bool((self.status == ACTIVE).all())
            self._limp = self.status == LIMP
            self._any_limp = bool(self._limp.any())
            powered = ~self._limp
            if not np.array_equal(powered, self._powered):
                self._powered = powered
                self.power_version += 1
        if not self._settled:
            max_move = self.params.speed_rad_s * dt_s
            move = self.target_rad - self.setpoint_rad
            np.minimum(move, max_move, out=move)
            np.maximum(move, -max_move, out=move)
            self.setpoint_rad += move
            self._settled = bool((self.setpoint_rad == self.target_rad).all())
        if self._any_limp:
            # an unpowered servo's set-point tracks the joint, so on resume it drives from where the joint is
            self.setpoint_rad[self._limp] = np.asarray(measured_rad, dtype=float)[self._limp]
            self._settled = False
        return self.setpoint_rad, self._powered

    def _latch(self, pulses: np.ndarray, valid: np.ndarray, t_s: float) -> None:
        """A queued command reaches the servos at a frame boundary: dead band, then the new target."""
        with np.errstate(invalid="ignore"):
            moved = valid & ~(np.abs(pulses - self.target_us) < self.params.deadband_us)  # NaN target -> moved
        self.target_us = np.where(moved, pulses, self.target_us)
        self.target_rad = np.where(moved, self.cal.angle_rad(pulses), self.target_rad)
        self.last_pulse_s = np.where(valid, t_s, self.last_pulse_s)
        self._oldest_pulse_s = float(self.last_pulse_s.min())
        self.forced_limp &= ~valid
        self._settled = False

    def force_safe(self, limp: bool = False) -> None:
        """Watchdog or ESTOP: forget pending and in-effect pulses, so from the next step every servo is in the safe
        state (limp=True: LIMP whatever safe_state says) until a new valid pulse takes effect."""
        self.last_pulse_s[:] = -np.inf
        self._oldest_pulse_s = -np.inf
        self._q_count = 0
        if limp:
            self.forced_limp[:] = True

    def status_names(self) -> tuple[str, ...]:
        return tuple(STATUS_NAMES[s] for s in self.status)
