"""Disturbances of the plant's world (plant/disturbances.py): pushes on the torso, the ground's slope and
friction, as the config gives them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from common.config import ConfigError, load_config
from common.errors import UsageError
from common.robot import Calibrations
from plant.disturbances import PUSH_DURATION_S, Disturbances, Push, parse_push
from plant.mujoco_plant import MujocoPlant

STAND = np.array([15.0, 15.0, 0.0, 0.0])


def _stand(overrides, seconds=2.0):
    cfg = load_config(overrides={"plant.root": "planar", **overrides})
    plant, cal = MujocoPlant.from_config(cfg), Calibrations(cfg.servos)
    states = []
    for _ in range(int(round(seconds / 0.02))):
        plant.apply_pulses(cal.pulse_us(STAND, round_us=True))
        states.append(plant.advance(0.02))
    return plant, states


def _com_speed(plant) -> float:
    import mujoco

    mujoco.mj_subtreeVel(plant.model, plant.data)
    return float(plant.data.subtree_linvel[plant._torso, 0])


def test_a_push_gives_the_robot_its_impulse_as_momentum_at_its_time():
    pushed, states = _stand({"plant.pushes": [[1.0, 0.2]]}, seconds=1.02)
    calm, calm_states = _stand({}, seconds=1.02)
    assert [s.x_m for s in states[:50]] == [s.x_m for s in calm_states[:50]]   # nothing differs before 1 s
    mass = float(pushed.model.body_subtreemass[pushed._torso])
    assert pushed.pushes_applied == [(1.0, 0.2)] and calm.pushes_applied == []
    assert _com_speed(pushed) - _com_speed(calm) == pytest.approx(0.2 / mass, rel=0.25)
    assert Disturbances((Push(1.0, 0.2),)).force_n(1.0) == pytest.approx(0.2 / PUSH_DURATION_S)


def test_a_slope_tilts_gravity_uphill_along_x_and_friction_is_the_floor_s():
    plant, _ = _stand({"plant.slope_deg": 3.0, "plant.friction": 0.4}, seconds=0.02)
    g = plant.model.opt.gravity
    assert g[0] == pytest.approx(-9.81 * math.sin(math.radians(3.0))) and g[2] < 0
    assert plant.model.geom_friction[plant._floor, 0] == pytest.approx(0.4)


@pytest.mark.parametrize("text", ["abc", "0.5", "0@3", "0.5@-1", "500@2", "nan@2"])
def test_a_push_spec_that_does_not_parse_names_the_flag_and_the_form(text):
    with pytest.raises(UsageError, match="--push"):
        parse_push(text)


@pytest.mark.parametrize("key, value", [("plant.slope_deg", 12.0), ("plant.friction", 0.0), ("plant.pushes", [[-1, 0.2]])])
def test_a_world_the_model_cannot_take_is_a_config_error_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=key.split(".")[1]):
        load_config(overrides={key: value})
