"""Sensory feedback on a CPG's joint angles, shared by both CPG kinds: the CPG keeps the rhythm and the
nominal angles, the reflexes keep the free robot upright and place its feet (the reflex/response split of
Kimura's quadrupeds, the balance loop of SIMBICON), and a start-up ramp takes the robot from standing into
the gait.

    Reflexes(gains)                    .apply(angles_deg, joint_names, sensors) -> angles_deg
    GAINS                              name -> (default, low, high, meaning): the genes the walk stage may evolve
    Startup(ramp_s, stand_deg)         blends from the standing pose into the CPG's angles over ramp_s
    FeedbackSource(source, reflexes, startup, tick_s)   an AngleSource: the inner one, then both
    feedback_from_dict(d) / feedback_to_dict(...)       the `feedback` section of a parameter file

With `s` the stance leg (the one in contact; with both or none, the one further behind) and `w` the swing leg,
phi the torso pitch (+ forward) and d how far the hip is ahead of the stance foot (leg kinematics, m):
    stance hip += pitch_kp (pitch_ref - phi) - pitch_kd dphi/dt        the stance hip servos the torso
    swing hip  += swing_world (phi - pitch_ref) + place_kd d + place_kv v   the swing foot is placed in the world
All gains zero (the defaults) leave the CPG's angles as they are (open loop). No sensors (no fresh feedback):
open loop too. Angles in degrees, of the joints (the RedBot's servo map is unit gain, no offset, so the
measured servo angles in the sensors are the joint angles).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.robot import SHANK_M, THIGH_M

GAINS: dict[str, tuple[float, float, float, str]] = {
    "pitch_ref_deg": (15.0, -10.0, 40.0, "torso pitch the stance hip holds (deg, + forward)"),
    "pitch_kp": (0.0, 0.0, 1.5, "stance hip deg per deg of pitch error"),
    "pitch_kd": (0.0, 0.0, 0.1, "stance hip deg per deg/s of pitch rate"),
    "swing_world": (0.0, 0.0, 1.0, "share of the torso's pitch error the swing hip takes out (1: world frame)"),
    "place_kd": (0.0, -150.0, 150.0, "swing hip deg per m the hip is ahead of the stance foot"),
    "place_kv": (0.0, -100.0, 100.0, "swing hip deg per m/s of forward speed"),
}
_DEG = 180.0 / math.pi
_LEGS = (("left", "left_hip", "left_knee"), ("right", "right_hip", "right_knee"))


@dataclass
class Reflexes:
    gains: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = set(self.gains) - set(GAINS)
        if unknown:
            raise ValueError(f"reflex gains {sorted(unknown)}: allowed: {', '.join(GAINS)}")
        for name, (default, low, high, _) in GAINS.items():
            v = float(self.gains.get(name, default))
            if not (math.isfinite(v) and low <= v <= high):
                raise ValueError(f"reflex gain {name} = {v!r}: must be in [{low}, {high}]")
            setattr(self, name, v)
        self._active = any(getattr(self, n) for n in ("pitch_kp", "pitch_kd", "swing_world", "place_kd", "place_kv"))
        self._names = self._servo_names = None     # the joint and servo lists last seen, and their indices
        self._idx: dict[str, int] = {}
        self._at: list = []

    @property
    def active(self) -> bool:
        """Any gain that adds to the angles (the gains are fixed at construction)."""
        return self._active

    def apply(self, angles_deg, joint_names, sensors):
        """The CPG's joint angles (deg, joint_names order) with the reflexes added (a new array)."""
        out = angles_deg.copy()
        if sensors is None or not self.active:
            return out
        names = tuple(joint_names)
        if names != self._names:           # the joints' indices, once per joint list
            self._names, self._idx = names, {n: i for i, n in enumerate(names)}
        idx = self._idx
        phi = sensors.torso_pitch_rad * _DEG
        if sensors.servo_names is not self._servo_names:      # each leg's joints among the (tuple of) servos
            at = {n: i for i, n in enumerate(sensors.servo_names)}
            self._servo_names, self._at = sensors.servo_names, [(at.get(h), at.get(k)) for _, h, k in _LEGS]
        angles = sensors.joint_angles_rad
        legs = []
        for (side, hip, _), (h, k) in zip(_LEGS, self._at):
            if hip not in idx or h is None:
                return out
            thigh = angles[h] - sensors.torso_pitch_rad                 # thigh from the vertical (+ forward)
            shank = thigh - (0.0 if k is None else angles[k])
            legs.append((side, thigh, -(THIGH_M * math.sin(thigh) + SHANK_M * math.sin(shank))))
        if sensors.contact_left != sensors.contact_right:
            stance = 0 if sensors.contact_left else 1
        else:
            stance = 1 if legs[1][1] < legs[0][1] else 0             # the leg further behind carries the weight
        d = legs[stance][2]                                           # hip ahead of the stance foot (m)
        v = sensors.speed_m_s
        out[idx[_LEGS[stance][1]]] += self.pitch_kp * (self.pitch_ref_deg - phi) \
            - self.pitch_kd * sensors.torso_pitch_rate_rad_s * _DEG
        out[idx[_LEGS[1 - stance][1]]] += self.swing_world * (phi - self.pitch_ref_deg) + self.place_kd * d \
            + self.place_kv * v
        return out

    def to_dict(self) -> dict:
        return {n: getattr(self, n) for n in GAINS}


@dataclass(frozen=True)
class Startup:
    """From standing into the gait: the CPG first runs preroll_s unseen (past its start-up transient), then
    its angles are blended in from the standing pose (stand_*_deg per joint kind) over ramp_s."""

    ramp_s: float = 0.0
    stand_hip_deg: float = 0.0
    stand_knee_deg: float = 0.0
    preroll_s: float = 0.0

    def __post_init__(self) -> None:
        for name, low, high in (("ramp_s", 0.0, 10.0), ("stand_hip_deg", -40.0, 40.0), ("stand_knee_deg", 0.0, 60.0),
                                ("preroll_s", 0.0, 10.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and low <= v <= high):
                raise ValueError(f"startup {name} = {v!r}: must be in [{low}, {high}]")

    def to_dict(self) -> dict:
        return {"ramp_s": self.ramp_s, "stand_hip_deg": self.stand_hip_deg, "stand_knee_deg": self.stand_knee_deg,
                "preroll_s": self.preroll_s}


class FeedbackSource:
    """An AngleSource: the inner source's angles, the reflexes on them, then the start-up ramp."""

    def __init__(self, source, reflexes: Reflexes, startup: Startup, tick_s: float):
        import numpy as np

        self.inner = source
        self.joint_names = list(source.joint_names)
        self.reflexes, self.startup, self.tick_s = reflexes, startup, tick_s
        kind = [n.split("_")[-1] for n in self.joint_names]
        self._stand = [startup.stand_hip_deg if k == "hip" else startup.stand_knee_deg if k == "knee" else 0.0
                       for k in kind]
        self.ticks = 0
        self._sensors = self._delta = None   # the sensors the reflexes last read, and what they added
        self._zero = np.zeros(len(self.joint_names))      # the reflexes' base (apply returns a new array)
        preroll = int(round(startup.preroll_s / tick_s))
        many = getattr(source, "step_many", None)
        if many is not None and preroll > 1:      # n step(None) calls, in one call (a walk candidate's set-up)
            many(preroll, None)
        else:
            for _ in range(preroll):
                source.step(None)

    def step(self, sensors=None):
        import numpy as np

        return self._finish(np.degrees(self.inner.step(sensors)), sensors, 1)

    def step_many(self, n: int, sensors=None):
        """n ticks with the same sensors: the angles of the last, as n step(sensors) calls give them (in one
        call of the inner source when it has step_many)."""
        import numpy as np

        inner_many = getattr(self.inner, "step_many", None)
        if inner_many is None:
            for _ in range(n):
                out = self.step(sensors)
            return out
        return self._finish(np.degrees(inner_many(n, sensors)), sensors, n)

    def _finish(self, deg, sensors, n: int):
        """The inner source's angles (deg) after n more ticks: the reflexes on them, then the start-up ramp."""
        import numpy as np

        if sensors is not None and self.reflexes.active:
            if sensors is not self._sensors:      # the reflexes read the sensors only: once per new feedback
                self._delta, self._sensors = self.reflexes.apply(self._zero, self.joint_names, sensors), sensors
            deg += self._delta
        self.ticks += n
        ramp = self.startup.ramp_s
        if ramp > 0 and self.ticks * self.tick_s < ramp:
            r = self.ticks * self.tick_s / ramp
            deg = np.asarray(self._stand) + r * (deg - np.asarray(self._stand))
        return np.radians(deg)

    def __getattr__(self, name):      # the inner source's own API (report, current, offer, swaps, ...)
        return getattr(self.inner, name)


def feedback_from_dict(d: dict | None, where: str = "feedback") -> tuple[Reflexes, Startup]:
    """The reflexes and start-up of a parameter file's `feedback` section (ValueError naming the field)."""
    d = d or {}
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be an object")
    unknown = set(d) - {"reflexes", "startup", "inputs"}
    if unknown:
        raise ValueError(f"{where}: unknown fields {sorted(unknown)}; allowed: reflexes, startup, inputs")
    try:
        reflexes = Reflexes(dict(d.get("reflexes") or {}))
        startup = Startup(**dict(d.get("startup") or {}))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from None
    return reflexes, startup
