"""Population simulation of Integrate-and-Fire-with-Adaptation (IFA) networks (Russell et al. 2007).

Neuron i (seed A, SEED-NOTES 1.2), with an exponential synapse as the coupling [C]:

    v_i' = sum_j w_ji s_j + a_i - b_i v_i + g_i (d_i - v_i)
    if v_i > v_thresh_i:  v_i <- c_i, g_i <- g_i + ginc_i, s_i <- s_i + 1, spike time recorded
    g_i' = -g_i / tau_i                      (ginc = e/tau is the jump per spike)
    s_i' = -s_i / tau_s
    if (time since neuron i last fired) > t_reset_i:  g_i <- 0      (seed A's modification)

Integration [C]: fixed grid dt_s, event-driven inside each step. Over a step the input current of each
neuron is the exact step average of its presynaptic traces and g is held, so v follows a closed-form
exponential path towards v_inf = (a + I + g d) / (b + g). All neurons advance together to the earliest
threshold crossing (solved in closed form, so spike times are sub-step exact for that path); that neuron
fires, its targets' inputs rise at once for the rest of the step (by w times the mean of the new synaptic
kernel over the remainder), and the search repeats until the step ends. So a spike acts within the step
it happens in, as in continuous time. At most one spike per neuron per step. With this, 1 ms steps stay
close to the 0.1 ms reference (tests/test_ifa.py, bench/bench_stages.py). All networks of a population
share one topology (edge list) and are integrated in one call, so one GA generation is one simulation.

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
    simulate() keeps the times compactly (flat, per network and neuron) and builds the dense `times` on
    first access; train() reads the compact store, so a caller that only needs trains never pays for it.

Initial state: v = v0, g = 0, s = 0, time of last spike = 0.

`backend="numba"` (default, compiled, cached) and `backend="numpy"` (pure NumPy, vectorised over the
population and neurons, loops over time) run the same arithmetic and give the same spikes.
`Stepper` advances one network one tick at a time through the same compiled per-network step (for the
real-time controller), so it gives the same spikes as simulate().
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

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


class Spikes:
    """Recorded spike times of a population (see the module docstring).

    Built either from the dense NaN-padded `times` (P, N, K), or compactly by simulate(): `flat` holds the
    stored times of network p, neuron i at flat[starts[p, i] : starts[p, i] + min(counts[p, i], k)], and
    the dense `times` is built on first access (most callers only need train())."""

    def __init__(self, times: np.ndarray | None = None, counts: np.ndarray | None = None, duration_s: float = 0.0,
                 *, flat: np.ndarray | None = None, starts: np.ndarray | None = None, k: int | None = None) -> None:
        self.counts = np.asarray(counts)
        self.duration_s = duration_s
        self._times = times
        if times is not None:
            k = times.shape[2]
        self._k = int(k)
        self._flat = flat
        self._starts = starts
        self.overflow = self.counts > self._k

    @property
    def times(self) -> np.ndarray:
        """(P, N, K) spike times, NaN-padded, ascending."""
        if self._times is None:
            P, N = self.counts.shape
            times = np.full((P, N, self._k), np.nan)
            stored = np.minimum(self.counts, self._k)
            rows = np.repeat(np.arange(P * N), stored.reshape(-1))
            cols = np.arange(rows.size) - np.repeat(np.cumsum(stored.reshape(-1)) - stored.reshape(-1),
                                                     stored.reshape(-1))
            times.reshape(P * N, self._k)[rows, cols] = self._flat[:rows.size]
            self._times = times
        return self._times

    def train(self, net: int, neuron: int) -> np.ndarray:
        """Spike times (s) of one neuron of one network, ascending."""
        k = min(int(self.counts[net, neuron]), self._k)
        if self._times is None:
            s0 = int(self._starts[net, neuron])
            return self._flat[s0:s0 + k].copy()
        return self._times[net, neuron, :k].copy()


def _csr(key: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR layout of edges grouped by `key` (pre or post index): (start offsets (n+1,), edge order)."""
    order = np.argsort(key, kind="stable").astype(np.int64)
    starts = np.zeros(n + 1, dtype=np.int64)
    np.add.at(starts, key + 1, 1)
    return np.cumsum(starts).astype(np.int64), order


def _net_steps(p, n0, n_steps, v, g, t_last, s, eff, I, vend, fired, rem, a, b, ginc, d, vth, c, t_reset, tau,
               dec_g, w, pre, post, in_starts, in_order, out_starts, out_order, dt, tau_s, dec_s, f_avg, times, counts,
               pt):
    """Advance network p by steps n0 .. n0 + n_steps - 1, event by event; spike times go to times[pt]/counts[pt].

    Within a step the input of each neuron is held at the step average of its presynaptic traces;
    neurons advance together to the earliest threshold crossing (closed form), that neuron fires
    (v <- c, g += ginc), its targets' inputs rise for the rest of the step by w times the mean of the new
    synaptic kernel over that remainder, and the search repeats until the step ends. At most one spike
    per neuron per step. Parameter arrays are (networks, neurons), w is (networks, edges), both read at
    row p; state arrays (v, g, t_last, s, eff) are this network's, 1-D, updated in place.

    Work saved without changing a single result bit: the end-of-step projection vend is computed only for
    a neuron whose rigorous upper bound (v for a falling path, v + (v_inf - v) k R for a rising one, with a
    margin far above rounding) can reach the threshold, or when the step ends; equal arguments of exp()
    (neurons with g = 0 share k = b; neurons share tau) reuse the last value; g = 0 stays 0 unscaled."""
    N = v.shape[0]
    K = times.shape[2]
    for stp in range(n0, n0 + n_steps):
        t = stp * dt
        for i in range(N):
            acc = 0.0
            for q in range(in_starts[i], in_starts[i + 1]):
                e = in_order[q]
                acc += w[p, e] * eff[pre[e]]
            I[i] = acc
            fired[i] = False
            rem[i] = 0.0
            if t - t_last[i] > t_reset[p, i]:
                g[i] = 0.0
        t_loc = 0.0
        for _ in range(N + 1):
            R = dt - t_loc
            best = math.inf
            j = -1
            k_m = math.nan
            e_m = 1.0
            for i in range(N):
                vend[i] = math.nan
                if fired[i]:
                    continue
                vi = v[i]
                k = b[p, i] + g[i]
                drive = a[p, i] + I[i] + g[i] * d[p, i]
                if vi >= vth[p, i]:
                    delta = 0.0
                else:
                    if k > 1e-12:
                        v_inf = drive / k
                        margin = 1e-12 * (abs(vi) + abs(v_inf) + 1.0)
                        ub = vi if v_inf <= vi else vi + (v_inf - vi) * (k * R)
                        if ub < vth[p, i] - margin:
                            continue
                        if k != k_m:
                            k_m = k
                            e_m = math.exp(-k * R)
                        ve = v_inf + (vi - v_inf) * e_m
                    else:
                        ve = vi + drive * R
                    vend[i] = ve
                    if ve > vth[p, i]:
                        if k > 1e-12:
                            delta = math.log((vi - v_inf) / (vth[p, i] - v_inf)) / k
                        else:
                            delta = (vth[p, i] - vi) / drive
                        if delta < 0.0:
                            delta = 0.0
                        elif delta > R:
                            delta = R
                    else:
                        continue
                if delta < best:
                    best = delta
                    j = i
            if j < 0:  # no (further) spike in this step: finish it
                tau_m = math.nan
                eg = 1.0
                for i in range(N):
                    ve = vend[i]
                    if ve != ve:  # not computed above (or NaN state: recomputed, same value)
                        k = b[p, i] + g[i]
                        drive = a[p, i] + I[i] + g[i] * d[p, i]
                        if k > 1e-12:
                            v_inf = drive / k
                            if k != k_m:
                                k_m = k
                                e_m = math.exp(-k * R)
                            ve = v_inf + (v[i] - v_inf) * e_m
                        else:
                            ve = v[i] + drive * R
                    v[i] = ve
                    if g[i] != 0.0:
                        if R == dt:
                            g[i] = g[i] * dec_g[i]
                        else:
                            if tau[p, i] != tau_m:
                                tau_m = tau[p, i]
                                eg = math.exp(-R / tau_m)
                            g[i] = g[i] * eg
                break
            k_m = math.nan
            tau_m = math.nan
            eg = 1.0
            for i in range(N):  # everybody to the crossing time
                k = b[p, i] + g[i]
                drive = a[p, i] + I[i] + g[i] * d[p, i]
                if k > 1e-12:
                    v_inf = drive / k
                    if best == 0.0:
                        e_m = 1.0  # exp(-0) exactly; k_m stays nan
                    elif k != k_m:
                        k_m = k
                        e_m = math.exp(-k * best)
                    v[i] = v_inf + (v[i] - v_inf) * e_m
                else:
                    v[i] = v[i] + drive * best
                if g[i] != 0.0 and best != 0.0:
                    if tau[p, i] != tau_m:
                        tau_m = tau[p, i]
                        eg = math.exp(-best / tau_m)
                    g[i] = g[i] * eg
            t_loc = t_loc + best
            fired[j] = True
            rem[j] = dt - t_loc
            v[j] = c[p, j]
            g[j] = g[j] + ginc[p, j]
            t_last[j] = t + t_loc
            n = counts[pt, j]
            if n < K:
                times[pt, j, n] = t + t_loc
            counts[pt, j] = n + 1
            if rem[j] > 0.0:
                h = tau_s / rem[j] * (1.0 - math.exp(-rem[j] / tau_s))
                for q in range(out_starts[j], out_starts[j + 1]):
                    e = out_order[q]
                    I[post[e]] += w[p, e] * h
        for i in range(N):
            sn = s[i] * dec_s
            if fired[i]:
                sn += math.exp(-rem[i] / tau_s)
            s[i] = sn
            eff[i] = sn * f_avg


def _loop(a, b, ginc, d, tau, vth, c, t_reset, v0, w, pre, post, in_starts, in_order, out_starts, out_order,
          n_steps, dt, tau_s, K, counts, starts):
    """All networks, all steps (compiled by numba); fills counts and starts in place and returns the flat
    store of spike times (network by network, neuron by neuron, at most K per neuron; see Spikes)."""
    P, N = a.shape
    dec_s = math.exp(-dt / tau_s)
    f_avg = tau_s / dt * (1.0 - dec_s)
    v = np.empty(N)
    g = np.empty(N)
    t_last = np.empty(N)
    s = np.empty(N)
    eff = np.empty(N)
    I = np.empty(N)
    vend = np.empty(N)
    fired = np.zeros(N, dtype=np.bool_)
    rem = np.empty(N)
    dec_g = np.empty(N)
    times1 = np.empty((1, N, K))      # one network's spikes, copied to flat after it
    counts1 = np.zeros((1, N), dtype=np.int64)
    flat = np.empty(max(1024, P * N * 16))
    used = 0
    for p in range(P):
        for i in range(N):
            v[i] = v0[p, i]
            g[i] = 0.0
            t_last[i] = 0.0
            s[i] = 0.0
            eff[i] = 0.0
            dec_g[i] = math.exp(-dt / tau[p, i])
            counts1[0, i] = 0
        _NET_STEPS(p, 0, n_steps, v, g, t_last, s, eff, I, vend, fired, rem, a, b, ginc, d, vth, c, t_reset, tau,
                   dec_g, w, pre, post, in_starts, in_order, out_starts, out_order, dt, tau_s, dec_s, f_avg, times1,
                   counts1, 0)
        need = 0
        for i in range(N):
            need += min(counts1[0, i], K)
        if used + need > flat.size:
            grown = np.empty(max(2 * flat.size, used + need))
            grown[:used] = flat[:used]
            flat = grown
        for i in range(N):
            counts[p, i] = counts1[0, i]
            starts[p, i] = used
            for q in range(min(counts1[0, i], K)):
                flat[used] = times1[0, i, q]
                used += 1
    return flat[:used]


if numba is not None:
    _NET_STEPS = numba.njit(cache=True)(_net_steps)
    _LOOP = numba.njit(cache=True)(_loop)
else:  # pragma: no cover
    _NET_STEPS = _net_steps
    _LOOP = None


def _simulate_numpy(pop: Population, n_steps: int, dt: float, times: np.ndarray, counts: np.ndarray) -> None:
    """Vectorised over networks and neurons; the same event-by-event arithmetic as _net_step."""
    P, N = pop.a.shape
    K = times.shape[2]
    a, b, ginc, d, tau, vth, c, t_reset = pop.a, pop.b, pop.ginc, pop.d, pop.tau, pop.v_thresh, pop.c, pop.t_reset
    tau_s = pop.tau_s
    v = pop.v0.copy()
    g = np.zeros((P, N))
    t_last = np.zeros((P, N))
    s = np.zeros((P, N))
    eff = np.zeros((P, N))
    dec_g = np.exp(-dt / tau)
    dec_s = math.exp(-dt / tau_s)
    f_avg = tau_s / dt * (1.0 - dec_s)
    in_order = np.argsort(pop.post, kind="stable")
    out_order = np.argsort(pop.pre, kind="stable")
    rows = np.arange(P)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for stp in range(n_steps):
            t = stp * dt
            I = np.zeros((P, N))
            for e in in_order:
                I[:, pop.post[e]] += pop.w[:, e] * eff[:, pop.pre[e]]
            g = np.where(t - t_last > t_reset, 0.0, g)
            fired = np.zeros((P, N), dtype=bool)
            rem = np.zeros((P, N))
            t_loc = np.zeros(P)
            active = np.ones(P, dtype=bool)
            for _ in range(N + 1):
                R = (dt - t_loc)[:, None]
                k = b + g
                drive = a + I + g * d
                pos = k > 1e-12
                v_inf = np.where(pos, drive / k, np.inf)
                vend = np.where(pos, v_inf + (v - v_inf) * np.exp(-k * R), v + drive * R)
                now = v >= vth
                delta = np.where(pos, np.log((v - v_inf) / (vth - v_inf)) / k, (vth - v) / drive)
                delta = np.where(now, 0.0, np.minimum(np.maximum(delta, 0.0), R))
                cand = (~fired) & (now | (vend > vth)) & active[:, None]
                delta = np.where(cand, delta, np.inf)
                j = np.argmin(delta, axis=1)
                best = delta[rows, j]
                has = np.isfinite(best)
                fin = active & ~has
                if fin.any():
                    gd = np.where(R == dt, dec_g, np.exp(-R / tau))
                    v = np.where(fin[:, None], vend, v)
                    g = np.where(fin[:, None], g * gd, g)
                active = active & has
                if not active.any():
                    break
                bl = np.where(active, best, 0.0)[:, None]
                v_adv = np.where(pos, v_inf + (v - v_inf) * np.exp(-k * bl), v + drive * bl)
                v = np.where(active[:, None], v_adv, v)
                g = np.where(active[:, None], g * np.exp(-bl / tau), g)
                t_loc = np.where(active, t_loc + best, t_loc)
                pa = np.nonzero(active)[0]
                jj = j[pa]
                fired[pa, jj] = True
                rem[pa, jj] = dt - t_loc[pa]
                v[pa, jj] = c[pa, jj]
                g[pa, jj] = g[pa, jj] + ginc[pa, jj]
                t_last[pa, jj] = t + t_loc[pa]
                n = counts[pa, jj]
                ok = n < K
                times[pa[ok], jj[ok], n[ok]] = t + t_loc[pa[ok]]
                counts[pa, jj] = n + 1
                new = np.zeros((P, N), dtype=bool)
                new[pa, jj] = True
                r_new = rem[rows, j]
                h = np.where(r_new > 0.0, tau_s / r_new * (1.0 - np.exp(-r_new / tau_s)), 0.0)
                for e in out_order:
                    m = new[:, pop.pre[e]] & (r_new > 0.0)
                    if m.any():
                        I[m, pop.post[e]] += pop.w[m, e] * h[m]
            s = s * dec_s + np.where(fired, np.exp(-rem / tau_s), 0.0)
            eff = s * f_avg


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
    counts = np.zeros((P, N), dtype=np.int64)
    if backend == "numba" and numba is not None:
        in_starts, in_order = _csr(pop.post, N)
        out_starts, out_order = _csr(pop.pre, N)
        starts = np.zeros((P, N), dtype=np.int64)
        flat = _LOOP(pop.a, pop.b, pop.ginc, pop.d, pop.tau, pop.v_thresh, pop.c, pop.t_reset, pop.v0, pop.w,
                     pop.pre, pop.post, in_starts, in_order, out_starts, out_order, n_steps, dt_s, pop.tau_s, K,
                     counts, starts)
        return Spikes(counts=counts, duration_s=n_steps * dt_s, flat=flat, starts=starts, k=K)
    if backend in ("numpy", "numba"):
        times = np.full((P, N, K), np.nan)
        _simulate_numpy(pop, n_steps, dt_s, times, counts)
        return Spikes(times=times, counts=counts, duration_s=n_steps * dt_s)
    raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")


class Stepper:
    """One network advanced one tick at a time; the same spikes as simulate() for that network
    (it runs the same compiled per-network step)."""

    def __init__(self, pop: Population, dt_s: float = DEFAULTS.dt_s) -> None:
        if pop.n_networks != 1:
            raise ValueError(f"Stepper takes one network, got {pop.n_networks}")
        if not (math.isfinite(dt_s) and 0 < dt_s <= 0.01):
            raise ValueError(f"dt_s must be in (0, 0.01] s, got {dt_s}")
        self.pop = pop
        self.dt_s = float(dt_s)
        n = pop.n_neurons
        self._p = [getattr(pop, name) for name in ("a", "b", "ginc", "d", "v_thresh", "c", "t_reset", "tau")]
        self._w = pop.w
        self._in = _csr(pop.post, n)
        self._out = _csr(pop.pre, n)
        self.v = pop.v0[0].copy()
        self.g = np.zeros(n)
        self.t_last = np.zeros(n)
        self.s = np.zeros(n)
        self.eff = np.zeros(n)
        self._scratch = (np.empty(n), np.empty(n), np.zeros(n, dtype=np.bool_), np.empty(n))
        self._times = np.full((1, n, 1), np.nan)
        self._counts = np.zeros((1, n), dtype=np.int64)
        self._dec_g = np.exp(-self.dt_s / pop.tau[0])
        self._dec_s = math.exp(-self.dt_s / pop.tau_s)
        self._f_avg = pop.tau_s / self.dt_s * (1.0 - self._dec_s)
        self.n_steps = 0

    @property
    def t_s(self) -> float:
        """Time at the start of the next step."""
        return self.n_steps * self.dt_s

    def step(self) -> list[tuple[int, float]]:
        """Advance one tick; return [(neuron index, spike time s), ...] for the spikes in this tick."""
        I, vend, fired, rem = self._scratch
        a, b, ginc, d, vth, c, t_reset, tau = self._p
        self._counts[:] = 0
        _NET_STEPS(0, self.n_steps, 1, self.v, self.g, self.t_last, self.s, self.eff, I, vend, fired, rem, a, b, ginc,
                   d, vth, c, t_reset, tau, self._dec_g, self._w, self.pop.pre, self.pop.post, self._in[0], self._in[1],
                   self._out[0], self._out[1], self.dt_s, self.pop.tau_s, self._dec_s, self._f_avg, self._times,
                   self._counts, 0)
        self.n_steps += 1
        return [(int(i), float(self._times[0, i, 0])) for i in np.nonzero(self._counts[0])[0]]
