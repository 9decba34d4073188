"""The CPG sources by name (`--cpg` lists these), and what a source hands the tick loop.

    CPGS                         name -> factory `build(config) -> Cpg`, its preflight, what it implies
    Cpg                          the angle source, its joint -> servo map, the servos it drives, and the
                                 network parameters when the network can be re-evolved live (GAIT_SET)
    AngleSource                  what the tick loop steps: `joint_names`, `step() -> joint angles (rad)`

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


class AngleSource(Protocol):
    joint_names: list[str]

    def step(self) -> np.ndarray:
        """Advance one controller tick; the joint angles (rad, joint_names order) at its end."""
        ...


@dataclass
class Cpg:
    source: AngleSource
    servo_map: dict[str, ServoMap]        # joint -> the servo it drives
    servos: tuple                         # the common.robot.ServoCalibration of every servo commanded
    params: Any = None                    # controller.spiking.params.NetworkParams: live re-configuration possible
    period_s: float | None = None         # walking period of the network (phase matching of a live swap)
    report: Callable[[], dict] = field(default=lambda: {})


CPGS = Registry("cpg", "controller.cpg")
CPGS.register("ifa", "controller.spiking.source:build", preflight="controller.spiking.source:preflight",
              help="seed A: the spiking IFA network of a parameter file (--params), four servos")
CPGS.register("matsuoka", "controller.matsuoka.source:build", preflight="controller.matsuoka.source:preflight",
              implies={"plant.ankles_driven": True},
              help="seed B: six-Matsuoka ring + CA-CMACs trained at start-up, six servos (ankles driven)")
