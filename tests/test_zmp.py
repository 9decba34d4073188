"""Seed B ZMP (B5): hand-checkable cases, the inertia flag, the support region and the planned gait's margin."""
import numpy as np
import pytest

from controller.matsuoka.gaitplan import GaitParams, cycle_times, plan_gait
from controller.matsuoka.zmp import (
    G_MPS2,
    GUARD_FRAC_TC,
    grid_search,
    link_coms,
    link_masses_inertias,
    support_region,
    zmp_report,
    zmp_x,
)

P = GaitParams()
N = 301


def _t(n=N, period=2.0):
    return np.arange(n) * period / n


def test_static_point_mass_zmp_is_its_x():
    pos = np.zeros((1, 2, N))
    pos[0, 0], pos[0, 1] = 0.3, 0.8
    z = zmp_x(pos, np.zeros((1, N)), np.array([5.0]), np.array([0.1]), 2.0 / N, include_inertia=True)
    assert np.allclose(z, 0.3, atol=1e-12)


def test_constant_velocity_mass_uses_the_stride_offset():
    t = _t()
    pos = np.zeros((1, 2, N))
    pos[0, 0], pos[0, 1] = 0.4 * t, 0.8          # 0.8 m per 2 s cycle
    z = zmp_x(pos, np.zeros((1, N)), np.array([5.0]), np.array([0.0]), 2.0 / N, stride_m=0.8)
    assert np.allclose(z, pos[0, 0], atol=1e-9)
    z_wrong = zmp_x(pos, np.zeros((1, N)), np.array([5.0]), np.array([0.0]), 2.0 / N, stride_m=0.0)
    assert abs(z_wrong[0] - pos[0, 0, 0]) > 0.1    # the wrap matters


def test_cart_table_zmp_two_masses():
    # x'' = -A w^2 sin: ZMP = sum m (g x - x'' h) / (g sum m); compare with the analytic value
    t = _t()
    w = 2 * np.pi / 2.0
    pos = np.zeros((2, 2, N))
    pos[0, 0], pos[0, 1] = 0.05 * np.sin(w * t), 0.9
    pos[1, 0], pos[1, 1] = 0.1, 0.3
    m = np.array([10.0, 2.0])
    z = zmp_x(pos, np.zeros((2, N)), m, np.zeros(2), 2.0 / N)
    xdd = -0.05 * w**2 * np.sin(w * t)
    expect = (m[0] * (G_MPS2 * pos[0, 0] - xdd * 0.9) + m[1] * G_MPS2 * 0.1) / (G_MPS2 * m.sum())
    assert np.max(np.abs(z - expect)) < 1e-5


def test_inertia_flag_changes_zmp_when_a_link_rotates():
    t = _t()
    w = 2 * np.pi / 2.0
    pos = np.zeros((1, 2, N))
    pos[0, 0], pos[0, 1] = 0.2, 0.5
    pitch = (0.3 * np.sin(w * t))[None]
    m, inertia = np.array([4.0]), np.array([0.5])
    off = zmp_x(pos, pitch, m, inertia, 2.0 / N, include_inertia=False)
    on = zmp_x(pos, pitch, m, inertia, 2.0 / N, include_inertia=True)
    assert np.allclose(off, 0.2, atol=1e-12)
    expect = 0.2 - inertia[0] * (-0.3 * w**2 * np.sin(w * t)) / (m[0] * G_MPS2)
    assert np.max(np.abs(on - expect)) < 1e-5
    assert np.max(np.abs(on - off)) > 0.01


def test_link_model_totals():
    g = plan_gait(P, cycle_times(P, N))
    pos, pitch = link_coms(g)
    m, inertia = link_masses_inertias(P)
    assert pos.shape == (7, 2, N) and pitch.shape == (7, N)
    assert m.sum() == pytest.approx(57.0)
    assert np.all(inertia > 0)
    assert np.allclose(pos[0, 1], g.hip_xz[1] + 0.5 * P.ltr_m)     # trunk upright above the hip


def test_support_region_single_and_double_support():
    g = plan_gait(P, cycle_times(P, N))
    lo, hi, judged, double = support_region(g, "raw")
    ss = ~double
    assert np.allclose(hi[ss] - lo[ss], P.lab_m + P.laf_m, atol=1e-9)   # stance foot flat: heel..toe
    assert np.all(judged)
    assert np.all(hi[double] > lo[double])                               # rear toe behind front heel
    lo2, hi2, _, _ = support_region(g, "ds_hull_toe")
    extra = hi2[double] - hi[double]                                     # front foot counted whole
    assert np.all((extra > (P.lab_m + P.laf_m) * np.cos(0.26)) & (extra <= P.lab_m + P.laf_m + 1e-12))
    assert np.array_equal(lo2, lo)
    _, _, judged_g, _ = support_region(g, "guarded")
    # two switches per step, each +-3 % of Tc: 12 % of the samples are not judged
    assert np.sum(~judged_g) == pytest.approx(4 * 2 * GUARD_FRAC_TC * P.tc_s / P.cycle_s * N, abs=3)
    with pytest.raises(ValueError, match="support convention"):
        support_region(g, "anywhere")


@pytest.fixture(scope="module")
def best():
    return grid_search(P, n=25)


def test_planned_zmp_inside_support_under_stated_convention(best):
    g = plan_gait(best.best, cycle_times(P, N))
    rep = zmp_report(g, "guarded")
    alt = zmp_report(g, "ds_hull_toe")
    print(f"\nxed = {best.best.xed_m:.4f} m, xsd = {best.best.xsd_m:.4f} m; guarded margin {rep.margin_m * 100:.2f} cm, "
          f"raw worst {rep.raw_worst_m * 100:.2f} cm at t = {rep.raw_worst_t_s:.3f} s, "
          f"ds_hull_toe margin {alt.margin_m * 100:.2f} cm; infeasible grid points {best.n_infeasible}")
    assert rep.margin_m >= 0.0
    assert rep.margin_m == pytest.approx(best.best_margin_m)
    assert best.best_margin_m >= best.coarse_best_margin_m
    assert np.nanmax(best.margin_m[np.isfinite(best.margin_m)]) == pytest.approx(best.coarse_best_margin_m)
    # every raw violation sits at a contact switch, within the guard
    lo, hi, _, _ = support_region(g, "raw")
    raw = np.minimum(rep.zmp_x_m - lo, hi - rep.zmp_x_m)
    tau = np.mod(g.t_s, P.tc_s)
    d = np.minimum.reduce([tau, np.abs(tau - P.td_s), P.tc_s - tau])
    assert np.all(d[raw < 0] <= GUARD_FRAC_TC * P.tc_s)


def test_grid_optimum_beats_a_poor_hip_placement(best):
    t = cycle_times(P, N)
    poor = zmp_report(plan_gait(P.with_hip(0.16, 0.10), t)).margin_m
    assert poor < 0 < best.best_margin_m
