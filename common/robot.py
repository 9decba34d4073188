"""The RedBot's description: its servos (one per joint) and their order, mechanical joint ranges, the boom's torso
pitch, servo calibrations and the one pulse <-> angle conversion every role uses.

    SERVOS                          the six servo slots in codec order; FIVE_LINK_SERVOS (ankles locked) = the
                                    first four, SEVEN_LINK_SERVOS (ankles driven) = all six; servos_for(ankles)
    JOINT_RANGE_DEG, joint_range_deg(servo)   mechanical range per joint kind (hip, knee, ankle)
    BOOM_PITCH_DEG                  torso pitch the boom holds; THIGH_M, SHANK_M the leg's segment lengths
    PULSE_MIN_US..PULSE_MAX_US      the pulse-width envelope any calibration may use; DEFAULT_* the default calibration
    PWM_HZ_MIN..PWM_HZ_MAX          PWM frame rates a servo takes (analogue 50 Hz, digital up to 333 Hz)
    ServoCalibration                one servo's calibration (the config's `servos` entries)
    Calibrations(cals)              the conversion, vectorised over servos: pulse_us(angle_deg), angle_deg(pulse_us),
                                    angle_rad(pulse_us), accepts(pulse_us), angle_range_deg()
    with_defaults(cals, names)      the given calibrations plus the default one for every name not given

Forward: pulse_us = centre_us + sign * us_per_deg * angle_deg, NaN -> centre_us, clamped to [min_us, max_us]
(optionally rounded to whole us first, the controller's command resolution). Inverse: angle_deg = (pulse_us -
centre_us) / (sign * us_per_deg). A pulse is accepted if it is finite and inside [min_us, max_us].
Pure Python and numpy: no MuJoCo (tests/test_robot.py checks this description against plant/models/redbot.xml).

C twin: plant/native/servo.c (servo_check, servo_cal_accepts, servo_cal_angle_rad), with the numbers generated into
robot.h by fmu/plant/build.py (tests/parity/test_servo_c_vs_robot_py.py); fmu/cpg/cpg_core.c compute_outputs, the
forward conversion (tests/parity/test_cpg_core_vs_controller.py).
"""
from __future__ import annotations

from typing import Literal, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

SERVOS: tuple[str, ...] = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")
FIVE_LINK_SERVOS = SERVOS[:4]
SEVEN_LINK_SERVOS = SERVOS
ANKLE_SERVOS = SERVOS[4:]
FOOT_GEOMS = ("left_foot", "right_foot")

JOINT_RANGE_DEG: dict[str, tuple[float, float]] = {"hip": (-80.0, 80.0), "knee": (-10.0, 80.0), "ankle": (-45.0, 45.0)}
"""Mechanical joint ranges (redbot.xml joint range = actuator ctrlrange, here in whole degrees)."""

BOOM_PITCH_DEG = 15.0
"""Torso pitch the boom holds, + forward (redbot.xml custom numeric boom_pitch_rad)."""

THIGH_M, SHANK_M = 0.085, 0.085
"""Hip to knee and knee to ankle (redbot.xml capsules), for the controller's leg kinematics."""

PULSE_MIN_US, PULSE_MAX_US = 500.0, 2500.0
US_PER_DEG_MAX = 50.0
# 700-2300 us = +-80 deg about the straight leg at 10 us/deg: the hip range, and the human knee (0..68 deg
# flexion) and hip (-1..39 deg) profiles fit with margin.
DEFAULT_CENTRE_US, DEFAULT_US_PER_DEG, DEFAULT_SIGN = 1500.0, 10.0, 1
DEFAULT_MIN_US, DEFAULT_MAX_US = 700.0, 2300.0

PWM_HZ_MIN, PWM_HZ_MAX = 20.0, 333.0
DEFAULT_PWM_HZ = 50.0


def servos_for(ankles_driven: bool) -> tuple[str, ...]:
    """The servos of the seven-link (ankles driven) or five-link (ankles locked) RedBot, in slot order."""
    return SEVEN_LINK_SERVOS if ankles_driven else FIVE_LINK_SERVOS


def joint_range_deg(servo: str) -> tuple[float, float]:
    """Mechanical range of the joint a servo drives ("left_knee" -> the knee's)."""
    kind = servo.rpartition("_")[2]
    if kind not in JOINT_RANGE_DEG:
        raise KeyError(f"servo {servo!r}: no joint kind {kind!r}; known {sorted(JOINT_RANGE_DEG)}")
    return JOINT_RANGE_DEG[kind]


def _pulse_us(centre, scale, lo, hi, angle_deg, round_us: bool):
    with np.errstate(invalid="ignore", over="ignore"):
        pulse = centre + scale * np.asarray(angle_deg, dtype=np.float64)
    nan = np.isnan(pulse)
    if nan.any():
        pulse = np.where(nan, centre, pulse)             # no command -> centre, never out of range
    if round_us:
        pulse = np.rint(pulse)
    return np.minimum(np.maximum(pulse, lo), hi)     # np.clip's result, in a third of its time


def _angle_deg(centre, scale, pulse_us):
    with np.errstate(over="ignore"):
        return (np.asarray(pulse_us, dtype=np.float64) - centre) / scale


def _accepts(lo, hi, pulse_us):
    p = np.asarray(pulse_us, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.isfinite(p) & (p >= lo) & (p <= hi)


def _out(x):
    return float(x) if np.ndim(x) == 0 else x


class ServoCalibration(BaseModel):
    """Maps a joint angle to a hobby-servo pulse width: pulse_us = centre_us + sign * us_per_deg * angle_deg."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    name: str
    centre_us: float = Field(DEFAULT_CENTRE_US, ge=PULSE_MIN_US, le=PULSE_MAX_US)
    us_per_deg: float = Field(DEFAULT_US_PER_DEG, gt=0.0, le=US_PER_DEG_MAX)
    sign: Literal[-1, 1] = DEFAULT_SIGN
    min_us: float = Field(DEFAULT_MIN_US, ge=PULSE_MIN_US, le=PULSE_MAX_US)
    max_us: float = Field(DEFAULT_MAX_US, ge=PULSE_MIN_US, le=PULSE_MAX_US)

    @model_validator(mode="after")
    def _limits_ordered(self) -> "ServoCalibration":
        if not self.min_us < self.max_us:
            raise ValueError(f"min_us ({self.min_us}) must be < max_us ({self.max_us})")
        if not self.min_us <= self.centre_us <= self.max_us:
            raise ValueError(f"centre_us ({self.centre_us}) must lie in [min_us, max_us] = [{self.min_us}, {self.max_us}]")
        return self

    @property
    def scale_us_per_deg(self) -> float:
        return self.sign * self.us_per_deg

    def pulse_us(self, angle_deg, round_us: bool = False):
        """Pulse width [us] for a servo angle [deg] (scalar or array), clamped; see the module docstring."""
        return _out(_pulse_us(self.centre_us, self.scale_us_per_deg, self.min_us, self.max_us, angle_deg, round_us))

    def angle_deg(self, pulse_us):
        """Servo angle [deg] for a pulse width [us] (scalar or array)."""
        return _out(_angle_deg(self.centre_us, self.scale_us_per_deg, pulse_us))


class Calibrations:
    """The conversion over several servos at once (arrays in the order of the given calibrations)."""

    def __init__(self, calibrations: Sequence[ServoCalibration]):
        self.names = tuple(c.name for c in calibrations)
        self.n = len(self.names)
        self.centre_us = np.array([c.centre_us for c in calibrations], dtype=np.float64)
        self.scale_us_per_deg = np.array([c.scale_us_per_deg for c in calibrations], dtype=np.float64)
        self.min_us = np.array([c.min_us for c in calibrations], dtype=np.float64)
        self.max_us = np.array([c.max_us for c in calibrations], dtype=np.float64)

    def pulse_us(self, angle_deg: np.ndarray, round_us: bool = False) -> np.ndarray:
        """Pulse widths [us] for servo angles [deg]: NaN -> centre, (rounded to 1 us,) clamped to the limits."""
        return _pulse_us(self.centre_us, self.scale_us_per_deg, self.min_us, self.max_us, angle_deg, round_us)

    def angle_deg(self, pulse_us: np.ndarray) -> np.ndarray:
        """Servo angles [deg] for pulse widths [us] (no clamping: the inverse of the unclamped forward map)."""
        return _angle_deg(self.centre_us, self.scale_us_per_deg, pulse_us)

    def angle_rad(self, pulse_us: np.ndarray) -> np.ndarray:
        """Servo angles [rad] for pulse widths [us]."""
        return np.radians(self.angle_deg(pulse_us))

    def accepts(self, pulse_us: np.ndarray) -> np.ndarray:
        """Mask of the pulses a servo takes: finite and inside [min_us, max_us]."""
        return _accepts(self.min_us, self.max_us, pulse_us)

    def angle_range_deg(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) servo angle [deg] the pulse limits allow, per servo (a sign of -1 swaps the ends)."""
        a, b = self.angle_deg(self.min_us), self.angle_deg(self.max_us)
        return np.minimum(a, b), np.maximum(a, b)


def with_defaults(calibrations: Sequence[ServoCalibration], names: Sequence[str]) -> tuple[ServoCalibration, ...]:
    """The given calibrations in their order, then the default calibration for each of `names` not among them."""
    given = {c.name for c in calibrations}
    return tuple(calibrations) + tuple(ServoCalibration(name=n) for n in names if n not in given)

