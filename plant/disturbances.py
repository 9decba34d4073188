"""Disturbances of the plant's world: horizontal pushes on the torso, a ground slope, the ground's friction.

    Push(time_s, impulse_ns)            an impulse along +x (forward; negative: backward) on the torso
    Disturbances.from_config(config)    plant.pushes, plant.slope_deg, plant.friction
    parse_push(text) -> (time_s, impulse_ns)    one `--push IMPULSE_NS@TIME_S` spec

A push is applied as a constant force over PUSH_DURATION_S (impulse / duration), which the physics step
resolves; the slope tilts gravity (uphill along +x for a positive slope), so distances stay along the
ground and the height stays above it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from common.errors import UsageError

PUSH_DURATION_S = 0.01
SLOPE_MAX_DEG = 10.0        # beyond this the rounded feet slip at the model's friction (and config refuses it)


@dataclass(frozen=True)
class Push:
    time_s: float
    impulse_ns: float


@dataclass(frozen=True)
class Disturbances:
    pushes: tuple[Push, ...] = ()
    slope_deg: float = 0.0
    friction: float = 1.0
    assist_nm_per_rad: float = 0.0       # the walk evolution's soft boom on the torso pitch (0: none)
    assist_damping: float = 0.0
    assist_pitch_deg: float = 15.0

    @classmethod
    def from_config(cls, config) -> "Disturbances":
        p = config.plant
        return cls(tuple(Push(float(t), float(j)) for t, j in sorted(p.pushes)), float(p.slope_deg), float(p.friction),
                   float(p.pitch_assist_nm_per_rad), float(p.pitch_assist_damping), float(p.assist_pitch_deg))

    def gravity(self, g: float = 9.81) -> tuple[float, float, float]:
        a = math.radians(self.slope_deg)
        return (-g * math.sin(a), 0.0, -g * math.cos(a))

    def force_n(self, t_s: float) -> float:
        """The horizontal force on the torso during the physics step that starts at t_s."""
        f = 0.0
        for p in self.pushes:
            if p.time_s - 1e-9 <= t_s < p.time_s + PUSH_DURATION_S - 1e-9:
                f += p.impulse_ns / PUSH_DURATION_S
        return f


def parse_push(text: str) -> tuple[float, float]:
    """`IMPULSE_NS@TIME_S` (e.g. 0.5@5: 0.5 N s forward at 5 s; -0.3@8 backward) as (time_s, impulse_ns)."""
    impulse, at, time_s = text.partition("@")
    try:
        j, t = float(impulse), float(time_s)
    except ValueError:
        raise UsageError(f"--push {text!r}: must be IMPULSE_NS@TIME_S, e.g. 0.5@5 (0.5 N s forward at 5 s)") from None
    if not at or not (math.isfinite(j) and math.isfinite(t)) or t < 0 or j == 0 or abs(j) > 100:
        raise UsageError(f"--push {text!r}: IMPULSE_NS@TIME_S with 0 < |impulse| <= 100 N s and time >= 0 s")
    return (t, j)
