"""Seven-link planar biped gait plan (seed B ref. [27], Huang et al. 2001; SEED-NOTES 6.1-6.4).

Swing-ankle x/z/pitch by clamped cubic splines through Huang's knots, the hip by periodic cubic
splines, and planar two-link inverse kinematics to six joint angles. Pure computation, SI units.

Frame: x forward, z up, y to the robot's left. Pitch angles are rotations about +y, so a positive foot
pitch is toe-down (heel up): the foot leaves the ground at pitch +qb and lands at pitch -qf.
Joint angles: hip flexion (thigh forward of the downward vertical; the trunk is upright), knee flexion
(>= 0) and ankle plantarflexion (foot pitch minus shank pitch), all positive in those senses.

Timing: the gait cycle is two steps, 2 Tc. The left foot swings in step k = 0 (t in [0, Tc + Td]:
toe rotation in [0, Td], flight in (Td, Tc), heel rotation in [Tc, Tc + Td]); the right foot does the
same shifted by Tc and Ds.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline

JOINTS = ("left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle")
LEGS = ("left", "right")


class InfeasiblePlan(ValueError):
    """The plan cannot be reached by the legs (names the leg, joint and time)."""


@dataclass(frozen=True)
class GaitParams:
    """Huang's 18 plan values plus masses (SEED-NOTES 6.6). Seed B's own numbers are lost: every value is
    a choice [C]; the reasons are in CHOICES."""

    ltr_m: float = 0.60       # trunk length
    lth_m: float = 0.40       # thigh
    lsh_m: float = 0.40       # shank
    lan_m: float = 0.10       # ankle height above the sole
    lab_m: float = 0.10       # ankle -> heel
    laf_m: float = 0.13       # ankle -> toe
    tc_s: float = 1.0         # one step
    td_s: float = 0.2         # double support
    qb_rad: float = 0.2       # foot pitch at toe-off
    qf_rad: float = 0.2       # foot pitch magnitude at heel strike (pitch = -qf)
    ds_m: float = 0.40        # step length
    tm_s: float = 0.6         # time (from k Tc) of the swing ankle's highest point
    lao_m: float = 0.40       # x offset of that point from the swing start
    hao_m: float = 0.14       # height of that point (ankle)
    hhmin_m: float = 0.84     # hip height at mid double support
    hhmax_m: float = 0.86     # hip height at mid single support
    xed_m: float = 0.144      # hip ahead of the rear ankle at the start of double support
    xsd_m: float = 0.152      # hip behind the front ankle at the end of double support
    hip_max_at: str = "mid_single_support"   # or "mid_swing_huang_code": k Tc + 0.5 (Tc - Td)
    m_trunk_kg: float = 30.0
    m_thigh_kg: float = 8.0
    m_shank_kg: float = 4.0
    m_foot_kg: float = 1.5

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "hip_max_at":
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"gait parameter {name} must be a finite number > 0, got {value!r}")
        if self.hip_max_at not in ("mid_single_support", "mid_swing_huang_code"):
            raise ValueError(f"gait parameter hip_max_at must be 'mid_single_support' or 'mid_swing_huang_code', "
                             f"got {self.hip_max_at!r}")
        if not self.td_s < self.tm_s < self.tc_s:
            raise ValueError(f"gait parameters need td_s < tm_s < tc_s, got {self.td_s}, {self.tm_s}, {self.tc_s}")
        if not 0 < self.xed_m < self.ds_m or not 0 < self.xsd_m < self.ds_m:
            raise ValueError(f"gait parameters xed_m, xsd_m must lie in (0, ds_m = {self.ds_m}), "
                             f"got {self.xed_m}, {self.xsd_m}")

    @property
    def cycle_s(self) -> float:
        return 2.0 * self.tc_s

    def with_hip(self, xed_m: float, xsd_m: float) -> "GaitParams":
        return replace(self, xed_m=float(xed_m), xsd_m=float(xsd_m))


CHOICES = {
    "lengths (ltr, lth, lsh, lan, lab, laf)": "adult-like proportions, SEED-NOTES 6.6; the seed's cm values are lost",
    "Tc = 1 s, Td = 0.2 s, Tm = 0.6 s": "Td = 0.2 Tc as in both public codes; Tm at mid swing (Td + Tc)/2",
    "qb = qf = 0.2 rad": "value in both public codes (WalkPatternPlanner.m: 0.2/0.2)",
    "Ds = 0.4 m, Lao = Ds": "swing apex half-way along the 2 Ds swing",
    "Hao = 0.14 m": ("SEED-NOTES 6.6 proposes 0.10 m, which equals lan: the apex is then at flat-foot height and the toe "
                     "dips 8.6 mm below the ground in swing; 0.14 m (as WalkPatternPlanner.m) clears it"),
    "Hhmin = 0.84 m, Hhmax = 0.86 m": "hip lower in double support; keeps knee flexion in about 28-47 deg (IK feasible)",
    "xed, xsd": "defaults near the grid optimum; the pipeline re-optimises them by grid search (Huang)",
    "hip_max_at = mid single support": "SEED-NOTES 6.3: one public code uses k Tc + 0.5 (Tc - Td); kept as an option",
    "z knot at k Tc + Td": "laf sin qb + lan cos qb (rigid rotation about the toe); a public code's laf cos qb is a bug",
    "masses 30/8/4/1.5 kg, CoMs at link midpoints": "SEED-NOTES 6.6 crude model; rod inertias m l^2 / 12",
    "trunk upright": "SEED-NOTES 6.3 [C]; hip pitch is not planned",
}


@dataclass(frozen=True)
class FootPlan:
    """One foot's swing splines for step 0 of that foot (t in [0, Tc + Td], x from 0 to 2 Ds)."""

    x: CubicSpline
    z: CubicSpline
    pitch: CubicSpline
    xz_knots_s: np.ndarray
    pitch_knots_s: np.ndarray


def swing_knots(p: GaitParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Huang's ankle knots for step k = 0: (t_xz, x_a, z_a, t_pitch, pitch_a) (SEED-NOTES 6.2)."""
    t_xz = np.array([0.0, p.td_s, p.tm_s, p.tc_s, p.tc_s + p.td_s])
    x_a = np.array([0.0,
                    p.laf_m * (1 - math.cos(p.qb_rad)) + p.lan_m * math.sin(p.qb_rad),
                    p.lao_m,
                    2 * p.ds_m - p.lab_m * (1 - math.cos(p.qf_rad)) - p.lan_m * math.sin(p.qf_rad),
                    2 * p.ds_m])
    z_a = np.array([p.lan_m,
                    p.laf_m * math.sin(p.qb_rad) + p.lan_m * math.cos(p.qb_rad),
                    p.hao_m,
                    p.lab_m * math.sin(p.qf_rad) + p.lan_m * math.cos(p.qf_rad),
                    p.lan_m])
    t_q = np.array([0.0, p.td_s, p.tc_s, p.tc_s + p.td_s])
    q_a = np.array([0.0, p.qb_rad, -p.qf_rad, 0.0])
    return t_xz, x_a, z_a, t_q, q_a


_FOOT_FIELDS = ("lan_m", "lab_m", "laf_m", "tc_s", "td_s", "qb_rad", "qf_rad", "ds_m", "tm_s", "lao_m", "hao_m")


def foot_plan(p: GaitParams) -> FootPlan:
    """Clamped (zero end velocity) cubic splines through the swing knots (cached: the hip search reuses them)."""
    return _foot_plan(tuple(getattr(p, k) for k in _FOOT_FIELDS))


@lru_cache(maxsize=64)
def _foot_plan(key: tuple) -> FootPlan:
    kw = dict(zip(_FOOT_FIELDS, key))
    p = GaitParams(**kw, xed_m=0.25 * kw["ds_m"], xsd_m=0.25 * kw["ds_m"])   # hip values unused here
    t_xz, x_a, z_a, t_q, q_a = swing_knots(p)
    if not np.all(np.diff(x_a) > 0):
        raise InfeasiblePlan(f"swing ankle x knots not increasing ({np.round(x_a, 4).tolist()} m): "
                             f"lao_m must lie between the toe-off and heel-strike ankle positions")
    clamp = ((1, 0.0), (1, 0.0))
    return FootPlan(CubicSpline(t_xz, x_a, bc_type=clamp), CubicSpline(t_xz, z_a, bc_type=clamp),
                    CubicSpline(t_q, q_a, bc_type=clamp), t_xz, t_q)


@dataclass(frozen=True)
class HipPlan:
    """Periodic splines (period Tc) of x_h - Ds t / Tc and of z_h."""

    dx: CubicSpline
    z: CubicSpline
    ds_m: float
    tc_s: float

    def __call__(self, t_s, nu: int = 0) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t_s, dtype=np.float64)
        x = self.dx(t, nu)
        if nu == 0:
            x = x + self.ds_m * t / self.tc_s
        elif nu == 1:
            x = x + self.ds_m / self.tc_s
        return x, self.z(t, nu)


@lru_cache(maxsize=64)
def hip_plan(p: GaitParams) -> HipPlan:
    """Hip x through (0, xed), (Td, Ds - xsd), (Tc, Ds + xed); z through Hhmin at mid DS and Hhmax at mid SS."""
    t_x = np.array([0.0, p.td_s, p.tc_s])
    x = np.array([p.xed_m, p.ds_m - p.xsd_m, p.ds_m + p.xed_m]) - p.ds_m * t_x / p.tc_s
    t_max = 0.5 * (p.tc_s + p.td_s) if p.hip_max_at == "mid_single_support" else 0.5 * (p.tc_s - p.td_s)
    t_z = np.array([0.5 * p.td_s, t_max, p.tc_s + 0.5 * p.td_s])
    z = np.array([p.hhmin_m, p.hhmax_m, p.hhmin_m])
    return HipPlan(CubicSpline(t_x, x, bc_type="periodic"), CubicSpline(t_z, z, bc_type="periodic"), p.ds_m, p.tc_s)


def foot_state(p: GaitParams, fp: FootPlan, t_s, leg: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ankle x, z and foot pitch of `leg` at times t_s (any t, the gait repeats every 2 Tc, 2 Ds)."""
    t = np.asarray(t_s, dtype=np.float64)
    shift = 0.0 if leg == "left" else p.tc_s
    x0 = 0.0 if leg == "left" else p.ds_m
    u = t - shift
    n = np.floor(u / p.cycle_s)                     # cycle index of this foot
    tau = u - n * p.cycle_s                          # 0..2Tc; swing (incl. rotations) in [0, Tc + Td]
    base = x0 + 2 * p.ds_m * n
    swing = tau <= p.tc_s + p.td_s
    ts = np.minimum(tau, p.tc_s + p.td_s)
    xa = np.where(swing, base + fp.x(ts), base + 2 * p.ds_m)
    za = np.where(swing, fp.z(ts), p.lan_m)
    qa = np.where(swing, fp.pitch(ts), 0.0)
    return xa, za, qa


def foot_points(p: GaitParams, xa, za, pitch) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World (x, z) of the heel and toe of a foot at ankle (xa, za) with pitch (about +y)."""
    c, s = np.cos(pitch), np.sin(pitch)
    # foot-frame point (px, pz) -> world (px c + pz s, -px s + pz c)
    heel_x = xa + (-p.lab_m) * c + (-p.lan_m) * s
    heel_z = za - (-p.lab_m) * s + (-p.lan_m) * c
    toe_x = xa + p.laf_m * c + (-p.lan_m) * s
    toe_z = za - p.laf_m * s + (-p.lan_m) * c
    return heel_x, heel_z, toe_x, toe_z


def leg_ik(p: GaitParams, t_s, hip_x, hip_z, ank_x, ank_z, pitch, leg: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Planar two-link IK (knee in front): hip flexion, knee flexion, ankle plantarflexion (rad).

    Raises InfeasiblePlan naming the leg, the joint and the first time the ankle is out of reach."""
    dx, dz = ank_x - hip_x, ank_z - hip_z
    L = np.hypot(dx, dz)
    reach_max, reach_min = p.lth_m + p.lsh_m, abs(p.lth_m - p.lsh_m)
    bad = (L > reach_max) | (L < reach_min)
    if np.any(bad):
        i = int(np.argmax(bad))
        t = np.broadcast_to(np.asarray(t_s, dtype=np.float64), L.shape)[i]
        what = "exceeds lth + lsh" if L[i] > reach_max else "is below |lth - lsh|"
        raise InfeasiblePlan(f"{leg} knee: hip-to-ankle distance {L[i]:.4f} m {what} "
                             f"({reach_max if L[i] > reach_max else reach_min:.4f} m) at t = {t:.4f} s: "
                             f"the leg is too short for this step/hip height")
    cos_k = np.clip((L**2 - p.lth_m**2 - p.lsh_m**2) / (2 * p.lth_m * p.lsh_m), -1.0, 1.0)
    q_knee = np.arccos(cos_k)
    q_hip = np.arctan2(dx, -dz) + np.arcsin(np.clip(p.lsh_m * np.sin(q_knee) / L, -1.0, 1.0))
    shank_pitch = -(q_hip - q_knee)
    q_ankle = pitch - shank_pitch
    return q_hip, q_knee, q_ankle


@dataclass(frozen=True)
class Gait:
    """A sampled gait: hip path, per-leg ankle/foot, joint angles (6, n) in JOINTS order (rad)."""

    params: GaitParams
    t_s: np.ndarray
    hip_xz: np.ndarray                 # (2, n)
    ankle_xz: np.ndarray               # (2 legs, 2, n)
    foot_pitch_rad: np.ndarray         # (2 legs, n)
    angles_rad: np.ndarray             # (6, n)


def plan_gait(p: GaitParams, t_s) -> Gait:
    """Sample the plan at t_s and solve the IK for both legs."""
    t = np.asarray(t_s, dtype=np.float64)
    fp, hp = foot_plan(p), hip_plan(p)
    hx, hz = hp(t)
    ankles, pitches, angles = [], [], []
    for leg in LEGS:
        xa, za, qa = foot_state(p, fp, t, leg)
        angles.extend(leg_ik(p, t, hx, hz, xa, za, qa, leg))
        ankles.append(np.stack([xa, za]))
        pitches.append(qa)
    return Gait(p, t, np.stack([hx, hz]), np.stack(ankles), np.stack(pitches), np.stack(angles))


def cycle_times(p: GaitParams, n_samples: int = 301, start_s: float = 0.0) -> np.ndarray:
    """n_samples over one gait cycle 2 Tc, end excluded, so sample i and i + n fall at the same phase."""
    return start_s + np.arange(n_samples) * (p.cycle_s / n_samples)


def forward_legs(p: GaitParams, hip_xz: np.ndarray, angles_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics from the hip path and six joint angles: ankle (2 legs, 2, n) and foot pitch (2, n)."""
    ankles, pitches = [], []
    for j in range(2):
        qh, qk, qa = angles_rad[3 * j], angles_rad[3 * j + 1], angles_rad[3 * j + 2]
        kx = hip_xz[0] + p.lth_m * np.sin(qh)
        kz = hip_xz[1] - p.lth_m * np.cos(qh)
        phi = qh - qk
        ankles.append(np.stack([kx + p.lsh_m * np.sin(phi), kz - p.lsh_m * np.cos(phi)]))
        pitches.append(qa - phi)
    return np.stack(ankles), np.stack(pitches)


def gait_from_angles(p: GaitParams, t_s, hip_xz: np.ndarray, angles_rad: np.ndarray) -> Gait:
    """A gait rebuilt from joint angles (e.g. the CMAC outputs) on a given hip path."""
    ankles, pitches = forward_legs(p, hip_xz, angles_rad)
    return Gait(p, np.asarray(t_s, dtype=np.float64), np.asarray(hip_xz), ankles, pitches, np.asarray(angles_rad))
