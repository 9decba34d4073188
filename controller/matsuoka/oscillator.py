"""Seed B's modified Matsuoka/Kimura half-centre oscillator (SEED-NOTES 4.1-4.2), simulated by fixed-step RK4.

Model (one oscillator, state x = (u_f, v_f, u_e, v_e) on the last axis; f flexor, e extensor):

    tau  u_f' = -u_f - beta v_f - w f(u_e) + u0 + feed
    tau' v_f' = -v_f + f(u_f)
    tau  u_e' = -u_e - beta v_e - w f(u_f) + u0 - feed
    tau' v_e' = -v_e + f(u_e)
    output y  = f(u_f) - f(u_e)

tau = tau_s * time_scale and tau' = tau_prime_s * time_scale: the model is autonomous, so the period is exactly
proportional to `time_scale` (used to make the CPG period equal the planned gait cycle 2 Tc). `feed` is the
external drive (the ring coupling, controller.matsuoka.ring); it enters the flexor with + and the extensor with -.

Public API (all NumPy, vectorised over any leading axes of x):
    OUTPUTS                                  ("sin", "rectified_sin", "relu")
    MatsuokaParams(...)                      frozen; every default carries its reason (`choices()`)
    MatsuokaParamsError                      bad parameter, names the field
    output_fn(output) -> (f, f_prime)        elementwise functions
    derivatives(x, p, feed=0.0) -> dx/dt     same shape as x
    jacobian(x, p) -> (..., 4, 4)            analytic d(dx/dt)/dx (uncoupled)
    output(x, p) -> y;  output_rate(x, p, feed=0.0) -> dy/dt (exact, from the vector field)
    rk4(rhs, x0, dt_s, n_steps, record_every=1) -> (n_rec, *x0.shape)   generic fixed-step RK4, records x0 first
    network_rk4(p, x0 (n, 4), coupling (n, n) | None, dt_s, n_steps, record_every=1, backend="numba")
        -> (1 + n_steps // record_every, n, 4)   compiled RK4 of coupled oscillators (feed_i = sum_j c_ij y_j)
    simulate(p, x0, duration_s, dt_s=DEFAULT_DT_S, record_every=1, backend="numba") -> (t_s, x)
    advance(p, x0, duration_s, dt_s=DEFAULT_DT_S, backend="numba") -> x at the end
    random_states(n, seed, scale=1.0) -> (n, 4)   seeded random initial states
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

try:  # numba is a declared dependency; the NumPy path (backend="numpy") keeps working without it
    import numba
except ImportError:  # pragma: no cover
    numba = None

OUTPUTS = ("sin", "rectified_sin", "relu")
DEFAULT_PERIOD_S = 2.0
"""Target CPG period = planned gait cycle 2 Tc with H11's default Tc = 1.0 s."""
DEFAULT_DT_S = 2e-3
"""RK4 step. At the default time scale tau = 0.105 s, so dt/tau ~ 0.02; halving dt changes the period by < 1e-6
relative (checked in tests/test_matsuoka.py against a 0.5 ms run and scipy DOP853)."""

BASE_PERIOD_S = 0.94931768
"""Limit-cycle period of the default sin oscillator at time_scale = 1 (tau 0.05 s, tau' 0.6 s), measured with
`python -c "from controller.matsuoka.stability import find_limit_cycle as f; from controller.matsuoka.oscillator import *;
print(f(MatsuokaParams(time_scale=1.0), dt_s=2.5e-4).period_s)"` (0.949317677; 1 ms gives the same to 1e-10).
SEED-NOTES 4.2 quotes 0.95 s."""
DEFAULT_TIME_SCALE = DEFAULT_PERIOD_S / BASE_PERIOD_S

ABLATION_U0 = {"sin": 0.0, "rectified_sin": 1.0, "relu": 1.0}
"""Tonic input per output function. sin: u0 = 0 makes the origin the equilibrium, as the seed's proof states.
rectified_sin / relu: with u0 = 0 nothing drives the neurons (f = 0 for u <= 0, all inputs inhibitory), the state
decays to rest; u0 = 1 is the classic Matsuoka value and puts the equilibrium on the active branch."""


class MatsuokaParamsError(ValueError):
    """A Matsuoka parameter is not allowed; the message names the field, its value and what is allowed."""


def _reason(text: str) -> dict:
    return {"reason": text}


@dataclass(frozen=True)
class MatsuokaParams:
    """Parameters of one oscillator. Time constants are given at time_scale = 1 and multiplied by time_scale."""

    tau_s: float = field(default=0.05, metadata=_reason(
        "Taga 1991 hip value (SEED-NOTES 4.1 table); the seed's values were lost. tau << tau' gives the sharp, "
        "biological-looking switching the seed wants."))
    tau_prime_s: float = field(default=0.6, metadata=_reason(
        "Taga 1991 hip value; tau'/tau = 12 as in Matsuoka's classic set, so 1 + tau/tau' = 1.083 < w."))
    beta: float = field(default=2.5, metadata=_reason(
        "Self-inhibition of every public set in SEED-NOTES 4.1 (Taga, Matsuoka); w < 1 + beta = 3.5 keeps the "
        "anti-phase mode a focus/node rather than a saddle."))
    w: float = field(default=1.6, metadata=_reason(
        "Mutual inhibition; the seed's Theorem 2 names one parameter = 1.6, most likely w (SEED-NOTES 4.2). "
        "Inside the oscillation band 1 + tau/tau' < w < 1 + beta."))
    u0: float = field(default=0.0, metadata=_reason(
        "Tonic input; 0 so that (0,0,0,0) is the equilibrium, as the seed's proof states (SEED-NOTES 4.2)."))
    time_scale: float = field(default=DEFAULT_TIME_SCALE, metadata=_reason(
        "Multiplies tau and tau' so the limit-cycle period equals the planned gait cycle 2 Tc = 2.0 s "
        "(period is exactly proportional to it; BASE_PERIOD_S at 1)."))
    output: str = field(default="sin", metadata=_reason(
        "f(u) = sin u: the seed replaces max(0, u) by a sine (SEED-NOTES 4.2); 'rectified_sin' = max(0, sin u) "
        "and 'relu' = max(0, u) are ablations."))

    def __post_init__(self) -> None:
        for name in ("tau_s", "tau_prime_s", "beta", "w", "u0", "time_scale"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise MatsuokaParamsError(f"{name}: {value!r} is not a finite number")
        for name in ("tau_s", "tau_prime_s", "time_scale"):
            if getattr(self, name) <= 0:
                raise MatsuokaParamsError(f"{name}: {getattr(self, name)!r} must be > 0")
        if self.beta < 0:
            raise MatsuokaParamsError(f"beta: {self.beta!r} must be >= 0 (self-inhibition)")
        if self.output not in OUTPUTS:
            raise MatsuokaParamsError(f"output: {self.output!r} is not one of {', '.join(OUTPUTS)}")

    @property
    def tau_eff_s(self) -> float:
        """tau after time scaling (the value in the equations)."""
        return self.tau_s * self.time_scale

    @property
    def tau_prime_eff_s(self) -> float:
        """tau' after time scaling."""
        return self.tau_prime_s * self.time_scale

    def choices(self) -> dict[str, dict]:
        """{field: {"value", "reason"}} for reports (seedb --json)."""
        return {f.name: {"value": getattr(self, f.name), "reason": f.metadata.get("reason", "")} for f in fields(self)}


def output_fn(output: str) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """(f, f') for an output name; f' is the right-hand value 0 at a kink (the kink itself is handled by stability)."""
    if output == "sin":
        return np.sin, np.cos
    if output == "rectified_sin":
        return (lambda u: np.maximum(0.0, np.sin(u))), (lambda u: np.where(np.sin(u) > 0.0, np.cos(u), 0.0))
    if output == "relu":
        return (lambda u: np.maximum(0.0, u)), (lambda u: np.where(u > 0.0, 1.0, 0.0))
    raise MatsuokaParamsError(f"output: {output!r} is not one of {', '.join(OUTPUTS)}")


def derivatives(x: np.ndarray, p: MatsuokaParams, feed: np.ndarray | float = 0.0) -> np.ndarray:
    """dx/dt for states x (..., 4); feed broadcasts against x[..., 0]."""
    f, _ = output_fn(p.output)
    uf, vf, ue, ve = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    yf, ye = f(uf), f(ue)
    tau, taup = p.tau_eff_s, p.tau_prime_eff_s
    out = np.empty_like(x, dtype=float)
    out[..., 0] = (-uf - p.beta * vf - p.w * ye + p.u0 + feed) / tau
    out[..., 1] = (-vf + yf) / taup
    out[..., 2] = (-ue - p.beta * ve - p.w * yf + p.u0 - feed) / tau
    out[..., 3] = (-ve + ye) / taup
    return out


def jacobian(x: np.ndarray, p: MatsuokaParams) -> np.ndarray:
    """Analytic Jacobian d(dx/dt)/dx of the uncoupled oscillator at states x (..., 4) -> (..., 4, 4)."""
    _, fp = output_fn(p.output)
    x = np.asarray(x, dtype=float)
    kf, ke = fp(x[..., 0]), fp(x[..., 2])
    tau, taup = p.tau_eff_s, p.tau_prime_eff_s
    jac = np.zeros(x.shape[:-1] + (4, 4))
    jac[..., 0, 0] = -1.0 / tau
    jac[..., 0, 1] = -p.beta / tau
    jac[..., 0, 2] = -p.w * ke / tau
    jac[..., 1, 0] = kf / taup
    jac[..., 1, 1] = -1.0 / taup
    jac[..., 2, 0] = -p.w * kf / tau
    jac[..., 2, 2] = -1.0 / tau
    jac[..., 2, 3] = -p.beta / tau
    jac[..., 3, 2] = ke / taup
    jac[..., 3, 3] = -1.0 / taup
    return jac


def output(x: np.ndarray, p: MatsuokaParams) -> np.ndarray:
    """Joint output y = f(u_f) - f(u_e)."""
    f, _ = output_fn(p.output)
    return f(x[..., 0]) - f(x[..., 2])


def output_rate(x: np.ndarray, p: MatsuokaParams, feed: np.ndarray | float = 0.0) -> np.ndarray:
    """dy/dt = f'(u_f) u_f' - f'(u_e) u_e', exact from the vector field (no finite differences)."""
    _, fp = output_fn(p.output)
    dx = derivatives(x, p, feed)
    return fp(x[..., 0]) * dx[..., 0] - fp(x[..., 2]) * dx[..., 2]


def rk4(rhs: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, dt_s: float, n_steps: int,
        record_every: int = 1) -> np.ndarray:
    """Classic fixed-step RK4 of x' = rhs(x); returns x0 and every record_every-th state: (1 + n_steps//k, ...)."""
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ValueError(f"dt_s: {dt_s!r} must be a finite number > 0")
    if n_steps < 0 or record_every < 1:
        raise ValueError(f"n_steps {n_steps!r} must be >= 0 and record_every {record_every!r} >= 1")
    x = np.array(x0, dtype=float)
    out = np.empty((1 + n_steps // record_every,) + x.shape)
    out[0] = x
    h2, h6 = dt_s / 2.0, dt_s / 6.0
    for i in range(1, n_steps + 1):
        k1 = rhs(x)
        k2 = rhs(x + h2 * k1)
        k3 = rhs(x + h2 * k2)
        k4 = rhs(x + dt_s * k3)
        x = x + h6 * (k1 + 2.0 * (k2 + k3) + k4)
        if i % record_every == 0:
            out[i // record_every] = x
    return out


_F_CODE = {"sin": 0, "rectified_sin": 1, "relu": 2}


def _net_rhs(x, a, ext, tau, taup, beta, w, u0, code, y, out):
    n = x.shape[0]
    for i in range(n):
        uf, ue = x[i, 0], x[i, 2]
        if code == 0:
            yf, ye = math.sin(uf), math.sin(ue)
        elif code == 1:
            yf, ye = max(0.0, math.sin(uf)), max(0.0, math.sin(ue))
        else:
            yf, ye = max(0.0, uf), max(0.0, ue)
        y[i, 0] = yf
        y[i, 1] = ye
    for i in range(n):
        feed = ext[i]
        for j in range(n):
            if a[i, j] != 0.0:
                feed += a[i, j] * (y[j, 0] - y[j, 1])
        out[i, 0] = (-x[i, 0] - beta * x[i, 1] - w * y[i, 1] + u0 + feed) / tau
        out[i, 1] = (-x[i, 1] + y[i, 0]) / taup
        out[i, 2] = (-x[i, 2] - beta * x[i, 3] - w * y[i, 0] + u0 - feed) / tau
        out[i, 3] = (-x[i, 3] + y[i, 1]) / taup


def _net_rk4(x0, a, ext, tau, taup, beta, w, u0, code, h, n_steps, rec, out):
    n = x0.shape[0]
    x = x0.copy()
    tmp = np.empty_like(x)
    k1 = np.empty_like(x)
    k2 = np.empty_like(x)
    k3 = np.empty_like(x)
    k4 = np.empty_like(x)
    y = np.empty((n, 2))
    out[0] = x
    for s in range(1, n_steps + 1):
        _net_rhs(x, a, ext, tau, taup, beta, w, u0, code, y, k1)
        for i in range(n):
            for c in range(4):
                tmp[i, c] = x[i, c] + 0.5 * h * k1[i, c]
        _net_rhs(tmp, a, ext, tau, taup, beta, w, u0, code, y, k2)
        for i in range(n):
            for c in range(4):
                tmp[i, c] = x[i, c] + 0.5 * h * k2[i, c]
        _net_rhs(tmp, a, ext, tau, taup, beta, w, u0, code, y, k3)
        for i in range(n):
            for c in range(4):
                tmp[i, c] = x[i, c] + h * k3[i, c]
        _net_rhs(tmp, a, ext, tau, taup, beta, w, u0, code, y, k4)
        for i in range(n):
            for c in range(4):
                x[i, c] += h / 6.0 * (k1[i, c] + 2.0 * (k2[i, c] + k3[i, c]) + k4[i, c])
        if s % rec == 0:
            out[s // rec] = x


if numba is not None:
    _net_rhs = numba.njit(cache=True)(_net_rhs)
    _net_rk4_jit = numba.njit(cache=True)(_net_rk4)


def network_rk4(p: MatsuokaParams, x0: np.ndarray, coupling: np.ndarray | None, dt_s: float, n_steps: int,
                record_every: int = 1, backend: str = "numba", external: np.ndarray | None = None) -> np.ndarray:
    """RK4 of n oscillators x0 (n, 4) with feed_i = external_i + sum_j coupling[i, j] y_j (None: uncoupled, no
    external input). The feed drives the flexor up and the extensor down (push-pull): sensory feedback into
    the ring (Kimura's tonic stretch and vestibulospinal reflexes through the CPG) is an external feed.

    Returns (1 + n_steps // record_every, n, 4), x0 first. backend "numba" (compiled, cached) or "numpy"
    (controller.matsuoka.oscillator.rk4 on derivatives; the reference the tests compare against)."""
    x0 = np.ascontiguousarray(x0, dtype=float)
    if x0.ndim != 2 or x0.shape[1] != 4:
        raise ValueError(f"x0: shape {x0.shape} must be (n, 4)")
    n = x0.shape[0]
    a = np.zeros((n, n)) if coupling is None else np.ascontiguousarray(coupling, dtype=float)
    if a.shape != (n, n):
        raise ValueError(f"coupling: shape {a.shape} must be ({n}, {n})")
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ValueError(f"dt_s: {dt_s!r} must be a finite number > 0")
    if n_steps < 0 or record_every < 1:
        raise ValueError(f"n_steps {n_steps!r} must be >= 0 and record_every {record_every!r} >= 1")
    if backend not in ("numpy", "numba"):
        raise ValueError(f"backend: {backend!r} is not 'numba' or 'numpy'")
    ext = np.zeros(n) if external is None else np.ascontiguousarray(external, dtype=float)
    if ext.shape != (n,):
        raise ValueError(f"external: shape {ext.shape} must be ({n},)")
    if backend == "numpy" or numba is None:
        return rk4(lambda s: derivatives(s, p, ext + output(s, p) @ a.T), x0, dt_s, n_steps, record_every)
    out = np.empty((1 + n_steps // record_every, n, 4))
    _net_rk4_jit(x0, a, ext, p.tau_eff_s, p.tau_prime_eff_s, float(p.beta), float(p.w), float(p.u0),
                 _F_CODE[p.output], float(dt_s), int(n_steps), int(record_every), out)
    return out


def _check_times(duration_s: float, dt_s: float) -> None:
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s: {dt_s!r} must be a finite number > 0")
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s >= 0):
        raise ValueError(f"duration_s: {duration_s!r} must be a finite number >= 0")


def simulate(p: MatsuokaParams, x0: np.ndarray, duration_s: float, dt_s: float = DEFAULT_DT_S,
             record_every: int = 1, backend: str = "numba") -> tuple[np.ndarray, np.ndarray]:
    """Integrate uncoupled oscillators from x0 (..., 4) for duration_s: (t_s (n,), x (n, ..., 4))."""
    x0 = np.asarray(x0, dtype=float)
    if x0.shape[-1:] != (4,):
        raise ValueError(f"x0: shape {x0.shape} must end in 4 (u_f, v_f, u_e, v_e)")
    _check_times(duration_s, dt_s)
    n_steps = int(round(duration_s / dt_s))
    x = network_rk4(p, x0.reshape(-1, 4), None, dt_s, n_steps, record_every, backend)
    x = x.reshape((x.shape[0],) + x0.shape)
    t = np.arange(x.shape[0]) * dt_s * record_every
    return t, x


def advance(p: MatsuokaParams, x0: np.ndarray, duration_s: float, dt_s: float = DEFAULT_DT_S,
            backend: str = "numba") -> np.ndarray:
    """State after duration_s (RK4 at dt_s), nothing recorded on the way."""
    x0 = np.asarray(x0, dtype=float)
    _check_times(duration_s, dt_s)
    n_steps = int(round(duration_s / dt_s))
    if n_steps == 0:
        return x0.copy()
    return network_rk4(p, x0.reshape(-1, 4), None, dt_s, n_steps, n_steps, backend)[-1].reshape(x0.shape)


def random_states(n: int, seed: int, scale: float = 1.0) -> np.ndarray:
    """n seeded random initial states, each component uniform in [-scale, scale] (not all near the origin)."""
    return np.random.default_rng(seed).uniform(-scale, scale, size=(n, 4))
