"""The CPG sources by name (`--cpg` lists these), and what a source hands the tick loop.

    CPGS                         name -> factory `build(config) -> Cpg`, its preflight, what it implies
    Cpg                          the angle source, its joint -> servo map, the servos it drives, and the
                                 network parameters when the network can be re-evolved live (GAIT_SET)
    AngleSource                  what the tick loop steps: `joint_names`, `step(sensors) -> joint angles (rad)`
    Sensors                      the feedback a source gets each tick (None: open loop)

Adding a CPG is one module with a `build(config) -> Cpg` function, plus one `CPGS.register` line here.
The model packages (controller.spiking, controller.matsuoka) implement their factories without the
runtime; controller.runtime builds the one the config names.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Protocol

from common.registry import Registry

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class ServoMap:
    """Which servo a joint drives: servo angle = gain * joint angle + offset_deg."""

    servo: str
    gain: float = 1.0
    offset_deg: float = 0.0


@dataclass(slots=True)
class Sensors:
    """What the plant last reported, as a CPG source sees it on a tick (controller.runtime.sensing). One object
    per feedback, its age updated each tick: read it on the tick, do not keep it."""

    servo_names: tuple[str, ...]
    joint_angles_rad: tuple[float, ...]   # measured, in servo_names order
    contact_left: bool
    contact_right: bool
    torso_pitch_rad: float                # + = leaning forward
    torso_pitch_rate_rad_s: float         # from the last two body states
    torso_height_m: float
    x_m: float                            # forward position of the hip axis from the start
    speed_m_s: float                      # forward speed, from the last two body states
    age_s: float                          # loop time since it arrived (ticks x tick period)
    seq: int                              # the command it answers

    def joint(self, name: str) -> float:
        return self.joint_angles_rad[self.servo_names.index(name)]


class AngleSource(Protocol):
    joint_names: list[str]

    def step(self, sensors: Sensors | None = None) -> np.ndarray:
        """Advance one controller tick, given the latest feedback (None: open loop, no fresh feedback);
        the joint angles (rad, joint_names order) at its end."""
        ...


@dataclass
class Cpg:
    source: AngleSource
    servo_map: dict[str, ServoMap]        # joint -> the servo it drives
    servos: tuple                         # the common.robot.ServoCalibration of every servo commanded
    params: Any = None                    # controller.spiking.params.NetworkParams: live re-configuration possible
    period_s: float | None = None         # walking period of the network (phase matching of a live swap)
    reflexes: Any = None                  # controller.feedback.Reflexes on the source's angles (None: none)
    startup: Any = None                   # controller.feedback.Startup ramp from standing (None: none)
    report: Callable[[], dict] = field(default=lambda: {})


CPGS = Registry("cpg", "controller.cpg")
CPGS.register("ifa", "controller.spiking.source:build", preflight="controller.spiking.source:preflight",
              help="seed A: the spiking IFA network of a parameter file (--params), four servos")
CPGS.register("matsuoka", "controller.matsuoka.source:build", preflight="controller.matsuoka.source:preflight",
              implies={"plant.ankles_driven": True},
              help="seed B: six-Matsuoka ring + CA-CMACs trained at start-up, six servos (ankles driven)")
