"""Ring of six modified Matsuoka oscillators, one per joint (seed B section 2.2, SEED-NOTES 4.3), and phase lags.

Coupling [C]: oscillator i receives feed_i = sum_j A[i, j] y_j, added to its flexor (+feed) and extensor (-feed)
(controller.matsuoka.oscillator). Default A: unidirectional ring LH -> LK -> LA -> RH -> RK -> RA -> LH, A[next, prev] =
sign * coupling with coupling = 0.2, sign = +1. The ring is multistable (travelling waves of every wave number,
and the in-phase state, can be stable), so the start state is seeded: a point of the uncoupled limit cycle per
oscillator, staggered by wave_step_deg = 60 along the ring order (each successor lags its predecessor), plus seeded
noise. With 60 deg steps LH and RH (three apart) are 180 deg apart, as walking needs.

Rows of every output array are in JOINTS order (LH, LK, LA, RH, RK, RA) whatever the ring order.

Public API:
    JOINTS                                            ("LH", "LK", "LA", "RH", "RK", "RA")
    RingParams(osc, coupling, sign, order, bidirectional, wave_step_deg, noise)   frozen, reasons in choices()
    RingParamsError
    coupling_matrix(rp) -> (6, 6)
    ring_derivatives(x, rp) -> dx/dt for x (..., 6, 4)
    initial_state(rp, seed=0) -> (6, 4)               seeded travelling-wave start
    simulate_ring(rp, x0, duration_s, dt_s, record_every=1) -> (t_s, x (n, 6, 4))
    ring_outputs(rp, duration_s, dt_s, *, transient_s=None, seed=0, x0=None)
        -> (t_s (n,), y (6, n), ydot (6, n))          n = round(duration_s / dt_s) samples dt_s apart, t from 0
                                                      after the transient; ydot exact from the vector field;
                                                      RK4 sub-steps so no step exceeds default_dt_s(osc)
    upward_zero_crossings(t_s, y) -> times
    phase_lags_deg(t_s, y, ref=0) -> (lags_deg (6,), periods_s (6,))   lag of each row behind row ref, [0, 360)
    phase_lags_xcorr_deg(t_s, y, ref=0) -> lags_deg (6,)               same by circular cross-correlation
    measure_ring(rp, seed=0, periods=6.0) -> {"periods_s", "lags_deg" (behind LH), "lh_rh_deg"}
    measure_ring_period_s(rp, seed=0) -> float
    ring_period_for(rp, period_s) -> RingParams       osc time_scale chosen so the RING period is period_s
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache

import numpy as np

from controller.matsuoka import oscillator as mk
from controller.matsuoka import stability as st

JOINTS = ("LH", "LK", "LA", "RH", "RK", "RA")

RING_BASE_PERIOD_S = 0.7640075
"""Period of the default ring (c = 0.2, 60 deg wave) at time_scale = 1, measured by
`python -c "from controller.matsuoka.ring import *; p = mk.MatsuokaParams(time_scale=1.0);
print(measure_ring_period_s(RingParams(osc=p)))"` (0.76400754).
The coupling shortens the period (uncoupled 0.949 s); SEED-NOTES 4.3 quotes 0.76 s."""
RING_TIME_SCALE = mk.DEFAULT_PERIOD_S / RING_BASE_PERIOD_S


class RingParamsError(ValueError):
    """A ring parameter is not allowed; the message names the field."""


def _reason(text: str) -> dict:
    return {"reason": text}


@dataclass(frozen=True)
class RingParams:
    """Ring network parameters; osc is shared by all six oscillators."""

    osc: mk.MatsuokaParams = field(default_factory=lambda: mk.MatsuokaParams(time_scale=RING_TIME_SCALE),
                                   metadata=_reason("Seed-B defaults (controller.matsuoka.oscillator) with the time scale "
                                                    "chosen so the RING period is the gait cycle 2 Tc = 2.0 s."))
    coupling: float = field(default=0.2, metadata=_reason(
        "SEED-NOTES 4.3 [D]: c = 0.2 keeps the 60 deg travelling wave (LH-RH 180 deg); c = 0.5 synchronised the "
        "ring in phase. The seed's weights are not recoverable."))
    sign: int = field(default=1, metadata=_reason(
        "+1: the predecessor's output excites the flexor and inhibits the extensor (SEED-NOTES 4.3)."))
    order: tuple[str, ...] = field(default=JOINTS, metadata=_reason(
        "LH -> LK -> LA -> RH -> RK -> RA -> LH: an 'annular' ring of adjacent joints (seed Fig. 3, order lost)."))
    bidirectional: bool = field(default=False, metadata=_reason(
        "Unidirectional: a one-way ring carries a travelling wave of one direction only."))
    wave_step_deg: float = field(default=60.0, metadata=_reason(
        "Seeded start: 360/6 deg between ring neighbours, so the left and right hips start 180 deg apart."))
    noise: float = field(default=0.01, metadata=_reason(
        "Seeded uniform noise on the start state (breaks exact symmetry; the test shows the wave is attracting)."))

    def __post_init__(self) -> None:
        if not isinstance(self.osc, mk.MatsuokaParams):
            raise RingParamsError(f"osc: {self.osc!r} is not a MatsuokaParams")
        for name in ("coupling", "wave_step_deg", "noise"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise RingParamsError(f"{name}: {v!r} is not a finite number")
        if self.noise < 0:
            raise RingParamsError(f"noise: {self.noise!r} must be >= 0")
        if self.sign not in (1, -1):
            raise RingParamsError(f"sign: {self.sign!r} must be +1 or -1")
        if sorted(self.order) != sorted(JOINTS) or len(self.order) != len(JOINTS):
            raise RingParamsError(f"order: {self.order!r} must be a permutation of {', '.join(JOINTS)}")

    def choices(self) -> dict[str, dict]:
        """{field: {"value", "reason"}} (osc expanded) for reports."""
        out = {f.name: {"value": getattr(self, f.name), "reason": f.metadata.get("reason", "")}
               for f in fields(self) if f.name != "osc"}
        out["osc"] = {"value": self.osc.choices(), "reason": fields(self)[0].metadata["reason"]}
        return out


def coupling_matrix(rp: RingParams) -> np.ndarray:
    """A (6, 6) in JOINTS order: feed_i = sum_j A[i, j] y_j."""
    a = np.zeros((6, 6))
    idx = [JOINTS.index(j) for j in rp.order]
    for m in range(6):
        prev, cur = idx[m - 1], idx[m]
        a[cur, prev] += rp.sign * rp.coupling
        if rp.bidirectional:
            a[prev, cur] += rp.sign * rp.coupling
    return a


def ring_feed(x: np.ndarray, rp: RingParams, a: np.ndarray | None = None) -> np.ndarray:
    """feed (..., 6) for states x (..., 6, 4)."""
    a = coupling_matrix(rp) if a is None else a
    return mk.output(x, rp.osc) @ a.T


def ring_derivatives(x: np.ndarray, rp: RingParams, a: np.ndarray | None = None) -> np.ndarray:
    """dx/dt for ring states x (..., 6, 4)."""
    return mk.derivatives(x, rp.osc, ring_feed(x, rp, a))


@lru_cache(maxsize=16)
def _cycle_samples(p: mk.MatsuokaParams, n: int = 360) -> np.ndarray:
    lc = st.find_limit_cycle(p)
    _, x = mk.simulate(p, lc.x_section, lc.period_s, lc.period_s / n)
    return x[:n]


def initial_state(rp: RingParams, seed: int = 0) -> np.ndarray:
    """(6, 4) start: uncoupled limit-cycle points, ring position m lagging by m * wave_step_deg, plus seeded noise."""
    cyc = _cycle_samples(rp.osc)
    n = cyc.shape[0]
    x0 = np.empty((6, 4))
    for m, name in enumerate(rp.order):
        phase = (-m * rp.wave_step_deg / 360.0) % 1.0
        x0[JOINTS.index(name)] = cyc[int(round(phase * n)) % n]
    rng = np.random.default_rng(seed)
    return x0 + rng.uniform(-rp.noise, rp.noise, size=x0.shape)


def simulate_ring(rp: RingParams, x0: np.ndarray, duration_s: float, dt_s: float,
                  record_every: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of the ring from x0 (6, 4): (t_s (n,), x (n, 6, 4))."""
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (6, 4):
        raise ValueError(f"x0: shape {x0.shape} must be (6, 4)")
    n_steps = int(round(duration_s / dt_s))
    x = mk.network_rk4(rp.osc, x0, coupling_matrix(rp), dt_s, n_steps, record_every)
    return np.arange(x.shape[0]) * dt_s * record_every, x


def ring_outputs(rp: RingParams, duration_s: float, dt_s: float, *, transient_s: float | None = None,
                 seed: int = 0, x0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Six joint outputs after the transient: (t_s (n,), y (6, n), ydot (6, n)), rows in JOINTS order.

    n = round(duration_s / dt_s) samples dt_s apart (e.g. dt_s = 2 Tc / 301 and duration_s = 602 dt_s for the
    CMACs). transient_s defaults to 20 tau'_eff (~16 ring periods). x0 defaults to initial_state(rp, seed)."""
    for name, v in (("duration_s", duration_s), ("dt_s", dt_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name}: {v!r} must be a finite number > 0")
    n = int(round(duration_s / dt_s))
    if n < 1:
        raise ValueError(f"duration_s: {duration_s!r} is shorter than one sample of dt_s = {dt_s!r}")
    transient_s = 20.0 * rp.osc.tau_prime_eff_s if transient_s is None else transient_s
    if not (math.isfinite(transient_s) and transient_s >= 0):
        raise ValueError(f"transient_s: {transient_s!r} must be a finite number >= 0")
    sub = max(1, math.ceil(dt_s / st.default_dt_s(rp.osc) - 1e-9))
    h = dt_s / sub
    a = coupling_matrix(rp)
    x = initial_state(rp, seed) if x0 is None else np.asarray(x0, dtype=float)
    if x.shape != (6, 4):
        raise ValueError(f"x0: shape {x.shape} must be (6, 4)")
    n_tr = int(round(transient_s / h))
    if n_tr:
        x = mk.network_rk4(rp.osc, x, a, h, n_tr, record_every=n_tr)[-1]
    xs = mk.network_rk4(rp.osc, x, a, h, (n - 1) * sub, record_every=sub)
    y = mk.output(xs, rp.osc).T
    ydot = mk.output_rate(xs, rp.osc, ring_feed(xs, rp, a)).T
    return np.arange(n) * dt_s, y, ydot


def upward_zero_crossings(t_s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Times where y crosses 0 upwards, linearly interpolated."""
    idx = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    frac = -y[idx] / (y[idx + 1] - y[idx])
    return t_s[idx] + frac * (t_s[idx + 1] - t_s[idx])


def phase_lags_deg(t_s: np.ndarray, y: np.ndarray, ref: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Lag of each row of y behind row ref in degrees [0, 360), from upward zero crossings, and each row's period.

    Each crossing of row j is referred to the latest crossing of ref at or before it, as a fraction of ref's
    period; the fractions are averaged on the circle. Raises ValueError for a row with fewer than 2 crossings."""
    cross = [upward_zero_crossings(t_s, row) for row in y]
    for j, c in enumerate(cross):
        if c.size < 2:
            raise ValueError(f"row {j}: {c.size} upward zero crossings, need >= 2 to measure a period")
    periods = np.array([float(np.mean(np.diff(c))) for c in cross])
    cref, tref = cross[ref], periods[ref]
    lags = np.empty(len(cross))
    for j, c in enumerate(cross):
        c = c[c >= cref[0]]
        k = np.searchsorted(cref, c, side="right") - 1
        ang = 2 * np.pi * (c - cref[k]) / tref
        lags[j] = math.degrees(math.atan2(np.mean(np.sin(ang)), np.mean(np.cos(ang)))) % 360.0
    return lags, periods


def phase_lags_xcorr_deg(t_s: np.ndarray, y: np.ndarray, ref: int = 0) -> np.ndarray:
    """Lag of each row behind row ref in degrees [0, 360) from the peak of the cross-correlation over whole periods.

    The window is cut to an integer number of ref periods so the circular correlation is periodic; the peak is
    refined by a parabola through its neighbours."""
    _, periods = phase_lags_deg(t_s, y, ref)
    dt = float(t_s[1] - t_s[0])
    per_n = periods[ref] / dt
    n = int(round(math.floor(len(t_s) / per_n) * per_n))
    if n < 2:
        raise ValueError("window shorter than one period")
    yr = y[:, :n] - y[:, :n].mean(axis=1, keepdims=True)
    fr = np.fft.rfft(yr[ref])
    lags = np.empty(y.shape[0])
    for j in range(y.shape[0]):
        cc = np.fft.irfft(np.fft.rfft(yr[j]) * np.conj(fr), n)   # cc[k] = sum y_j[i + k] y_ref[i]
        # y_j lags ref by L samples when y_j[i] = y_ref[i - L], i.e. cc peaks at k = L
        k = int(np.argmax(cc))
        c0, cm, cp = cc[k], cc[k - 1], cc[(k + 1) % n]
        den = cm - 2 * c0 + cp
        frac = 0.5 * (cm - cp) / den if den != 0 else 0.0
        lags[j] = ((k + frac) * dt / periods[ref] * 360.0) % 360.0
    return lags


def measure_ring(rp: RingParams, seed: int = 0, periods: float = 6.0) -> dict:
    """Common period and lags (deg, behind LH) of the ring after the default transient: a dict for reports."""
    dt = st.default_dt_s(rp.osc)
    approx_period_s = RING_BASE_PERIOD_S * rp.osc.time_scale   # exact for the default coupling, a guess otherwise
    t, y, _ = ring_outputs(rp, periods * approx_period_s, dt, seed=seed)
    lags, per = phase_lags_deg(t, y, ref=JOINTS.index("LH"))
    return {"periods_s": dict(zip(JOINTS, per.tolist())),
            "lags_deg": dict(zip(JOINTS, lags.tolist())),
            "lh_rh_deg": float(lags[JOINTS.index("RH")])}


def measure_ring_period_s(rp: RingParams, seed: int = 0) -> float:
    """Mean period of the six outputs after the transient."""
    return float(np.mean(list(measure_ring(rp, seed)["periods_s"].values())))


def ring_period_for(rp: RingParams, period_s: float) -> RingParams:
    """rp with the oscillator time scale set so the ring period is period_s (period is proportional to it)."""
    if not (period_s > 0 and math.isfinite(period_s)):
        raise RingParamsError(f"period_s: {period_s!r} must be a finite number > 0")
    unit = replace(rp, osc=replace(rp.osc, time_scale=1.0))
    return replace(rp, osc=replace(rp.osc, time_scale=period_s / measure_ring_period_s(unit)))
