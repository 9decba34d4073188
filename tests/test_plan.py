"""walk.plan: the planned gait's kinematics agree with the MuJoCo model, and the bundled profile is the plan's."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from walk import plan as P

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "controller" / "data" / "planned_gait_2hz.json"


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(ROOT / "plant" / "models" / "redbot.xml"))


def test_the_plans_masses_and_segments_are_the_models(model):
    mass = {model.body(i).name: float(model.body_mass[i]) for i in range(model.nbody)}
    assert mass["torso"] == pytest.approx(P.M_TORSO)
    for side in ("left", "right"):
        assert mass[f"{side}_thigh"] == pytest.approx(P.M_THIGH)
        assert mass[f"{side}_shank"] == pytest.approx(P.M_SHANK)
        assert mass[f"{side}_foot"] == pytest.approx(P.M_FOOT)
    foot = model.geom("left_foot")
    assert float(foot.size[0]) == pytest.approx(P.FOOT_R)
    knee = model.body("left_shank").pos
    ankle = model.body("left_foot").pos
    assert -float(knee[2]) == pytest.approx(P.L1) and -float(ankle[2]) == pytest.approx(P.L2)


def test_a_flat_stance_foot_stays_on_the_ground_through_single_support():
    p = P.load_plan(PLAN)
    u = np.linspace(p.hf, p.tt, 50)
    q = P.step_pose(p, u)
    low = P.foot_lowest_z(q["hx"], q["hz"], q["th_st"], q["k_st"])
    assert np.all(q["mode_st"] == P.FLAT)
    assert np.abs(low).max() < 1e-6          # the sole on the floor, neither in it nor above it


def test_the_legs_are_half_a_cycle_apart_and_within_their_ranges():
    p = P.load_plan(PLAN)
    ph = np.arange(200) / 200
    q = P.clip_joints(P.joint_angles(p, ph))
    assert np.allclose(np.roll(q[0], 100), q[1], atol=1e-9) and np.allclose(np.roll(q[2], 100), q[3], atol=1e-9)
    assert q[2].min() >= P.KNEE_RANGE[0] - 1e-12 and q[2].max() <= P.KNEE_RANGE[1] + 1e-12


@pytest.mark.parametrize("name", ["planned_gait_2hz", "planned_gait_1p5hz"])
def test_the_bundled_profile_csv_is_the_plans_cycle(name):
    text = (ROOT / "controller" / "data" / f"{name}.csv").read_text()
    assert text == P.profile_csv(P.load_plan(ROOT / "controller" / "data" / f"{name}.json"))
