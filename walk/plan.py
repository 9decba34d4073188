"""Planned gait for the free planar RedBot with locked ankles (pure numpy: no MuJoCo, no I/O).

The foot is welded to the shank, so a supporting foot is flat only while its shank is vertical; the leg then
places the hip on one arc (x = -L1 sin k, z = L2 + sole + L1 cos k over the ankle, k the knee flexion) and
the sole (flat from 1 cm behind to 4 cm ahead of the ankle) is the only support of the zero-moment point.
Longer steps than that arc allows need the rear foot rolled onto its toe and the front one landed on its
heel. The plan therefore fixes the hip path relative to the stance foot and derives every joint angle from
it by inverse kinematics, choosing for each supporting foot whether it is flat, on its heel or on its toe.
`zmp` gives the zero-moment point of the plan followed exactly (rigid, no servo lag); the bundled knots were
tuned by walking them in MuJoCo, where the servos lag and the feet slip, and their planned ZMP leaves the
sole for most of the step (docs/feedback.md): the plan is a kinematic gait, not a ZMP guarantee.

Units: metres, radians and seconds inside; `cycle_deg` and `profile_csv` give the joints' degrees. Conventions as the
robot: hip + = flexion (thigh forward), 0 = thigh along the torso; knee + = flexion, 0 = straight; torso pitch
+ = leaning forward; thigh world angle = hip - pitch (+ = knee ahead of the hip); shank world angle
sigma = thigh world angle - knee (+ = ankle ahead of the knee, the toe raised).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from common.robot import JOINT_RANGE_DEG, SHANK_M, THIGH_M

# Geometry and masses (plant/models/redbot.xml, docs/plant.md).
L1 = THIGH_M
L2 = SHANK_M  # knee to ankle
FOOT_R = 0.02  # sole capsule radius
FOOT_Z = -0.007  # capsule axis below the ankle
HEEL_X = -0.01  # capsule axis ends, relative to the ankle (the flat sole's ends)
TOE_X = 0.04
ANKLE_H = FOOT_R - FOOT_Z  # ankle height over the ground with the sole flat (0.027)
KNEE_H = ANKLE_H + L2  # knee height over a flat foot's ankle
TORSO_COM = 0.06  # torso COM above the hip axis
M_TORSO, M_THIGH, M_SHANK, M_FOOT = 0.60, 0.15, 0.10, 0.05
I_TORSO, I_THIGH, I_SHANK, I_FOOT = 9.65e-4, 1.53e-4, 9.23e-5, 3.02e-5  # pitch inertias about each COM
FOOT_COM = (0.015, -0.007)  # in the shank frame, relative to the ankle
M_TOTAL = M_TORSO + 2 * (M_THIGH + M_SHANK + M_FOOT)
G = 9.81
KNEE_RANGE = tuple(math.radians(v) for v in JOINT_RANGE_DEG["knee"])
HIP_RANGE = tuple(math.radians(v) for v in JOINT_RANGE_DEG["hip"])

FLAT, HEEL, TOE, SWING = 0, 1, 2, 3  # contact modes of a leg


# ---------------------------------------------------------------- kinematics


def leg_points(hx, hz, theta, knee):
    """Knee, ankle, heel-centre and toe-centre (x, z) of a leg from the hip and its world angles.

    The heel and toe centres are the ends of the sole capsule's axis (the rounded ends roll about them)."""
    sigma = theta - knee
    kx, kz = hx + L1 * np.sin(theta), hz - L1 * np.cos(theta)
    ax, az = kx + L2 * np.sin(sigma), kz - L2 * np.cos(sigma)
    c, s = np.cos(sigma), np.sin(sigma)
    heel = (ax + HEEL_X * c - FOOT_Z * s, az + HEEL_X * s + FOOT_Z * c)
    toe = (ax + TOE_X * c - FOOT_Z * s, az + TOE_X * s + FOOT_Z * c)
    return (kx, kz), (ax, az), heel, toe, sigma


def foot_lowest_z(hx, hz, theta, knee):
    """Height of the sole's lowest point (0 = touching a flat floor)."""
    _, _, heel, toe, _ = leg_points(hx, hz, theta, knee)
    return np.minimum(heel[1], toe[1]) - FOOT_R


def _two_link(hx, hz, px, pz, u, w, branch):
    """Thigh angle, knee and sigma that put the foot point (u, w) (shank frame, from the ankle) at (px, pz).

    branch +1: the virtual knee (knee to that point) bends forward, -1 backward. Unreachable points are
    clamped to the stretched chain."""
    l2 = math.hypot(u, L2 - w)
    beta = math.atan2(u, L2 - w)
    dx, dz = px - hx, pz - hz
    d = np.hypot(dx, dz)
    gamma = np.arctan2(dx, -dz)  # direction hip -> point, + = forward of the downward vertical
    d_c = np.clip(d, abs(L1 - l2) + 1e-9, L1 + l2 - 1e-9)
    ca = np.clip((L1**2 + d_c**2 - l2**2) / (2 * L1 * d_c), -1.0, 1.0)
    ck = np.clip((d_c**2 - L1**2 - l2**2) / (2 * L1 * l2), -1.0, 1.0)
    alpha = np.arccos(ca)
    kappa = np.arccos(ck)
    theta = gamma + branch * alpha
    psi = theta - branch * kappa
    sigma = psi - beta
    return theta, theta - sigma, sigma


def ik_ankle(hx, hz, ax, az):
    """Thigh angle, knee and sigma for an ankle position (knee bending forward)."""
    return _two_link(hx, hz, ax, az, 0.0, 0.0, +1)


def ik_flat(hx, foot_x):
    """Stance leg with the sole flat (shank vertical) at ankle x foot_x: (theta, knee, hip height).

    The hip height follows from x alone: the hip lies on the arc about the fixed knee."""
    s = np.clip((foot_x - hx) / L1, -1.0, 1.0)
    k = np.arcsin(s)
    return k, k, KNEE_H + L1 * np.cos(k)


def flat_height(dx):
    """Hip height with a flat stance foot and the hip dx ahead of its ankle (the arc)."""
    return KNEE_H + L1 * np.sqrt(np.clip(1.0 - (dx / L1) ** 2, 0.0, 1.0))


def ik_roll(hx, hz, foot_x, end, branch):
    """Supporting leg rolled on its heel (end=HEEL) or toe (end=TOE); foot_x = its ankle x when flat.

    The rounded end rolls without slip, so its centre moves by -R sigma from where it is with the sole flat.
    branch: the virtual knee (knee to the rolling centre) bends forward (+1) or backward (-1). Returns
    (theta, knee, sigma)."""
    u = HEEL_X if end == HEEL else TOE_X
    cx0 = foot_x + u
    sig = np.zeros_like(np.asarray(hx, dtype=float))
    for _ in range(5):
        th, k, sig = _two_link(hx, hz, cx0 - FOOT_R * sig, FOOT_R, u, FOOT_Z, branch)
    return th, k, sig


def support_ik(hx, hz, foot_x):
    """A supporting leg at ankle x foot_x: (theta, knee, sigma, mode).

    Flat where the hip is on the arc. Below the arc the heel rises with the knee bent (toe, the virtual knee
    to the toe centre bending forward: a pre-swing pose, continuous with the flat one for knees over 23.5
    deg); above it and behind the ankle the toe rises (heel contact); above it and ahead, tiptoe (toe, the
    virtual knee bending backward: a nearly straight leg)."""
    hx, hz = np.broadcast_arrays(np.asarray(hx, dtype=float), np.asarray(hz, dtype=float))
    dx = hx - foot_x
    zf = flat_height(dx)
    th_f, k_f, _ = ik_flat(hx, foot_x)
    flat = np.abs(hz - zf) < 1e-7
    below = ~flat & (hz < zf)
    heel = ~flat & ~below & (dx < 0)
    th_b, k_b, s_b = ik_roll(hx, hz, foot_x, TOE, +1)
    th_h, k_h, s_h = ik_roll(hx, hz, foot_x, HEEL, +1)
    th_t, k_t, s_t = ik_roll(hx, hz, foot_x, TOE, -1)

    def sel(f, b, h, t):  # the tiptoe case is what is left
        return np.where(flat, f, np.where(below, b, np.where(heel, h, t)))

    return (sel(th_f, th_b, th_h, th_t), sel(k_f, k_b, k_h, k_t), sel(0.0, s_b, s_h, s_t), sel(FLAT, TOE, HEEL, TOE))


def body_points(hx, hz, pitch, th_l, k_l, th_r, k_r):
    """Positions (x, z) and world rotation about +y of every body (torso, thigh, shank, foot for each leg).

    Returns (masses, inertias, x, z, rot) with the bodies on the first axis."""
    xs, zs, rs, ms, ins = [], [], [], [], []
    xs.append(hx + TORSO_COM * np.sin(pitch))
    zs.append(hz + TORSO_COM * np.cos(pitch))
    rs.append(pitch)
    ms.append(M_TORSO)
    ins.append(I_TORSO)
    for th, k in ((th_l, k_l), (th_r, k_r)):
        sig = th - k
        kx, kz = hx + L1 * np.sin(th), hz - L1 * np.cos(th)
        ax, az = kx + L2 * np.sin(sig), kz - L2 * np.cos(sig)
        xs.append(hx + 0.5 * L1 * np.sin(th))
        zs.append(hz - 0.5 * L1 * np.cos(th))
        rs.append(-th)
        xs.append(kx + 0.5 * L2 * np.sin(sig))
        zs.append(kz - 0.5 * L2 * np.cos(sig))
        rs.append(-sig)
        c, s = np.cos(sig), np.sin(sig)
        xs.append(ax + FOOT_COM[0] * c - FOOT_COM[1] * s)
        zs.append(az + FOOT_COM[0] * s + FOOT_COM[1] * c)
        rs.append(-sig)
        ms += [M_THIGH, M_SHANK, M_FOOT]
        ins += [I_THIGH, I_SHANK, I_FOOT]
    shape = np.broadcast(hx, pitch, th_l).shape

    def f(a):
        return np.array([np.broadcast_to(v, shape) for v in a])

    return np.array(ms), np.array(ins), f(xs), f(zs), f(rs)


def com(hx, hz, pitch, th_l, k_l, th_r, k_r):
    """Whole-body centre of mass (x, z)."""
    m, _, x, z, _ = body_points(hx, hz, pitch, th_l, k_l, th_r, k_r)
    return (m[:, None] * x.reshape(len(m), -1)).sum(0).reshape(np.shape(x[0])) / m.sum(), (
        m[:, None] * z.reshape(len(m), -1)
    ).sum(0).reshape(np.shape(z[0])) / m.sum()


# ---------------------------------------------------------------- the gait plan


@dataclass(frozen=True)
class GaitParams:
    """One periodic gait. A step is half a cycle; u in [0, 1) is the phase within a step, 0 = the front
    foot touches down. Hip x values are relative to the stance (front) foot's ankle.

    Phases of a step: double support [0, ds) (front foot on its heel or flat, rear foot flat or on its
    toe); the rear foot swings from ds to the next touchdown. The hip reaches the stance foot's arc at hf
    (>= ds; before that the front foot rolls down from its heel), stays on it (flat foot) until tt and
    leaves it in the tiptoe phase [tt, 1) on its way to the next touchdown pose."""

    freq_hz: float = 2.0  # stride frequency (two steps per cycle)
    step_m: float = 0.045  # step length
    ds: float = 0.1  # end of double support: the rear foot lifts off (step phase)
    hf: float = 0.2  # the stance foot is flat from here (step phase, >= ds)
    tt: float = 0.9  # start of the tiptoe phase (step phase)
    x_td: float = -0.032  # hip x at touchdown (u = 0)
    x_lo: float = -0.012  # hip x when the stance foot becomes flat (u = hf)
    x_tt: float = 0.010  # hip x at the start of the tiptoe phase (u = tt)
    z_td: float = 0.1965  # hip height at touchdown
    vz_td: float = 0.0  # hip height rate at touchdown [m per unit step phase]
    z_vault: float = 0.0  # extra hip rise in the middle of the tiptoe phase (vaulting over the toe)
    x_stand: float = -0.005  # hip x of the stepping-in-place gait (scale 0, the start)
    pitch: float = 0.35  # torso pitch (mean)
    pitch_amp: float = 0.0  # torso pitch: + pitch_amp cos(2 pi (u - pitch_u)) over each step
    pitch_u: float = 0.0
    sw_hip: float = 0.45  # swing: thigh raised by this [rad] at the swing's peak
    sw_sig: float = 0.0  # swing: shank tilted by this [rad] at the peak (+ = toe up)
    swing_peak: float = 0.5  # phase of the swing (0..1) of that peak

    @property
    def step_s(self) -> float:
        return 0.5 / self.freq_hz

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "GaitParams":
        names = {f.name for f in fields(cls)}
        return cls(**{k: float(v) for k, v in d.items() if k in names})

    def with_(self, **kw) -> "GaitParams":
        return replace(self, **kw)


@dataclass(frozen=True)
class Knots:
    """One step's knots: its length s (the rear foot is s behind the stance ankle) and hip positions."""

    s: float
    x_td: float
    x_lo: float
    x_tt: float
    z_td: float


def knots(p: GaitParams, scale: float = 1.0) -> Knots:
    """Knots of a step scaled between stepping in place (0: feet together, hip at x_stand on the arc) and
    the nominal gait (1). Starting and stopping ramp the scale step by step."""
    c = float(scale)
    xs, zs = p.x_stand, float(flat_height(p.x_stand))
    return Knots(
        c * p.step_m, xs + c * (p.x_td - xs), xs + c * (p.x_lo - xs), xs + c * (p.x_tt - xs), zs + c * (p.z_td - zs)
    )


def _pchip_slopes(t, y):
    """Monotone (Fritsch-Carlson) slopes at the interior knots t[1:-1] (the ends are periodic neighbours)."""
    h = np.diff(t)
    dl = np.diff(y) / h
    m = np.zeros_like(y)
    for i in range(1, len(y) - 1):
        a, b = dl[i - 1], dl[i]
        if a * b <= 0:
            m[i] = 0.0
        else:
            w1, w2 = 2 * h[i] + h[i - 1], h[i] + 2 * h[i - 1]
            m[i] = (w1 + w2) / (w1 / a + w2 / b)
    return m


def _hermite(u, u0, u1, y0, y1, m0, m1):
    h = u1 - u0
    t = (u - u0) / h
    t2, t3 = t * t, t * t * t
    return (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * h * m0 + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * h * m1


def _hermite_d(u, u0, u1, y0, y1, m0, m1):
    h = u1 - u0
    t = (u - u0) / h
    t2 = t * t
    return (
        (6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * h * m0 + (-6 * t2 + 6 * t) * y1 + (3 * t2 - 2 * t) * h * m1
    ) / h


def hip_x(p: GaitParams, u, prev: Knots, cur: Knots, nxt: Knots):
    """Hip x (relative to the stance ankle) and dx/du over a step: a monotone C1 curve through the knots
    touchdown, lift-off, tiptoe start and the next touchdown (nxt.s + nxt.x_td); the neighbouring steps'
    knots set the end slopes, so consecutive steps join with a continuous velocity."""
    if p.tt < 1.0:
        t = np.array([p.tt - 1, 0.0, p.hf, p.tt, 1.0, 1 + p.hf])
        y = np.array([prev.x_tt - cur.s, cur.x_td, cur.x_lo, cur.x_tt, nxt.s + nxt.x_td, nxt.s + nxt.x_lo])
    else:
        t = np.array([p.hf - 1, 0.0, p.hf, 1.0, 1 + p.hf])
        y = np.array([prev.x_lo - cur.s, cur.x_td, cur.x_lo, nxt.s + nxt.x_td, nxt.s + nxt.x_lo])
    m = _pchip_slopes(t, y)
    u = np.asarray(u, dtype=float)
    i = np.clip(np.searchsorted(t, u, side="right") - 1, 1, len(t) - 3)
    return (
        _hermite(u, t[i], t[i + 1], y[i], y[i + 1], m[i], m[i + 1]),
        _hermite_d(u, t[i], t[i + 1], y[i], y[i + 1], m[i], m[i + 1]),
    )


def _arc_slope(x, dx):
    """d(flat_height)/du for a hip moving at dx/du."""
    return -x / (L1 * np.sqrt(np.maximum(1e-9, 1 - (x / L1) ** 2))) * dx


def hip_z(p: GaitParams, u, prev: Knots, cur: Knots, nxt: Knots):
    """Hip height over a step: the flat stance foot's arc in [hf, tt); cubic Hermite pieces from the
    touchdown height to the arc before and from the arc to the next touchdown height after (value and slope
    continuous)."""
    u = np.asarray(u, dtype=float)
    x, _ = hip_x(p, u, prev, cur, nxt)
    z = flat_height(x)
    x_lo, dx_lo = hip_x(p, p.hf, prev, cur, nxt)
    z = np.where(u < p.hf, _hermite(u, 0.0, p.hf, cur.z_td, flat_height(x_lo), p.vz_td, _arc_slope(x_lo, dx_lo)), z)
    if p.tt < 1.0:
        x_tt, dx_tt = hip_x(p, p.tt, prev, cur, nxt)
        w = np.clip((u - p.tt) / (1.0 - p.tt), 0.0, 1.0)
        z = np.where(
            u >= p.tt,
            _hermite(u, p.tt, 1.0, flat_height(x_tt), nxt.z_td, _arc_slope(x_tt, dx_tt), p.vz_td)
            + cur_vault(p, cur) * 64 * w**3 * (1 - w) ** 3,
            z,
        )
    return z


def cur_vault(p: GaitParams, kn: Knots) -> float:
    """The tiptoe phase's hip rise, scaled with the step (none when stepping in place)."""
    return p.z_vault * (kn.s / p.step_m if p.step_m > 0 else 0.0)


def pitch_plan(p: GaitParams, u):
    """Planned torso pitch over a step."""
    return p.pitch + p.pitch_amp * np.cos(2 * np.pi * (np.asarray(u, dtype=float) - p.pitch_u))


def _smooth01(w):
    w = np.clip(w, 0.0, 1.0)
    return w * w * w * (10 - 15 * w + 6 * w * w)


def _bump(w, peak):
    """Smooth 0 -> 1 -> 0 over w in [0, 1], highest at w = peak; zero slope at both ends."""
    w = np.clip(w, 0.0, 1.0)
    pk = min(max(peak, 0.2), 0.8)
    v = np.clip(w, 1e-12, 1.0) ** (np.log(0.5) / np.log(pk))  # warp: the peak moves to pk
    return 64.0 * v**3 * (1 - v) ** 3


def step_pose(p: GaitParams, u, prev: Knots | None = None, cur: Knots | None = None, nxt: Knots | None = None):
    """Pose over one step (u in [0, 1)), stance ankle at x = 0, the other foot starting at -cur.s and
    landing at +nxt.s. Knots default to the nominal gait's.

    Returns a dict of arrays: hip (hx, hz), pitch, the stance leg (th_st, k_st, sig_st, mode_st) and the
    other leg (th_sw, k_sw, sig_sw, mode_sw: supporting in double support, SWING after lift-off)."""
    nom = knots(p)
    prev, cur, nxt = prev or nom, cur or nom, nxt or nom
    u = np.asarray(u, dtype=float)
    hx, _ = hip_x(p, u, prev, cur, nxt)
    hz = hip_z(p, u, prev, cur, nxt)
    pitch = pitch_plan(p, u)
    th_st, k_st, sig_st, mode_st = support_ik(hx, hz, 0.0)
    ss = (u >= p.hf) & (u < p.tt)
    th_f, k_f, _ = ik_flat(hx, 0.0)
    th_st = np.where(ss, th_f, th_st)
    k_st = np.where(ss, k_f, k_st)
    sig_st = np.where(ss, 0.0, sig_st)
    mode_st = np.where(ss, FLAT, mode_st)
    th_r, k_r, sig_r, mode_r = support_ik(hx, hz, -cur.s)
    # swing, in joint space: thigh and shank world angles go from the lift-off pose to the touchdown pose
    # (the next step's pose at u = 0) by cubic Hermite pieces whose end rates match the supporting leg's
    # (no velocity jump at lift-off or touchdown), plus bumps that raise the thigh (lifting the foot) and
    # tilt the shank (sw_sig < 0: toe down)
    h = 1e-4

    def rear(uu):
        xx = hip_x(p, uu, prev, cur, nxt)[0]
        th, k, _, _ = support_ik(xx, hip_z(p, uu, prev, cur, nxt), -cur.s)
        return th, th - k

    def front(uu):  # the next step's stance leg, in this step's frame
        xx = hip_x(p, uu, cur, nxt, nxt)[0] + nxt.s
        th, k, _, _ = support_ik(xx, hip_z(p, uu, cur, nxt, nxt), nxt.s)
        return th, th - k

    (th_lo, sg_lo), (th_lo0, sg_lo0) = rear(p.ds), rear(p.ds - h)
    (th_td, sg_td), (th_td1, sg_td1) = front(0.0), front(h)
    T = 1.0 - p.ds
    dth_lo, dsg_lo = (th_lo - th_lo0) / h * T, (sg_lo - sg_lo0) / h * T
    dth_td, dsg_td = (th_td1 - th_td) / h * T, (sg_td1 - sg_td) / h * T
    w = np.clip((u - p.ds) / T, 0.0, 1.0)
    bump = _bump(w, p.swing_peak)
    th_s = _hermite(w, 0.0, 1.0, th_lo, th_td, dth_lo, dth_td) + p.sw_hip * bump
    sig_s = _hermite(w, 0.0, 1.0, sg_lo, sg_td, dsg_lo, dsg_td) + p.sw_sig * bump
    k_s = th_s - sig_s
    sw = u >= p.ds
    return dict(
        hx=hx,
        hz=hz,
        pitch=pitch,
        th_st=th_st,
        k_st=k_st,
        sig_st=sig_st,
        mode_st=mode_st,
        th_sw=np.where(sw, th_s, th_r),
        k_sw=np.where(sw, k_s, k_r),
        sig_sw=np.where(sw, sig_s, sig_r),
        mode_sw=np.where(sw, SWING, mode_r),
    )


def step_angles(
    p: GaitParams, u, left_stance, prev: Knots | None = None, cur: Knots | None = None, nxt: Knots | None = None
):
    """Joint angles [rad] (left hip, right hip, left knee, right knee: the plant's servo order) at step
    phase u with the left or right leg in stance."""
    q = step_pose(p, u, prev, cur, nxt)
    hip_st, hip_sw = q["th_st"] + q["pitch"], q["th_sw"] + q["pitch"]
    lh = np.where(left_stance, hip_st, hip_sw)
    rh = np.where(left_stance, hip_sw, hip_st)
    lk = np.where(left_stance, q["k_st"], q["k_sw"])
    rk = np.where(left_stance, q["k_sw"], q["k_st"])
    return np.array([lh, rh, lk, rk])


def joint_angles(p: GaitParams, phase):
    """Planned joint angles [rad] of the nominal gait at cycle phase(s) (0..1; the left foot touches down
    at 0, the right one at 0.5): (left hip, right hip, left knee, right knee)."""
    ph = np.mod(np.asarray(phase, dtype=float), 1.0)
    left = ph < 0.5
    return step_angles(p, np.where(left, 2 * ph, 2 * ph - 1), left)


_LO = np.array([HIP_RANGE[0], HIP_RANGE[0], KNEE_RANGE[0], KNEE_RANGE[0]])
_HI = np.array([HIP_RANGE[1], HIP_RANGE[1], KNEE_RANGE[1], KNEE_RANGE[1]])


def clip_joints(q):
    """Joint angles [rad] (servo order, first axis) clipped to the joints' ranges."""
    q = np.asarray(q, dtype=float)
    shape = (4,) + (1,) * (q.ndim - 1)
    return np.clip(q, _LO.reshape(shape), _HI.reshape(shape))


def zmp(p: GaitParams, n: int = 400, scale: float = 1.0):
    """Planned zero-moment point over one step of the periodic gait at a step scale (n samples), relative to
    the stance ankle, for the plan followed exactly:
    x_zmp = (sum m (x (zdd + g) - z xdd) - sum I rotdd) / sum m (zdd + g).
    Returns (u, x_zmp, pose)."""
    kn = knots(p, scale)
    u = (np.arange(n) + 0.5) / n
    q = step_pose(p, u, kn, kn, kn)
    m, inert, x, z, r = body_points(q["hx"], q["hz"], q["pitch"], q["th_st"], q["k_st"], q["th_sw"], q["k_sw"])
    dt = p.step_s / n
    # the next step repeats this one with the legs swapped, a step further on: wrap the samples that way
    swap = [0, 4, 5, 6, 1, 2, 3]
    xe = np.concatenate([x[swap, -1:] - kn.s, x, x[swap, :1] + kn.s], axis=1)
    ze = np.concatenate([z[swap, -1:], z, z[swap, :1]], axis=1)
    re = np.concatenate([r[swap, -1:], r, r[swap, :1]], axis=1)

    def dd(a):  # second difference in time
        return (a[:, 2:] - 2 * a[:, 1:-1] + a[:, :-2]) / dt**2

    xdd, zdd, rdd = dd(xe), dd(ze), dd(re)
    mm = m[:, None]
    num = (mm * (x * (zdd + G)) - mm * z * xdd).sum(0) - (inert[:, None] * rdd).sum(0)
    return u, num / (mm * (zdd + G)).sum(0), q


# ---------------------------------------------------------------- files


def cycle_deg(p: GaitParams, n: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One cycle of the left leg at n phases k/n, within the joints' ranges: (percent, hip_deg, knee_deg).
    The right leg is the same half a cycle later."""
    q = np.degrees(clip_joints(joint_angles(p, np.arange(n) / n)))
    return 100.0 * np.arange(n) / n, q[0], q[2]


def profile_csv(p: GaitParams, n: int = 100) -> str:
    """The cycle as a gait-profile CSV (controller.spiking.gaitdata's columns), for `evolve --profile`."""
    pct, hip, knee = cycle_deg(p, n)
    rows = [f"{a:.1f},{h:.4f},{k:.4f}" for a, h, k in zip(pct, hip, knee)]
    return "gait_cycle_percent,hip_flexion_deg,knee_flexion_deg\n" + "\n".join(rows) + "\n"


def load_plan(path) -> GaitParams:
    """A plan file: {"plan": {GaitParams fields}, ...} (other keys are provenance)."""
    import json
    from pathlib import Path

    d = json.loads(Path(path).read_text())
    return GaitParams.from_dict(d["plan"])


def main(argv: list[str] | None = None) -> int:
    """python -m walk.plan PLAN.json [--freq HZ]: the plan's cycle as a profile CSV on stdout."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m walk.plan", description=main.__doc__)
    ap.add_argument("plan", help="plan file (controller/data/planned_gait_2hz.json)")
    ap.add_argument("--freq", type=float, help="stride frequency, Hz (default: the plan's)")
    ap.add_argument("--n", type=int, default=100, help="samples per cycle")
    a = ap.parse_args(argv)
    p = load_plan(a.plan)
    if a.freq:
        p = p.with_(freq_hz=a.freq)
    sys.stdout.write(profile_csv(p, a.n))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
