"""The one plant interface: the MuJoCo plant and the FMU plant both implement it, so either drops in.

Angles follow the controller's conventions (hip and knee flexion +, 0 = straight leg standing, torso pitch + =
leaning forward); SI units throughout. Pulses are in microseconds, in the order of `servo_names`.
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlantState:
    """A snapshot of the robot; arrays are copies the caller may keep."""

    time_s: float                          # plant (simulated) time
    joint_names: tuple[str, ...]           # the servo-driven joints, in servo order
    joint_angles_rad: np.ndarray
    joint_velocities_rad_s: np.ndarray
    foot_contacts: np.ndarray              # bool [left, right]: the sole touches the ground
    torso_height_m: float                  # hip axis above the ground
    torso_pitch_rad: float                 # + = leaning forward
    x_m: float                             # forward position of the hip axis from its start
    servo_status: tuple[str, ...]          # 'active' | 'limp' | 'hold' per servo
    pulses_rejected: int                   # pulses refused (not finite or outside min_us..max_us) since reset


def steps_for(dt_s: float, physics_dt_s: float) -> int:
    """Number of physics steps in dt_s; dt_s must be a positive whole multiple of physics_dt_s."""
    try:
        ratio = float(dt_s) / physics_dt_s
    except (TypeError, ValueError):
        raise ValueError(f"dt_s = {dt_s!r}: must be a number") from None
    n = round(ratio) if math.isfinite(ratio) else 0
    if n < 1 or abs(ratio - n) > 1e-6:
        raise ValueError(f"dt_s = {dt_s!r}: must be a positive whole multiple of the physics step {physics_dt_s} s")
    return n


class Plant(abc.ABC):
    """reset, apply pulses, advance by dt, read state."""

    servo_names: tuple[str, ...]
    physics_dt_s: float

    @abc.abstractmethod
    def reset(self) -> PlantState:
        """Back to the initial pose at time 0, servos without pulse, counters zero."""

    @abc.abstractmethod
    def apply_pulses(self, pulses_us: np.ndarray, enabled: np.ndarray | None = None, now_s: float | None = None) -> np.ndarray:
        """A command arrives (at plant time now_s, default: now). Returns the accepted mask; bad pulses are counted."""

    @abc.abstractmethod
    def advance(self, dt_s: float) -> PlantState:
        """Simulate dt_s (a whole multiple of physics_dt_s, else ValueError) and return the new state."""

    @property
    def time_s(self) -> float:
        """Plant time now (the state's time_s, without building the state where a plant can)."""
        return self.state().time_s

    def step(self, dt_s: float) -> None:
        """advance(dt_s) without building the state (a loop that reads it only now and then); plants that can
        skip the snapshot do."""
        self.advance(dt_s)

    @abc.abstractmethod
    def state(self) -> PlantState:
        """The current state."""

    def force_safe(self, limp: bool = False) -> None:
        """Watchdog or ESTOP: every servo to the safe state now (limp=True: limp, whatever the configured safe state),
        until a new valid pulse takes effect."""
        raise NotImplementedError(f"{type(self).__name__} does not implement force_safe")

    def close(self) -> None:
        """Release resources (nothing by default)."""
