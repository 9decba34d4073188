"""Linear stability of the modified Matsuoka oscillator and its limit cycle, as code (seed B Theorems 1-2).

Linearisation (SEED-NOTES 4.2, derived again here): at the symmetric equilibrium u_f = u_e = u*, v = f(u*), where
u* + (beta + w) f(u*) = u0, the 4x4 Jacobian splits into an anti-phase mode (x_f - x_e) and an in-phase mode
(x_f + x_e) with k = f'(u*):

    anti-phase:  lam^2 + [(1 - w k)/tau + 1/tau'] lam + (1 + beta k - w k)/(tau tau') = 0     (seed eq. 6)
    in-phase:    lam^2 + [(1 + w k)/tau + 1/tau'] lam + (1 + beta k + w k)/(tau tau') = 0     (seed eq. 7)

Oscillation condition (Matsuoka's 1 + tau/tau' < w < 1 + beta, generalised by k): 1 + tau/tau' < w k < 1 + beta k,
i.e. the anti-phase mode is an unstable focus or node while the in-phase mode is stable.

Public API:
    Mode(name, a1, a0, roots, kind, why)           one quadratic lam^2 + a1 lam + a0 and its planar class
    KINDS                                          the class names
    classify_quadratic(a1, a0) -> (kind, why)
    symmetric_equilibria(p) -> np.ndarray          every u* of u + (beta + w) f(u) = u0, nearest to 0 first
    equilibrium(p) -> np.ndarray (4,)              the principal one (u*, f(u*), u*, f(u*))
    equilibria(p, grid=21) -> list[(x (4,), eigenvalues)]   every equilibrium found, asymmetric ones included
    characteristic_quadratics(p, u_star=None) -> (anti_phase: Mode, in_phase: Mode)
    analyse(p) -> Analysis                         equilibrium, Jacobian, eigenvalues, both modes, class and reason
    check_oscillation(p) -> Verdict(ok, why, kind, other_stable)
    find_limit_cycle(p, x0=None, ...) -> LimitCycle   period, amplitude, Floquet multipliers (variational eqs. +
                                                   Newton shooting on the section u_f = u_e), stable flag
    summary(p=None) -> dict                        JSON-ready class, eigenvalues, period, amplitude, Floquet, params
    section_crossings(t_s, x) -> crossing times of u_f - u_e = 0 upwards (linear interpolation)
    poincare_map(p, x, dt_s=None) -> (x_next, return_time_s)   next rising crossing of u_f = u_e, located exactly
    with_period(p, period_s) -> MatsuokaParams     p time-scaled so its limit cycle's period is period_s
    default_params(output="sin", period_s=2.0)     per-output u0, rescaled to period_s
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, fsolve

from controller.matsuoka import oscillator as mk

KINDS = ("unstable focus", "unstable node", "saddle", "stable focus", "stable node", "centre/degenerate")
_REL_TOL = 1e-12


@dataclass(frozen=True)
class Mode:
    """One characteristic quadratic lam^2 + a1 lam + a0 = 0 with its roots and planar classification."""

    name: str
    a1: float
    a0: float
    roots: np.ndarray
    kind: str
    why: str

    @property
    def max_real(self) -> float:
        return float(np.max(self.roots.real))


def quadratic_roots(a1: float, a0: float) -> np.ndarray:
    """Roots of lam^2 + a1 lam + a0 = 0 from the closed form (-a1 +- sqrt(a1^2 - 4 a0)) / 2, larger real part first."""
    disc = complex(a1 * a1 - 4.0 * a0)
    s = np.sqrt(disc)
    return np.array([(-a1 + s) / 2.0, (-a1 - s) / 2.0], dtype=complex)


def classify_quadratic(a1: float, a0: float) -> tuple[str, str]:
    """Planar class of x' = A x with trace -a1 and determinant a0, and the reason in words."""
    scale = max(abs(a1) ** 2, abs(a0), 1e-300)
    trace, det = -a1, a0
    disc = a1 * a1 - 4.0 * a0
    if det < -_REL_TOL * scale:
        return "saddle", f"determinant {det:.6g} < 0: real roots of opposite sign"
    if abs(det) <= _REL_TOL * scale:
        return "centre/degenerate", f"determinant {det:.3g} = 0: a zero root"
    if abs(trace) <= _REL_TOL * scale ** 0.5:
        return "centre/degenerate", f"trace {trace:.3g} = 0 with determinant {det:.6g} > 0: imaginary pair (centre)"
    side = "unstable" if trace > 0 else "stable"
    sign = ">" if trace > 0 else "<"
    if disc < 0:
        return f"{side} focus", (f"complex pair (discriminant {disc:.6g} < 0) with real part trace/2 = "
                                 f"{trace / 2:.6g} {sign} 0")
    return f"{side} node", f"real roots of one sign (discriminant {disc:.6g} >= 0), trace {trace:.6g} {sign} 0"


def _at_kink(p: mk.MatsuokaParams, u: float) -> bool:
    if p.output == "relu":
        return abs(u) < 1e-12
    if p.output == "rectified_sin":
        return abs(math.sin(u)) < 1e-12
    return False


def symmetric_equilibria(p: mk.MatsuokaParams) -> np.ndarray:
    """All roots u* of g(u) = u + (beta + w) f(u) - u0 (|u* - u0| <= |beta + w| since |f| <= 1 for the sines).

    Sign changes on a fine grid are refined by Brent's method; exact zeros on the grid are kept. Sorted by |u*|."""
    f, _ = mk.output_fn(p.output)
    g = lambda u: u + (p.beta + p.w) * float(f(np.float64(u))) - p.u0  # noqa: E731
    if p.output == "relu":  # piecewise linear: at most one root per branch
        cands = [p.u0] if p.u0 <= 0 else []
        if p.u0 >= 0 and 1 + p.beta + p.w > 0:
            cands.append(p.u0 / (1 + p.beta + p.w))
        return np.array(sorted(set(cands), key=abs))
    reach = abs(p.beta + p.w) + 1e-9
    grid = np.linspace(p.u0 - reach, p.u0 + reach, 4001)
    vals = np.array([g(u) for u in grid])
    roots = [float(u) for u, v in zip(grid, vals) if v == 0.0]
    for a, b, ga, gb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if ga * gb < 0:
            roots.append(brentq(g, a, b, xtol=1e-15, rtol=1e-15))
    roots = sorted(roots, key=abs)
    uniq: list[float] = []
    for r in roots:
        if all(abs(r - q) > 1e-9 for q in uniq):
            uniq.append(r)
    return np.array(uniq)


def equilibrium(p: mk.MatsuokaParams) -> np.ndarray:
    """The principal symmetric equilibrium (u*, f(u*), u*, f(u*)), u* the root nearest 0 (the origin if u0 = 0)."""
    f, _ = mk.output_fn(p.output)
    roots = symmetric_equilibria(p)
    if roots.size == 0:
        raise ValueError(f"no symmetric equilibrium for u0 = {p.u0!r}")
    u = float(roots[0])
    y = float(f(np.float64(u)))
    return np.array([u, y, u, y])


def equilibria(p: mk.MatsuokaParams, grid: int = 21) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every equilibrium (u_f, f(u_f), u_e, f(u_e)) found by Newton (fsolve) from a grid x grid of starts in the box
    |u - u0| <= beta + w that must hold them (|f| <= 1 for the sines; ReLU's are found as well), with the Jacobian's
    eigenvalues. Symmetric and asymmetric (one neuron winning) equilibria alike; duplicates removed."""
    f, fp = mk.output_fn(p.output)
    f1 = lambda u: float(f(np.float64(u)))  # noqa: E731
    d1 = lambda u: float(fp(np.float64(u)))  # noqa: E731

    def g(u):
        return [u[0] + p.beta * f1(u[0]) + p.w * f1(u[1]) - p.u0, u[1] + p.beta * f1(u[1]) + p.w * f1(u[0]) - p.u0]

    def jg(u):
        return [[1 + p.beta * d1(u[0]), p.w * d1(u[1])], [p.w * d1(u[0]), 1 + p.beta * d1(u[1])]]

    reach = abs(p.beta + p.w) if p.output != "relu" else abs(p.u0) + 1.0
    axis = np.linspace(p.u0 - reach, p.u0 + reach, grid)
    found: list[np.ndarray] = [np.array([u, u]) for u in symmetric_equilibria(p)]
    for a in axis:
        for b in axis:
            sol, _, ier, _ = fsolve(g, [a, b], fprime=jg, full_output=True, xtol=1e-13)
            if ier == 1 and max(abs(v) for v in g(sol)) < 1e-10 and all(np.max(np.abs(sol - q)) > 1e-7 for q in found):
                found.append(sol)
    out = []
    for uf, ue in found:
        x = np.array([uf, f1(uf), ue, f1(ue)])
        out.append((x, np.linalg.eigvals(mk.jacobian(x, p))))
    return out


def _k(p: mk.MatsuokaParams, u_star: float) -> float:
    _, fp = mk.output_fn(p.output)
    return float(fp(np.float64(u_star)))


def characteristic_quadratics(p: mk.MatsuokaParams, u_star: float | None = None) -> tuple[Mode, Mode]:
    """The anti-phase (seed eq. 6) and in-phase (eq. 7) quadratics at u* (default: the principal equilibrium)."""
    if u_star is None:
        u_star = float(equilibrium(p)[0])
    k = _k(p, u_star)
    tau, taup = p.tau_eff_s, p.tau_prime_eff_s
    modes = []
    for name, s in (("anti-phase", -1.0), ("in-phase", 1.0)):
        a1 = (1.0 + s * p.w * k) / tau + 1.0 / taup
        a0 = (1.0 + p.beta * k + s * p.w * k) / (tau * taup)
        kind, why = classify_quadratic(a1, a0)
        modes.append(Mode(name, a1, a0, quadratic_roots(a1, a0), kind, why))
    return modes[0], modes[1]


@dataclass(frozen=True)
class Analysis:
    """Linear stability at the principal equilibrium."""

    x_star: np.ndarray
    k: float                  # f'(u*)
    jacobian: np.ndarray      # 4x4 from controller.matsuoka.oscillator.jacobian
    eigenvalues: np.ndarray   # of the Jacobian, larger real part first
    anti_phase: Mode
    in_phase: Mode
    kind: str                 # one of KINDS
    why: str


def analyse(p: mk.MatsuokaParams) -> Analysis:
    """Equilibrium, Jacobian, eigenvalues and the class of the equilibrium with its reason.

    The class is the one of the mode with the larger growth rate (a saddle in either mode makes a saddle); with the
    in-phase mode stable, an unstable anti-phase focus is what the seed calls an unstable focus (in 4-D it is a
    saddle-focus whose unstable plane is the anti-phase plane)."""
    x_star = equilibrium(p)
    u_star = float(x_star[0])
    jac = mk.jacobian(x_star, p)
    eig = np.linalg.eigvals(jac)
    eig = eig[np.lexsort((eig.imag, -eig.real))]
    anti, inph = characteristic_quadratics(p, u_star)
    k = _k(p, u_star)
    head = f"u* = {u_star:.6g}, k = f'(u*) = {k:.6g}, w k = {p.w * k:.6g}; "
    if _at_kink(p, u_star):
        kind = "centre/degenerate"
        drive = "no tonic drive (u0 = 0), so the neurons stay silent" if p.u0 == 0 else f"u0 = {p.u0:g}"
        why = (head + f"f = {p.output} is not differentiable at u* = {u_star:.3g}, so the linear test does not "
               f"apply; {drive}")
    elif "saddle" in (anti.kind, inph.kind):
        m = anti if anti.kind == "saddle" else inph
        kind = "saddle"
        why = head + f"{m.name} mode: {m.why}"
    elif "centre/degenerate" in (anti.kind, inph.kind):
        m = anti if anti.kind == "centre/degenerate" else inph
        kind = "centre/degenerate"
        why = head + f"{m.name} mode: {m.why}"
    else:
        lead, other = (anti, inph) if anti.max_real >= inph.max_real else (inph, anti)
        kind = lead.kind
        why = head + f"{lead.name} mode {lead.kind}: {lead.why}; {other.name} mode {other.kind}: {other.why}"
    return Analysis(x_star, k, jac, eig, anti, inph, kind, why)


@dataclass(frozen=True)
class Verdict:
    """Result of the oscillation-condition check: ok, the reason in words, the equilibrium class, and any other
    stable equilibrium (a start near it ends there instead of on the cycle)."""

    ok: bool
    why: str
    kind: str
    other_stable: tuple = ()


def check_oscillation(p: mk.MatsuokaParams) -> Verdict:
    """Does the linear test predict a self-sustained oscillation? 1 + tau/tau' < w k < 1 + beta k (see module)."""
    a = analyse(p)
    lo = 1.0 + p.tau_s / p.tau_prime_s
    hi = 1.0 + p.beta * a.k
    wk = p.w * a.k
    band = f"oscillation needs 1 + tau/tau' = {lo:.6g} < w k < 1 + beta k = {hi:.6g}, here w k = {wk:.6g}"
    if a.kind == "centre/degenerate":
        return Verdict(False, f"{a.kind}: {a.why}", a.kind)
    if a.anti_phase.kind in ("unstable focus", "unstable node") and a.in_phase.max_real < 0:
        others = tuple(tuple(float(c) for c in x) for x, ev in equilibria(p) if np.max(ev.real) < 0)
        note = ("; no other stable equilibrium found, so the seed's Lemma 3 argument applies "
                "(in 4-D it is not a proof: find_limit_cycle confirms the cycle numerically)"
                if not others else
                f"; but {len(others)} other stable equilibria exist (first at u_f, u_e = {others[0][0]:.4g}, "
                f"{others[0][2]:.4g}): starts near them do not oscillate")
        return Verdict(True, f"{a.kind}: {band}; the equilibrium repels into the anti-phase plane{note}", a.kind,
                       others)
    if a.anti_phase.kind == "saddle":
        cause = (f"w k >= 1 + beta k: mutual inhibition beats self-inhibition, one neuron wins and the state settles "
                 f"at an asymmetric equilibrium (lower w below {hi / a.k if a.k else float('nan'):.6g})")
    elif a.anti_phase.max_real < 0 and a.in_phase.max_real < 0:
        cause = (f"w k <= 1 + tau/tau': the equilibrium is {a.kind}, every small oscillation dies out "
                 f"(raise w above {lo / a.k if a.k else float('inf'):.6g} or shorten tau)")
    else:
        cause = f"the in-phase mode is not stable ({a.in_phase.kind}: {a.in_phase.why})"
    return Verdict(False, f"{a.kind}: {band}; {cause}", a.kind)


# ---------------------------------------------------------------------------------------------- limit cycle


@dataclass(frozen=True)
class LimitCycle:
    """A periodic orbit found numerically."""

    period_s: float               # from Newton shooting (or crossings if refine=False)
    period_crossings_s: float     # mean interval of section crossings after the transient
    amplitude: float              # (max y - min y) / 2 over the measured window
    y_max: float
    y_min: float
    x_section: np.ndarray         # state on the section u_f = u_e (rising u_f - u_e)
    floquet_multipliers: np.ndarray   # the three non-trivial ones, largest modulus first
    trivial_multiplier: complex   # should be 1 (the phase direction); its distance from 1 is the numerical error
    stable: bool                  # every non-trivial |multiplier| < 1
    dt_s: float


def default_dt_s(p: mk.MatsuokaParams) -> float:
    """DEFAULT_DT_S at the default time scale, scaled with time_scale (constant steps per period)."""
    return mk.DEFAULT_DT_S * p.time_scale / mk.DEFAULT_TIME_SCALE


def section_crossings(t_s: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times where d = u_f - u_e crosses 0 upwards (x shape (n, 4)), linearly interpolated."""
    d = x[:, 0] - x[:, 2]
    idx = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0]
    frac = -d[idx] / (d[idx + 1] - d[idx])
    return t_s[idx] + frac * (t_s[idx + 1] - t_s[idx])


def _flow_and_monodromy(p: mk.MatsuokaParams, x0: np.ndarray, period_s: float, dt_s: float):
    n = max(1, int(round(period_s / dt_s)))
    h = period_s / n

    def rhs(z: np.ndarray) -> np.ndarray:
        x = z[:4]
        phi = z[4:].reshape(4, 4)
        return np.concatenate([mk.derivatives(x, p), (mk.jacobian(x, p) @ phi).ravel()])

    z0 = np.concatenate([x0, np.eye(4).ravel()])
    z = mk.rk4(rhs, z0, h, n, record_every=n)[-1]
    return z[:4], z[4:].reshape(4, 4)


def find_limit_cycle(p: mk.MatsuokaParams, x0: np.ndarray | None = None, dt_s: float | None = None,
                     transient_s: float | None = None, measure_s: float | None = None, seed: int = 0,
                     refine: bool = True) -> LimitCycle:
    """Integrate from x0 (default: seeded random) past the transient, measure the cycle, refine and get Floquet.

    transient_s defaults to 10 tau'_eff (about 6 periods; the largest non-trivial multiplier is ~0.1 per period for
    the defaults), measure_s to 6 tau'_eff (doubled up to 3 times while fewer than 3 crossings are seen).
    Raises ValueError when no oscillation is found (fewer than 3 section crossings, or a decaying one), naming
    check_oscillation's reason."""
    dt = default_dt_s(p) if dt_s is None else dt_s
    x0 = mk.random_states(1, seed)[0] if x0 is None else np.asarray(x0, dtype=float)
    transient_s = 10.0 * p.tau_prime_eff_s if transient_s is None else transient_s
    measure_s = 6.0 * p.tau_prime_eff_s if measure_s is None else measure_s
    xs = mk.advance(p, x0, transient_s, dt)
    for _ in range(4):  # relaxation cycles near w = 1 + beta are long: widen the window up to 8x
        t, x = mk.simulate(p, xs, measure_s, dt)
        cr = section_crossings(t, x)
        if cr.size >= 3:
            break
        xs, measure_s = x[-1], 2.0 * measure_s
    if cr.size < 3:
        raise ValueError(f"no limit cycle found: {cr.size} section crossings; {check_oscillation(p).why}")
    d = x[:, 0] - x[:, 2]
    first, last = (t >= cr[0]) & (t < cr[1]), (t >= cr[-2]) & (t < cr[-1])
    ptp_first, ptp_last = np.ptp(d[first]), np.ptp(d[last])
    if ptp_last < 1e-6 or ptp_last < 0.5 * ptp_first:
        raise ValueError(f"no limit cycle found: the oscillation decays (u_f - u_e peak to peak {ptp_first:.3g} -> "
                         f"{ptp_last:.3g}); {check_oscillation(p).why}")
    period_cr = float(np.mean(np.diff(cr)))
    y = mk.output(x, p)
    # state exactly on the section: a partial RK4 step from the sample before the last crossing
    i = int(np.searchsorted(t, cr[-1])) - 1
    xsec = mk.rk4(lambda s: mk.derivatives(s, p), x[i], cr[-1] - t[i], 1)[-1] if cr[-1] > t[i] else x[i].copy()
    period = period_cr
    if refine:
        e = np.array([1.0, 0.0, -1.0, 0.0])
        for _ in range(6):
            xt, phi = _flow_and_monodromy(p, xsec, period, dt)
            r = np.concatenate([xt - xsec, [e @ xsec]])
            if np.max(np.abs(r[:4])) < 1e-11 * max(1.0, np.max(np.abs(xsec))):
                break
            m = np.zeros((5, 5))
            m[:4, :4] = phi - np.eye(4)
            m[:4, 4] = mk.derivatives(xt, p)
            m[4, :4] = e
            delta = np.linalg.solve(m, -r)
            xsec = xsec + delta[:4]
            period = period + delta[4]
    _, phi = _flow_and_monodromy(p, xsec, period, dt)
    mult = np.linalg.eigvals(phi)
    j = int(np.argmin(np.abs(mult - 1.0)))
    trivial = complex(mult[j])
    rest = np.delete(mult, j)
    rest = rest[np.argsort(-np.abs(rest))]
    return LimitCycle(float(period), period_cr, float((y.max() - y.min()) / 2), float(y.max()), float(y.min()),
                      xsec, rest, trivial, bool(np.all(np.abs(rest) < 1.0)), dt)


def poincare_map(p: mk.MatsuokaParams, x: np.ndarray, dt_s: float | None = None,
                 max_time_s: float | None = None) -> tuple[np.ndarray, float]:
    """Return map on the section u_f - u_e = 0 (rising): the next crossing state and the time it took.

    Steps RK4 at dt_s until d = u_f - u_e goes from < 0 to >= 0 (after leaving the section), then finds the
    crossing inside that step by secant iterations on the partial step length (accurate to the integrator)."""
    dt = default_dt_s(p) if dt_s is None else dt_s
    max_time_s = 20.0 * p.tau_prime_eff_s if max_time_s is None else max_time_s
    step = lambda s, h: mk.rk4(lambda z: mk.derivatives(z, p), s, h, 1)[-1]  # noqa: E731
    d = lambda s: s[0] - s[2]  # noqa: E731
    cur = np.asarray(x, dtype=float)
    t = 0.0
    while t < max_time_s:
        nxt = step(cur, dt)
        if d(cur) < 0 <= d(nxt):
            a, b, da, db = 0.0, dt, d(cur), d(nxt)
            for _ in range(30):
                c = b - db * (b - a) / (db - da) if db != da else 0.5 * (a + b)
                xc = step(cur, c)
                dc = d(xc)
                if abs(dc) < 1e-15:
                    break
                if dc < 0:
                    a, da = c, dc
                else:
                    b, db = c, dc
            return xc, t + c
        cur, t = nxt, t + dt
    raise ValueError(f"no return to the section u_f = u_e within {max_time_s:g} s; {check_oscillation(p).why}")


def summary(p: mk.MatsuokaParams | None = None) -> dict:
    """JSON-ready figures of the oscillator for `seedb --json` (complex numbers as [re, im])."""
    p = mk.MatsuokaParams() if p is None else p
    a = analyse(p)
    v = check_oscillation(p)
    out = {"equilibrium": a.x_star.tolist(), "equilibrium_class": a.kind, "equilibrium_why": a.why,
           "eigenvalues": [[float(z.real), float(z.imag)] for z in a.eigenvalues],
           "oscillation_ok": v.ok, "oscillation_why": v.why, "params": p.choices()}
    if v.ok:
        lc = find_limit_cycle(p)
        out.update(limit_cycle_period_s=lc.period_s, limit_cycle_amplitude=lc.amplitude,
                   floquet_multipliers=[[float(z.real), float(z.imag)] for z in lc.floquet_multipliers],
                   limit_cycle_stable=lc.stable)
    return out


@functools.lru_cache(maxsize=16)
def _base_period_s(p_unit: mk.MatsuokaParams) -> float:
    return find_limit_cycle(p_unit).period_s


def with_period(p: mk.MatsuokaParams, period_s: float) -> mk.MatsuokaParams:
    """p with time_scale chosen so its limit-cycle period is period_s (measured once at time_scale 1, cached)."""
    if not (period_s > 0 and math.isfinite(period_s)):
        raise mk.MatsuokaParamsError(f"period_s: {period_s!r} must be a finite number > 0")
    return dataclasses.replace(p, time_scale=period_s / _base_period_s(dataclasses.replace(p, time_scale=1.0)))


def default_params(output: str = "sin", period_s: float = mk.DEFAULT_PERIOD_S) -> mk.MatsuokaParams:
    """Defaults for an output function (u0 from ABLATION_U0), time-scaled so the period is period_s."""
    if output not in mk.OUTPUTS:
        raise mk.MatsuokaParamsError(f"output: {output!r} is not one of {', '.join(mk.OUTPUTS)}")
    p = mk.MatsuokaParams(output=output, u0=mk.ABLATION_U0[output])
    if output == "sin" and period_s == mk.DEFAULT_PERIOD_S:
        return p
    return with_period(p, period_s)
