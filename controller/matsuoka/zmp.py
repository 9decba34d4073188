"""Multi-link planar ZMP of the seven-link biped, its support region, and Huang's xed/xsd grid search.

x_zmp = [sum m (z'' + g) x - sum m x'' z - sum I Omega''] / sum m (z'' + g)   (SEED-NOTES 6.5)
Seed B lists only masses and CoMs, so the inertia term is behind a flag (default off). Accelerations are
second-order central differences on the sampled, periodic cycle (a cycle advances the body by 2 Ds).

Support-region conventions (SEED-NOTES 8 B5). Contact is from the plan's timing: double support (DS) in
[k Tc, k Tc + Td], the rear foot on its toe and the front foot on its heel; single support (SS) the
stance foot flat, [heel, toe].
* "guarded" (default): DS support is the contact hull [rear toe, front heel]; samples within +-3 % of Tc
  of a contact switch (k Tc, k Tc + Td) are not judged, since the ZMP must jump the rear-toe/front-heel
  gap there and a rigid-contact plan cannot do that continuously.
* "ds_hull_toe": DS support is [rear toe, front toe] (the front foot counted whole), every sample judged.
The raw worst violation (contact hull, every sample, no guard) is always reported too.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.matsuoka.choices import CONVENTIONS
from controller.matsuoka.gaitplan import Gait, GaitParams, InfeasiblePlan, cycle_times, foot_points, plan_gait

G_MPS2 = 9.81
GUARD_FRAC_TC = 0.03
LINKS = ("trunk", "left_thigh", "left_shank", "left_foot", "right_thigh", "right_shank", "right_foot")


def link_masses_inertias(p: GaitParams) -> tuple[np.ndarray, np.ndarray]:
    """Masses (kg) and pitch inertias about the CoM (kg m^2) in LINKS order; rods m l^2/12, foot a box."""
    foot_len = p.lab_m + p.laf_m
    m = np.array([p.m_trunk_kg, p.m_thigh_kg, p.m_shank_kg, p.m_foot_kg, p.m_thigh_kg, p.m_shank_kg, p.m_foot_kg])
    rod = lambda mass, length: mass * length**2 / 12.0  # noqa: E731
    foot = p.m_foot_kg * (foot_len**2 + p.lan_m**2) / 12.0
    inertia = np.array([rod(p.m_trunk_kg, p.ltr_m), rod(p.m_thigh_kg, p.lth_m), rod(p.m_shank_kg, p.lsh_m), foot,
                        rod(p.m_thigh_kg, p.lth_m), rod(p.m_shank_kg, p.lsh_m), foot])
    return m, inertia


def link_coms(gait: Gait) -> tuple[np.ndarray, np.ndarray]:
    """CoM positions (7, 2, n) and absolute pitches about +y (7, n) of the links (midpoints; trunk upright)."""
    p = gait.params
    hx, hz = gait.hip_xz
    pos = [np.stack([hx, hz + 0.5 * p.ltr_m])]
    pitch = [np.zeros_like(hx)]
    for j in range(2):
        qh, qk = gait.angles_rad[3 * j], gait.angles_rad[3 * j + 1]
        ax, az = gait.ankle_xz[j]
        kx, kz = hx + p.lth_m * np.sin(qh), hz - p.lth_m * np.cos(qh)
        th = gait.foot_pitch_rad[j]
        c, s = np.cos(th), np.sin(th)
        fx, fz = 0.5 * (p.laf_m - p.lab_m), -0.5 * p.lan_m        # foot CoM in the foot frame
        pos += [np.stack([0.5 * (hx + kx), 0.5 * (hz + kz)]), np.stack([0.5 * (kx + ax), 0.5 * (kz + az)]),
                np.stack([ax + fx * c + fz * s, az - fx * s + fz * c])]
        pitch += [-qh, -(qh - qk), th]
    return np.stack(pos), np.stack(pitch)


def periodic_second_difference(v: np.ndarray, dt_s: float, offset: float = 0.0) -> np.ndarray:
    """(v[i+1] - 2 v[i] + v[i-1]) / dt^2 along the last axis of a periodic cycle whose value advances by
    `offset` per cycle (v[n] = v[0] + offset)."""
    nxt = np.roll(v, -1, axis=-1)
    prv = np.roll(v, 1, axis=-1)
    nxt[..., -1] += offset
    prv[..., 0] -= offset
    return (nxt - 2.0 * v + prv) / dt_s**2


def zmp_x(pos: np.ndarray, pitch: np.ndarray, masses: np.ndarray, inertias: np.ndarray, dt_s: float,
          stride_m: float = 0.0, include_inertia: bool = False) -> np.ndarray:
    """ZMP x (n,) of links with CoMs pos (L, 2, n) and pitches (L, n) sampled over one periodic cycle."""
    x, z = pos[:, 0], pos[:, 1]
    xdd = periodic_second_difference(x, dt_s, stride_m)
    zdd = periodic_second_difference(z, dt_s)
    m = masses[:, None]
    num = np.sum(m * (zdd + G_MPS2) * x - m * xdd * z, axis=0)
    if include_inertia:
        num = num - np.sum(inertias[:, None] * periodic_second_difference(pitch, dt_s), axis=0)
    return num / np.sum(m * (zdd + G_MPS2), axis=0)


def gait_zmp_x(gait: Gait, include_inertia: bool = False) -> np.ndarray:
    """ZMP x of a gait sampled uniformly over one cycle 2 Tc (end excluded)."""
    p = gait.params
    pos, pitch = link_coms(gait)
    m, inertia = link_masses_inertias(p)
    return zmp_x(pos, pitch, m, inertia, float(gait.t_s[1] - gait.t_s[0]), 2 * p.ds_m, include_inertia)


def _phase_time(p: GaitParams, t: np.ndarray) -> np.ndarray:
    return np.mod(t, p.tc_s)


def support_region(gait: Gait, convention: str = "guarded") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi, judged, double) per sample: the support interval in x, whether the sample is judged under
    `convention` ("raw" = contact hull, all samples), and whether it is double support."""
    if convention not in CONVENTIONS + ("raw",):
        raise ValueError(f"support convention must be one of {CONVENTIONS + ('raw',)}, got {convention!r}")
    p = gait.params
    t = gait.t_s
    heel_x = np.empty((2, t.size))
    toe_x = np.empty((2, t.size))
    for j in range(2):
        hx, _, tx, _ = foot_points(p, gait.ankle_xz[j, 0], gait.ankle_xz[j, 1], gait.foot_pitch_rad[j])
        heel_x[j], toe_x[j] = hx, tx
    tau = _phase_time(p, t)
    double = tau <= p.td_s
    step = np.floor(t / p.tc_s).astype(int)
    # in step k (t in [k Tc, (k+1) Tc)) the foot that swings is left for even k; the other one stands
    swing_is_left = (step % 2) == 0
    rear = np.where(swing_is_left, 0, 1)        # in DS of step k the swinging foot is the rear one
    front = 1 - rear
    idx = np.arange(t.size)
    stance = front                              # in SS of step k the non-swinging foot stands
    lo_ss, hi_ss = heel_x[stance, idx], toe_x[stance, idx]
    lo_ds = toe_x[rear, idx]
    hi_ds = toe_x[front, idx] if convention == "ds_hull_toe" else heel_x[front, idx]
    lo = np.where(double, lo_ds, lo_ss)
    hi = np.where(double, hi_ds, hi_ss)
    judged = np.ones(t.size, dtype=bool)
    if convention == "guarded":
        guard = GUARD_FRAC_TC * p.tc_s
        d_switch = np.minimum.reduce([np.abs(tau), np.abs(tau - p.td_s), np.abs(tau - p.tc_s)])
        judged = d_switch > guard
    return lo, hi, judged, double


@dataclass(frozen=True)
class ZmpReport:
    """ZMP track and margins (m): positive = inside the support interval by that much."""

    zmp_x_m: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray
    judged: np.ndarray
    double: np.ndarray
    convention: str
    margin_m: float            # min over judged samples under `convention`
    raw_worst_m: float         # min over all samples, contact hull, no guard
    raw_worst_t_s: float

    def as_dict(self) -> dict:
        return {"convention": self.convention, "margin_m": self.margin_m, "raw_worst_m": self.raw_worst_m,
                "raw_worst_t_s": self.raw_worst_t_s, "inside": bool(self.margin_m >= 0.0)}


def _margins(z, lo, hi):
    return np.minimum(z - lo, hi - z)


def zmp_report(gait: Gait, convention: str = "guarded", include_inertia: bool = False) -> ZmpReport:
    """ZMP of the gait judged against its support region."""
    z = gait_zmp_x(gait, include_inertia)
    lo, hi, judged, double = support_region(gait, convention)
    m = _margins(z, lo, hi)
    rlo, rhi, _, _ = support_region(gait, "raw")
    raw = _margins(z, rlo, rhi)
    k = int(np.argmin(raw))
    return ZmpReport(z, lo, hi, judged, double, convention, float(np.min(m[judged])), float(raw[k]),
                     float(gait.t_s[k]))


@dataclass(frozen=True)
class GridResult:
    best: GaitParams
    best_margin_m: float
    xed_m: np.ndarray
    xsd_m: np.ndarray
    margin_m: np.ndarray      # (len(xed), len(xsd)) of the coarse grid; -inf where the plan is infeasible
    n_infeasible: int
    coarse_best_margin_m: float


def _grid(p: GaitParams, xed: np.ndarray, xsd: np.ndarray, t: np.ndarray, convention: str,
          include_inertia: bool) -> tuple[np.ndarray, str]:
    margin = np.full((xed.size, xsd.size), -np.inf)
    example = ""
    for i, xe in enumerate(xed):
        for j, xs in enumerate(xsd):
            try:
                g = plan_gait(p.with_hip(xe, xs), t)
            except InfeasiblePlan as e:
                if not example or (i, j) == (xed.size // 2, xsd.size // 2):
                    example = f"at xed = {xe:.4f} m, xsd = {xs:.4f} m: {e}"
                continue
            margin[i, j] = zmp_report(g, convention, include_inertia).margin_m
    return margin, example


def grid_search(p: GaitParams, n: int = 25, n_samples: int = 301, convention: str = "guarded",
                include_inertia: bool = False, refine: int = 9) -> GridResult:
    """Huang's choice of (xed, xsd) maximising the ZMP margin: an n x n grid inside (0, 0.5 Ds), then (the
    margin ridge is narrow, xed + xsd nearly fixed) a refine x refine grid over +-1 coarse step around the
    coarse optimum (refine = 0: coarse only)."""
    if n < 2:
        raise ValueError(f"grid size n must be >= 2, got {n}")
    vals = np.linspace(0.0, 0.5 * p.ds_m, n + 2)[1:-1]
    t = cycle_times(p, n_samples)
    margin, example = _grid(p, vals, vals, t, convention, include_inertia)
    n_bad = int(np.sum(~np.isfinite(margin)))
    if n_bad == margin.size:
        raise InfeasiblePlan(f"every (xed, xsd) on the grid is kinematically infeasible, e.g. {example}")
    i, j = np.unravel_index(int(np.argmax(margin)), margin.shape)
    best_xe, best_xs, best = vals[i], vals[j], float(margin[i, j])
    coarse = best
    if refine > 1:
        step = vals[1] - vals[0]
        fe = np.linspace(max(vals[i] - step, 0.5 * step), vals[i] + step, refine)
        fs = np.linspace(max(vals[j] - step, 0.5 * step), vals[j] + step, refine)
        fine, _ = _grid(p, fe, fs, t, convention, include_inertia)
        a, b = np.unravel_index(int(np.argmax(fine)), fine.shape)
        if fine[a, b] > best:
            best_xe, best_xs, best = fe[a], fs[b], float(fine[a, b])
    return GridResult(p.with_hip(best_xe, best_xs), best, vals, vals, margin, n_bad, coarse)
