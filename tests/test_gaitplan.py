"""Seed B gait plan (B4): C2 splines, feet leave/land at qb/qf on toe/heel, ground clearance, IK <-> FK, infeasible plans."""
from dataclasses import replace

import numpy as np
import pytest

from controller.matsuoka.gaitplan import (
    GaitParams,
    InfeasiblePlan,
    cycle_times,
    foot_plan,
    foot_points,
    foot_state,
    forward_legs,
    hip_plan,
    plan_gait,
)

P = GaitParams()


def _knot_jumps(spline, nu):
    """|left limit - right limit| of the nu-th derivative at each interior knot, from the piece polynomials."""
    x, c = spline.x, spline.c
    out = []
    for i in range(1, x.size - 1):
        left = np.polyval(np.polyder(c[:, i - 1], nu) if nu else c[:, i - 1], x[i] - x[i - 1])
        right = np.polyval(np.polyder(c[:, i], nu) if nu else c[:, i], 0.0)
        out.append(abs(left - right))
    return np.array(out)


def test_swing_splines_are_c2_at_interior_knots():
    fp = foot_plan(P)
    for spline, knots in ((fp.x, fp.xz_knots_s), (fp.z, fp.xz_knots_s), (fp.pitch, fp.pitch_knots_s)):
        assert np.array_equal(spline.x, knots)
        for nu in (0, 1, 2):
            scale = max(1.0, np.max(np.abs(spline(np.linspace(knots[0], knots[-1], 200), nu))))
            assert np.all(_knot_jumps(spline, nu) < 1e-12 * scale)
        assert np.max(_knot_jumps(spline, 3)) > 1e-6   # the check sees a jump where there is one (third derivative)
        # clamped: zero velocity where the foot joins its flat stance (so the whole foot path is C1)
        assert abs(float(spline(knots[0], 1))) < 1e-12 and abs(float(spline(knots[-1], 1))) < 1e-12


def test_hip_splines_periodic_c2_including_the_wrap():
    hp = hip_plan(P)
    for spline in (hp.dx, hp.z):
        for nu in (0, 1, 2):
            assert np.all(_knot_jumps(spline, nu) < 1e-12 * max(1.0, np.max(np.abs(spline(spline.x, nu)))))
    for nu in (0, 1, 2):
        for t in (0.0, P.td_s, 0.5 * (P.tc_s + P.td_s), P.tc_s):
            a = np.array(hp(t - 1e-7, nu)), np.array(hp(t + 1e-7, nu))
            assert np.max(np.abs(a[0] - a[1])) < (1e-5 if nu < 2 else 1e-3)
    # one step advances the hip by exactly Ds; hip hits its knots
    x0, _ = hp(0.0)
    x1, _ = hp(P.tc_s)
    assert x1 - x0 == pytest.approx(P.ds_m, abs=1e-12)
    assert float(hp(P.td_s)[0]) == pytest.approx(P.ds_m - P.xsd_m, abs=1e-12)
    assert float(hp(0.5 * P.td_s)[1]) == pytest.approx(P.hhmin_m, abs=1e-12)
    assert float(hp(0.5 * (P.tc_s + P.td_s))[1]) == pytest.approx(P.hhmax_m, abs=1e-12)


@pytest.mark.parametrize("leg, shift", [("left", 0.0), ("right", 1.0)])
def test_feet_leave_and_land_at_qb_qf_on_toe_and_heel(leg, shift):
    fp = foot_plan(P)
    t_off = np.array([shift * P.tc_s + P.td_s])
    t_on = np.array([shift * P.tc_s + P.tc_s])
    xa, za, qa = foot_state(P, fp, t_off, leg)
    assert qa[0] == pytest.approx(P.qb_rad, abs=1e-12)
    _, heel_z, toe_x, toe_z = foot_points(P, xa, za, qa)
    start_x = 0.0 if leg == "left" else P.ds_m
    assert toe_z[0] == pytest.approx(0.0, abs=1e-12) and toe_x[0] == pytest.approx(start_x + P.laf_m, abs=1e-12)
    assert heel_z[0] > 0.02
    xa, za, qa = foot_state(P, fp, t_on, leg)
    assert qa[0] == pytest.approx(-P.qf_rad, abs=1e-12)
    heel_x, heel_z, _, toe_z = foot_points(P, xa, za, qa)
    assert heel_z[0] == pytest.approx(0.0, abs=1e-12) and heel_x[0] == pytest.approx(start_x + 2 * P.ds_m - P.lab_m,
                                                                                      abs=1e-12)
    assert toe_z[0] > 0.02


def test_ankle_above_ground_and_foot_never_through_it():
    fp = foot_plan(P)
    t = np.linspace(0.0, 2 * P.cycle_s, 4001)
    for leg in ("left", "right"):
        xa, za, qa = foot_state(P, fp, t, leg)
        assert np.all(za >= 0.0)
        _, heel_z, _, toe_z = foot_points(P, xa, za, qa)
        lowest = np.minimum(heel_z, toe_z)
        print(f"{leg}: lowest heel/toe {lowest.min() * 1e3:.3f} mm")
        # Huang's splines pass through the rigid-rotation knots; between them the toe/heel dips at most 2 mm
        assert lowest.min() > -2e-3
        # the clamped x spline under/overshoots its end knots by < 0.2 mm (Huang's splines, not a bug)
        assert np.all(np.diff(xa) >= -2e-4)


def test_ik_then_forward_kinematics_round_trip():
    g = plan_gait(P, cycle_times(P, 301))
    ankles, pitches = forward_legs(P, g.hip_xz, g.angles_rad)
    assert np.max(np.abs(ankles - g.ankle_xz)) < 1e-12
    assert np.max(np.abs(pitches - g.foot_pitch_rad)) < 1e-12
    knee = np.degrees(g.angles_rad[[1, 4]])
    assert knee.min() > 0.0                    # knee in front, never hyper-extended


def test_infeasible_plan_names_leg_joint_and_time():
    p = replace(P, hhmin_m=0.90, hhmax_m=0.93)   # hip too high: the leg is too short to reach the step
    t = cycle_times(p, 301)
    with pytest.raises(InfeasiblePlan) as exc:
        plan_gait(p, t)
    msg = str(exc.value)
    # the first failing sample, computed independently (left leg is checked first)
    hx, hz = hip_plan(p)(t)
    fp = foot_plan(p)
    for leg in ("left", "right"):
        xa, za, _ = foot_state(p, fp, t, leg)
        bad = np.hypot(xa - hx, za - hz) > p.lth_m + p.lsh_m
        if bad.any():
            break
    assert f"{leg} knee" in msg and "too short" in msg
    assert f"t = {t[np.argmax(bad)]:.4f} s" in msg


def test_bad_parameter_names_the_field():
    with pytest.raises(ValueError, match="ds_m"):
        GaitParams(ds_m=-0.1)
    with pytest.raises(ValueError, match="hip_max_at"):
        GaitParams(hip_max_at="noon")
