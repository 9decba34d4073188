"""Population simulation of Integrate-and-Fire-with-Adaptation (IFA) networks (Russell et al. 2007).

Neuron i (seed A, SEED-NOTES 1.2), with an exponential synapse as the coupling [C]:

    v_i' = sum_j w_ji s_j + a_i - b_i v_i + g_i (d_i - v_i)
    if v_i > v_thresh_i:  v_i <- c_i, g_i <- g_i + ginc_i, s_i <- s_i + 1, spike time recorded
    g_i' = -g_i / tau_i                      (ginc = e/tau is the jump per spike)
    s_i' = -s_i / tau_s
    if (time since neuron i last fired) > t_reset_i:  g_i <- 0      (seed A's modification)

Integration [C]: exponential Euler on a fixed grid dt_s. Within a step the input current and g are held
at their start-of-step values, so v follows its exact exponential path towards
v_inf = (a + I + g d) / (b + g); the threshold crossing time is solved in closed form (a log), so spike
times are sub-step exact for that path. After a spike the rest of the step is integrated from c with the
incremented g. Coupling is charge-conserving: each step a neuron receives the exact step average of
every presynaptic trace, plus the charge a presynaptic spike delivered between its sub-step time and
the end of the previous step (so a spike's effect starts at most one step late, never lost). This keeps
1 ms steps close to the 0.1 ms reference (bench/bench_stages.py). At most one spike per neuron per step. All networks of a population share one topology (edge list) and are integrated
in one call, so one GA generation is one simulation.

Signature and array layout (P networks, N neurons, E edges; float64 unless noted):

    simulate(pop: Population, duration_s: float, dt_s: float = 1e-3, backend: str = "numba",
             max_rate_hz: float = 600.0) -> Spikes

    Population fields
      a, b, ginc, d, tau, v_thresh, c, t_reset, v0 : (P, N)   per-neuron parameters, SI units
                                                             (a, b, ginc in 1/s; tau, t_reset in s;
                                                              v, v_thresh, c, d dimensionless)
      pre, post : (E,) int64     edge j -> i is (pre=j, post=i), same for every network
      w         : (P, E)         weight of each edge (1/s per unit of s_pre); < 0 inhibits
      tau_s     : float          synaptic time constant, s (shared)
    Spikes fields
      times  : (P, N, K) spike times in s, NaN-padded, ascending; K = ceil(duration_s * max_rate_hz) + 1
      counts : (P, N) int64 number of spikes (may exceed K: then `overflow` is True for that neuron
               and only the first K times are stored)
      duration_s : float

Initial state: v = v0, g = 0, s = 0, time of last spike = 0.

`backend="numba"` (default, compiled, cached) and `backend="numpy"` (pure NumPy, vectorised over the
population and neurons, loops over time) run the same arithmetic and give the same spikes.
`Stepper` advances one network one tick at a time with the same arithmetic (for the real-time
controller).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

try:  # numba is a declared dependency; the numpy path keeps working without it
    import numba
except ImportError:  # pragma: no cover - exercised only on a broken install
    numba = None


@dataclass(frozen=True)
class IFADefaults:
    """Default neuron values and why (SEED-NOTES sections 1.2 and 9; [C] = our choice)."""

    v_thresh: float = 1.0    # [C] dimensionless units: threshold 1 (the surviving "1" of the seed's table)
    c: float = 0.0           # [C] reset value; not among the seed's genes, so fixed
    d: float = -1.0          # [C] adaptation reversal below the reset, so g slows tonic firing
    b: float = 1.0           # [C] 1/s membrane leak (slow leak: the neuron is nearly a perfect integrator)
    ginc: float = 0.05       # [C] 1/s jump of g per spike: weak adaptation for the tonic default
    tau: float = 0.5         # [C] s adaptation decay
    a: float = 130.0         # [C] 1/s tonic drive; with the values above the uncoupled neuron settles at
                             #     about 125 spikes/s (seed A, initial condition; claim A9, tested)
    t_reset: float = 0.5     # s, seed A: ~50 % of the walking period (0.5 s for 1 Hz)
    tau_s: float = 0.010     # [C] s exponential synapse (seed gives no coupling form)
    dt_s: float = 1e-3       # [C] 1 ms step for GA speed; 0.1 ms is the reference (docs/reproduction.md)


DEFAULTS = IFADefaults()
NEURON_FIELDS = ("a", "b", "ginc", "d", "tau", "v_thresh", "c", "t_reset", "v0")


@dataclass
class Population:
    """Parameters of P networks sharing one topology (see the module docstring for shapes)."""

    a: np.ndarray
    b: np.ndarray
    ginc: np.ndarray
    d: np.ndarray
    tau: np.ndarray
    v_thresh: np.ndarray
    c: np.ndarray
    t_reset: np.ndarray
    v0: np.ndarray
    pre: np.ndarray
    post: np.ndarray
    w: np.ndarray
    tau_s: float = DEFAULTS.tau_s

    def __post_init__(self) -> None:
        shape = np.shape(self.a)
        if len(shape) != 2:
            raise ValueError(f"Population.a must be 2-D (networks, neurons), got shape {shape}")
        for name in NEURON_FIELDS:
            arr = np.ascontiguousarray(np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), shape))
            setattr(self, name, arr)
        self.pre = np.ascontiguousarray(np.asarray(self.pre, dtype=np.int64).reshape(-1))
        self.post = np.ascontiguousarray(np.asarray(self.post, dtype=np.int64).reshape(-1))
        if self.pre.shape != self.post.shape:
            raise ValueError(f"Population.pre {self.pre.shape} and post {self.post.shape} differ")
        n_edges = self.pre.size
        self.w = np.ascontiguousarray(np.broadcast_to(np.asarray(self.w, dtype=np.float64), (shape[0], n_edges)))
        n = shape[1]
        for name in ("pre", "post"):
            idx = getattr(self, name)
            if idx.size and (idx.min() < 0 or idx.max() >= n):
                raise ValueError(f"Population.{name} has a neuron index outside 0..{n - 1}")
        for name in ("tau", "t_reset"):
            if np.any(~(getattr(self, name) > 0)):
                raise ValueError(f"Population.{name} must be > 0 and finite")
        if not self.tau_s > 0:
            raise ValueError(f"Population.tau_s must be > 0, got {self.tau_s}")

    @property
    def n_networks(self) -> int:
        return self.a.shape[0]

    @property
    def n_neurons(self) -> int:
        return self.a.shape[1]

    def take(self, rows) -> "Population":
        """The networks `rows` (an index or index array) as a new population."""
        rows = np.atleast_1d(np.asarray(rows))
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in NEURON_FIELDS + ("w",):
            kw[name] = kw[name][rows]
        return Population(**kw)


@dataclass
class Spikes:
    """Recorded spike times of a population (see the module docstring)."""

    times: np.ndarray
    counts: np.ndarray
    duration_s: float
    overflow: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.overflow = self.counts > self.times.shape[2]

    def train(self, net: int, neuron: int) -> np.ndarray:
        """Spike times (s) of one neuron of one network, ascending."""
        k = min(int(self.counts[net, neuron]), self.times.shape[2])
        return self.times[net, neuron, :k].copy()


def _in_edges(pre: np.ndarray, post: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR layout of the incoming edges of each neuron: (start offsets (n+1,), edge order)."""
    order = np.argsort(post, kind="stable").astype(np.int64)
    starts = np.zeros(n + 1, dtype=np.int64)
    np.add.at(starts, post + 1, 1)
    return np.cumsum(starts).astype(np.int64), order


def _step_neuron(v, g, t_last, I, a, b, ginc, d, vth, c, t_reset, dec_g, tau, dt, t):
    """One exponential-Euler step of one neuron (scalar arithmetic shared by all paths).

    Returns (v, g, t_last, spike_time or -1.0, remaining_s after the spike)."""
    if t - t_last > t_reset:
        g = 0.0
    k = b + g
    drive = a + I + g * d
    spike_t = -1.0
    rem = 0.0
    if v >= vth:
        delta = 0.0
        fired = True
    else:
        if k > 1e-12:
            v_inf = drive / k
            v_new = v_inf + (v - v_inf) * math.exp(-k * dt)
        else:
            v_inf = math.inf
            v_new = v + drive * dt
        fired = v_new > vth
        if fired:
            if k > 1e-12:
                delta = math.log((v - v_inf) / (vth - v_inf)) / k
            else:
                delta = (vth - v) / drive
            if delta < 0.0:
                delta = 0.0
            elif delta > dt:
                delta = dt
        else:
            v = v_new
            g = g * dec_g
    if fired:
        spike_t = t + delta
        rem = dt - delta
        g = g * math.exp(-delta / tau) + ginc
        k2 = b + g
        if k2 > 1e-12:
            v_inf2 = (a + I + g * d) / k2
            v = v_inf2 + (c - v_inf2) * math.exp(-k2 * rem)
        else:
            v = c + (a + I + g * d) * rem
        g = g * math.exp(-rem / tau)
        t_last = spike_t
    return v, g, t_last, spike_t, rem


def _loop(a, b, ginc, d, tau, vth, c, t_reset, v0, w, starts, order, pre, n_steps, dt, tau_s, times, counts):
    """Reference loop over networks, steps and neurons (compiled by numba); fills times and counts in place."""
    P, N = a.shape
    K = times.shape[2]
    dec_s = math.exp(-dt / tau_s)
    f_avg = tau_s / dt * (1.0 - dec_s)
    v = np.empty(N)
    g = np.empty(N)
    t_last = np.empty(N)
    s = np.empty(N)
    eff = np.empty(N)
    eff_new = np.empty(N)
    dec_g = np.empty(N)
    for p in range(P):
        for i in range(N):
            v[i] = v0[p, i]
            g[i] = 0.0
            t_last[i] = 0.0
            s[i] = 0.0
            eff[i] = 0.0
            dec_g[i] = math.exp(-dt / tau[p, i])
        for stp in range(n_steps):
            t = stp * dt
            for i in range(N):
                I = 0.0
                for q in range(starts[i], starts[i + 1]):
                    e = order[q]
                    I += w[p, e] * eff[pre[e]]
                vi, gi, tli, st, rem = _STEP(v[i], g[i], t_last[i], I, a[p, i], b[p, i], ginc[p, i], d[p, i],
                                             vth[p, i], c[p, i], t_reset[p, i], dec_g[i], tau[p, i], dt, t)
                v[i] = vi
                g[i] = gi
                t_last[i] = tli
                sn = s[i] * dec_s
                q = 0.0
                if st >= 0.0:
                    sn += math.exp(-rem / tau_s)
                    q = tau_s * (1.0 - math.exp(-rem / tau_s))
                    n = counts[p, i]
                    if n < K:
                        times[p, i, n] = st
                    counts[p, i] = n + 1
                s[i] = sn
                eff_new[i] = sn * f_avg + q / dt
            for i in range(N):
                eff[i] = eff_new[i]


if numba is not None:
    _STEP = numba.njit(cache=True)(_step_neuron)
    _LOOP = numba.njit(cache=True)(_loop)
else:  # pragma: no cover
    _STEP = _step_neuron
    _LOOP = None


def _simulate_numpy(pop: Population, n_steps: int, dt: float, times: np.ndarray, counts: np.ndarray) -> None:
    """Vectorised over networks and neurons; the same arithmetic as _step_neuron, element-wise."""
    P, N = pop.a.shape
    K = times.shape[2]
    a, b, ginc, d, tau, vth, c, t_reset = pop.a, pop.b, pop.ginc, pop.d, pop.tau, pop.v_thresh, pop.c, pop.t_reset
    v = pop.v0.copy()
    g = np.zeros((P, N))
    t_last = np.zeros((P, N))
    s = np.zeros((P, N))
    dec_g = np.exp(-dt / tau)
    dec_s = math.exp(-dt / pop.tau_s)
    f_avg = pop.tau_s / dt * (1.0 - dec_s)
    eff = np.zeros((P, N))
    edge_order = np.argsort(pop.post, kind="stable")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for stp in range(n_steps):
            t = stp * dt
            I = np.zeros((P, N))
            # Same summation order as the loop: incoming edges of each neuron in edge-index order.
            for e in edge_order:
                I[:, pop.post[e]] += pop.w[:, e] * eff[:, pop.pre[e]]
            g = np.where(t - t_last > t_reset, 0.0, g)
            k = b + g
            drive = a + I + g * d
            pos = k > 1e-12
            v_inf = np.where(pos, drive / k, np.inf)
            v_new = np.where(pos, v_inf + (v - v_inf) * np.exp(-k * dt), v + drive * dt)
            already = v >= vth
            fired = already | (v_new > vth)
            delta = np.where(pos, np.log((v - v_inf) / (vth - v_inf)) / k, (vth - v) / drive)
            delta = np.where(already, 0.0, np.clip(delta, 0.0, dt))
            delta = np.where(fired, delta, 0.0)
            rem = np.where(fired, dt - delta, 0.0)
            g_f = g * np.exp(-delta / tau) + ginc
            k2 = b + g_f
            pos2 = k2 > 1e-12
            v_inf2 = np.where(pos2, (a + I + g_f * d) / k2, 0.0)
            v_f = np.where(pos2, v_inf2 + (c - v_inf2) * np.exp(-k2 * rem), c + (a + I + g_f * d) * rem)
            v = np.where(fired, v_f, v_new)
            g = np.where(fired, g_f * np.exp(-rem / tau), g * dec_g)
            t_last = np.where(fired, t + delta, t_last)
            s = s * dec_s + np.where(fired, np.exp(-rem / pop.tau_s), 0.0)
            q = np.where(fired, pop.tau_s * (1.0 - np.exp(-rem / pop.tau_s)), 0.0)
            eff = s * f_avg + q / dt
            if fired.any():
                pn, pi = np.nonzero(fired)
                n = counts[pn, pi]
                ok = n < K
                times[pn[ok], pi[ok], n[ok]] = t + delta[pn[ok], pi[ok]]
                counts[pn, pi] = n + 1


def simulate(pop: Population, duration_s: float, dt_s: float = DEFAULTS.dt_s, backend: str = "numba",
             max_rate_hz: float = 600.0) -> Spikes:
    """Integrate every network of `pop` for `duration_s` and return all spike times (see module docstring)."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be > 0 and finite, got {duration_s}")
    if not (math.isfinite(dt_s) and 0 < dt_s <= 0.01):
        raise ValueError(f"dt_s must be in (0, 0.01] s, got {dt_s}")
    n_steps = int(round(duration_s / dt_s))
    K = int(math.ceil(duration_s * max_rate_hz)) + 1
    P, N = pop.a.shape
    times = np.full((P, N, K), np.nan)
    counts = np.zeros((P, N), dtype=np.int64)
    if backend == "numba" and numba is not None:
        starts, order = _in_edges(pop.pre, pop.post, N)
        _LOOP(pop.a, pop.b, pop.ginc, pop.d, pop.tau, pop.v_thresh, pop.c, pop.t_reset, pop.v0, pop.w,
                    starts, order, pop.pre, n_steps, dt_s, pop.tau_s, times, counts)
    elif backend in ("numpy", "numba"):
        _simulate_numpy(pop, n_steps, dt_s, times, counts)
    else:
        raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    return Spikes(times=times, counts=counts, duration_s=n_steps * dt_s)


class Stepper:
    """One network advanced one tick at a time; the same spikes as simulate() for that network.

    `step()` advances dt_s and returns the indices of the neurons that fired in that tick together with
    their exact spike times."""

    def __init__(self, pop: Population, dt_s: float = DEFAULTS.dt_s) -> None:
        if pop.n_networks != 1:
            raise ValueError(f"Stepper takes one network, got {pop.n_networks}")
        if not (math.isfinite(dt_s) and 0 < dt_s <= 0.01):
            raise ValueError(f"dt_s must be in (0, 0.01] s, got {dt_s}")
        self.pop = pop
        self.dt_s = float(dt_s)
        n = pop.n_neurons
        self._p = {name: getattr(pop, name)[0].tolist() for name in NEURON_FIELDS}
        self._w = pop.w[0].tolist()
        self._pre = pop.pre.tolist()
        starts, order = _in_edges(pop.pre, pop.post, n)
        self._in = [order[starts[i]:starts[i + 1]].tolist() for i in range(n)]
        self.v = list(self._p["v0"])
        self.g = [0.0] * n
        self.t_last = [0.0] * n
        self.s = [0.0] * n
        self._dec_g = [math.exp(-self.dt_s / tau) for tau in self._p["tau"]]
        self._dec_s = math.exp(-self.dt_s / pop.tau_s)
        self._f_avg = pop.tau_s / self.dt_s * (1.0 - self._dec_s)
        self.eff = [0.0] * n
        self.n_steps = 0

    @property
    def t_s(self) -> float:
        """Time at the start of the next step."""
        return self.n_steps * self.dt_s

    def step(self) -> list[tuple[int, float]]:
        """Advance one tick; return [(neuron index, spike time s), ...] for the spikes in this tick."""
        p, dt, t = self._p, self.dt_s, self.n_steps * self.dt_s
        out = []
        eff_new = [0.0] * len(self.v)
        for i in range(len(self.v)):
            I = 0.0
            for e in self._in[i]:
                I += self._w[e] * self.eff[self._pre[e]]
            v, g, tl, st, rem = _step_neuron(self.v[i], self.g[i], self.t_last[i], I, p["a"][i], p["b"][i],
                                             p["ginc"][i], p["d"][i], p["v_thresh"][i], p["c"][i], p["t_reset"][i],
                                             self._dec_g[i], p["tau"][i], dt, t)
            self.v[i], self.g[i], self.t_last[i] = v, g, tl
            sn = self.s[i] * self._dec_s
            q = 0.0
            if st >= 0.0:
                sn += math.exp(-rem / self.pop.tau_s)
                q = self.pop.tau_s * (1.0 - math.exp(-rem / self.pop.tau_s))
                out.append((i, st))
            self.s[i] = sn
            eff_new[i] = sn * self._f_avg + q / dt
        self.eff = eff_new
        self.n_steps += 1
        return out
