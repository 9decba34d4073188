"""The plants by name (`--plant` lists these): the MuJoCo RedBot and an FMU of it.

Adding a plant is one module with a `plant.base.Plant` subclass whose `from_config(config)` builds it,
plus one `PLANTS.register` line here.
"""
from __future__ import annotations

from common.registry import Registry

PLANTS = Registry("plant", "plant.kind")
PLANTS.register("mujoco", "plant.mujoco_plant:MujocoPlant", help="the RedBot in MuJoCo (plant/models/redbot.xml)")
PLANTS.register("fmu", "plant.fmu_plant:FmuPlant", arg="PATH", arg_key="plant.fmu_path",
                preflight="plant.fmu_plant:preflight", help="an FMU of the plant (redbot-hil fmu build), run by fmpy")
