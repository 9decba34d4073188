"""Load the RedBot MJCF (plant/models/redbot.xml) in one of its variants.

One file holds all the model data; a variant only deletes elements from it (MjSpec editing), so the
C FMU can build the same variants with mjs_findElement + mjs_delete. The recipes are the tables below; servo
(= joint = actuator) names and their order come from common.robot.

C twin: fmu/plant/plant_core.c builds the same variants from the tables written into variants.h.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mujoco

from common.robot import ANKLE_SERVOS, servos_for

MODEL_PATH = Path(__file__).with_name("models") / "redbot.xml"

Root = Literal["boom", "planar"]
ROOTS: tuple[str, ...] = ("boom", "planar")

# Elements deleted per variant: (kind, name). Actuators before the joints they drive.
DELETE_FOR_ROOT: dict[str, tuple[tuple[str, str], ...]] = {
    "boom": (("joint", "root_pitch"),),  # torso pitch held by the boom (at boom_pitch_rad, see build_spec)
    "planar": (),
}
DELETE_FOR_LOCKED_ANKLES: tuple[tuple[str, str], ...] = (
    tuple(("actuator", n) for n in ANKLE_SERVOS) + tuple(("joint", n) for n in ANKLE_SERVOS))


@dataclass(frozen=True)
class Variant:
    """Which model to build: root option, ankles driven (seven-link) or locked (five-link), physics step."""

    root: Root = "boom"
    ankles_driven: bool = False
    physics_dt_s: float = 0.001

    def __post_init__(self) -> None:
        if self.root not in ROOTS:
            raise ValueError(f"root = {self.root!r}: allowed {list(ROOTS)}")
        if not (0.0 < self.physics_dt_s <= 0.01):
            raise ValueError(f"physics_dt_s = {self.physics_dt_s!r}: must be in (0, 0.01]")

    @property
    def servo_joints(self) -> tuple[str, ...]:
        return servos_for(self.ankles_driven)


def build_spec(variant: Variant = Variant(), path: Path = MODEL_PATH) -> mujoco.MjSpec:
    """Parse the MJCF and delete what the variant does not have."""
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except (OSError, ValueError) as e:
        raise ValueError(f"cannot load MJCF {str(path)!r}: {e}") from None
    deletions = list(DELETE_FOR_ROOT[variant.root])
    if not variant.ankles_driven:
        deletions += DELETE_FOR_LOCKED_ANKLES
    for kind, name in deletions:
        element = spec.actuator(name) if kind == "actuator" else spec.joint(name)
        if element is None:
            raise ValueError(f"MJCF {str(path)!r} has no {kind} named {name!r} (needed by variant {variant})")
        spec.delete(element)
    if variant.root == "boom":
        pitch = boom_pitch_rad(spec)
        spec.body("torso").quat = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
    spec.option.timestep = variant.physics_dt_s
    return spec


def boom_pitch_rad(spec: mujoco.MjSpec) -> float:
    """The torso pitch the boom holds, from the MJCF's custom numeric `boom_pitch_rad`."""
    numeric = spec.numeric("boom_pitch_rad")
    if numeric is None or len(numeric.data) != 1 or not math.isfinite(numeric.data[0]):
        raise ValueError("MJCF needs <custom><numeric name='boom_pitch_rad' data='<one finite number>'/></custom>")
    return float(numeric.data[0])


def load_model(variant: Variant = Variant(), path: Path = MODEL_PATH) -> mujoco.MjModel:
    """Compile the variant into an MjModel."""
    return build_spec(variant, path).compile()
