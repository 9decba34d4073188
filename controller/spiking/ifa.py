"""Population simulation of Integrate-and-Fire-with-Adaptation (IFA) networks (Russell et al. 2007).

Neuron i (seed A, SEED-NOTES 1.2), with an exponential synapse as the coupling [C]:

    v_i' = sum_j w_ji s_j + a_i - b_i v_i + g_i (d_i - v_i)      (except while refractory: v_i = c_i)
    if v_i > v_thresh_i:  v_i <- c_i, g_i <- g_i + ginc_i, s_i <- s_i + 1, spike time recorded,
                          and v_i is held at c_i for t_ref_i (absolute refractory period [C])
    g_i' = -g_i / tau_i                      (ginc = e/tau is the jump per spike)
    s_i' = -s_i / tau_s
    if (time since neuron i last fired) > t_reset_i:  g_i <- 0      (seed A's modification)

Integration [C]: fixed grid dt_s, event-driven inside each step. Over a step the input current of each
neuron is the exact step average of its presynaptic traces, and each neuron's g is held at its value at
the step's start (plus ginc from its own spike on), so v follows a closed-form exponential path towards
v_inf = (a + I + g d) / (b + g). Each neuron's end-of-step value on that path tells whether it crosses
threshold in the step; the crossings (solved in closed form, so spike times are sub-step exact) are taken
in time order: the neuron fires, its path restarts from c, and its targets' inputs rise at once for the
rest of the step (by w times the mean of the new synaptic kernel over the remainder), which moves their
end-of-step values and crossings (superposition on their held paths). So a spike acts within the step it
happens in, as in continuous time, and a neuron's path depends only on its own inputs. A refractory
neuron's path starts where its refractory period ends (inside a step if need be), and input arriving before
then does not move it. At most one spike per neuron per step: with dt <= t_ref that is the model's own
limit (1 / t_ref), not the integrator's. g itself decays exactly (its jump from a spike decayed over the rest
of the step).
With this, 1 ms steps stay close to the 0.1 ms reference (tests/test_ifa.py, bench/bench_stages.py). All
networks of a population share one topology (edge list) and are integrated in one call, so one GA
generation is one simulation.

Signature and array layout (P networks, N neurons, E edges; float64 unless noted):

    simulate(pop: Population, duration_s: float, dt_s: float = 1e-3, backend: str = "numba",
             max_rate_hz: float = 600.0) -> Spikes

    Population fields
      a, b, ginc, d, tau, v_thresh, c, t_reset, v0, t_ref : (P, N)   per-neuron parameters, SI units
                                                             (a, b, ginc in 1/s; tau, t_reset, t_ref in s;
                                                              v, v_thresh, c, d dimensionless; c < v_thresh)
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

Initial state: v = v0, g = 0, s = 0, no spike yet (time of last spike -inf: not refractory).

`backend="numba"` (default, compiled, cached) and `backend="numpy"` (pure NumPy, vectorised over the
population and neurons, loops over time) run the same arithmetic and give the same spikes (their exp and
log implementations differ in the last bits only).
`Stepper` advances one network one tick at a time through the same compiled step (for the real-time
controller), so it gives the same spikes as simulate().

C twin: fmu/cpg/cpg_core.c (the per-network step; tests/parity/test_cpg_core_vs_controller.py).
"""
from __future__ import annotations

import math
import threading
import types
from dataclasses import dataclass, fields

import numpy as np

try:  # numba is a declared dependency; the numpy path keeps working without it
    import numba

    from controller.spiking.vecmath import exp4, expm1_4, log4, vexp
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
    a: float = 172.0         # [C] 1/s tonic drive; with the values above (and t_ref) the uncoupled neuron settles at
                             #     about 125 spikes/s (seed A, initial condition; claim A9, tested)
    t_reset: float = 0.5     # s, seed A: ~50 % of the walking period (0.5 s for 1 Hz)
    t_ref: float = 2e-3      # [C] s absolute refractory period after each spike (v held at c): caps every
                             #     neuron at 1 / t_ref = 500 spikes/s, a property of the model, so no
                             #     step dt <= t_ref ever meets the one-spike-per-step ceiling
    tau_s: float = 0.010     # [C] s exponential synapse (seed gives no coupling form)
    dt_s: float = 1e-3       # [C] 1 ms step for GA speed; 0.1 ms is the reference (docs/reproduction.md)


DEFAULTS = IFADefaults()
NEURON_FIELDS = ("a", "b", "ginc", "d", "tau", "v_thresh", "c", "t_reset", "v0", "t_ref")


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
    t_ref: np.ndarray | float = DEFAULTS.t_ref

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
        if np.any(~(self.t_ref >= 0)) or np.any(~np.isfinite(self.t_ref)):
            raise ValueError("Population.t_ref must be >= 0 and finite")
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


# Compiled path. Networks are processed in blocks of up to LANES (one block for a GA population); within a
# block every per-neuron array is laid out (neuron, network), so the dense phases of a step (projection, end
# of step, inputs) are loops over the networks that LLVM vectorises. Only neurons that may cross threshold
# are visited one by one (event phase): in a network where none of them has targets they need no ordering
# and go four at a time, elsewhere they fire in time order. The transcendentals (exp of every neuron's held
# k each step, and the log and exps of each spike) are vector calls into glibc's libmvec
# (controller.spiking.vecmath). A call to _run integrates a chunk of steps, as many as the event log has room for.
# Rows of the packed state Z (blocks, 9, N, lanes) and parameters Q (blocks, 10, N, lanes):
V, G, TLAST, S, EFF, IN, VEND, GADD, SADD = range(9)
A, B, GINC, D, TAU, VTH, C, TRESET, DECG, TREF = range(10)
S_R, S_T, S_K, S_VI, S_X1, S_X2 = 0, 4, 8, 12, 16, 20   # offsets of the 4-lane rows of the event scratch
K_MIN = 1e-12   # below this leak + adaptation the membrane path is integrated as linear
LANES = 256     # networks per block (one block for a GA population)
BITS = 62       # neurons per candidate-mask word (int64, sign bit unused)
_DEBRUIJN = 0x03F79D71B4CB0A89
_CTZ = np.zeros(64, dtype=np.int64)   # index of the lowest set bit, through a de Bruijn multiply
for _b in range(64):
    _CTZ[(((1 << _b) * _DEBRUIJN) & (2 ** 64 - 1)) >> 58] = _b
_DEBRUIJN_I64 = _DEBRUIJN - 2 ** 64 if _DEBRUIJN >= 2 ** 63 else _DEBRUIJN


def _cross(ve, drive, k, vth, dt, t0):
    """Crossing time (within the step, clamped to [t0, dt]) of the path that ends the step at ve > vth."""
    if k > K_MIN:
        v_inf = drive / k
        x = dt - math.log((vth - v_inf) / (ve - v_inf)) / k
    else:
        x = dt - (ve - vth) / drive
    if not x >= t0:
        x = t0
    elif x > dt:
        x = dt
    return x


def _free_time(t_last, t_ref, t, dt):
    """Time of the step [t, t + dt] after the neuron's refractory period (which ends at t_last + t_ref)."""
    r0 = t_last + t_ref - t
    if r0 <= 0.0:
        return dt
    if r0 >= dt:
        return 0.0
    return dt - r0


def _lanes(z):
    """Networks in a block: the last axis of the packed state."""
    return z.shape[2]


def _one_lane(z):
    """A block of one network (the controller's stepper): the lane loops have one trip, known when compiled."""
    return 1


def _single_network(f):
    """f with _lanes fixed at one: the same arithmetic, without the loop over networks (about half the time
    of the dense phases for one network)."""
    h = types.FunctionType(f.__code__, dict(f.__globals__, _lanes=_one_lane), f.__name__, f.__defaults__,
                           f.__closure__)
    h.__qualname__ = f"{f.__qualname__}_single"     # its own cache entry
    return h


def _project(z, q, ex, masks, dt, t):
    """Dense, one block: each neuron's end-of-step value on its held path (which starts at the end of its
    refractory period, v held at c until then); bit i of masks[i // BITS, lane] set if it may cross
    threshold in this step."""
    N, L = z.shape[1], _lanes(z)
    for i in range(N):
        wd = i // BITS
        bit = np.int64(1) << (i % BITS)
        for p in range(L):
            g = z[G, i, p]
            k = q[B, i, p] + g
            dr = q[A, i, p] + z[IN, i, p] + g * q[D, i, p]
            vi = z[V, i, p]
            te = _FREE_TIME(z[TLAST, i, p], q[TREF, i, p], t, dt)
            v_inf = dr / k
            ve = v_inf + (vi - v_inf) * ex[i, p]
            if not k > K_MIN:
                ve = vi + dr * te
            if not te > 0.0:
                ve = vi
            z[VEND, i, p] = ve
            if (vi >= q[VTH, i, p] and te >= dt) or (ve > q[VTH, i, p]):
                masks[wd, p] |= bit


def _events(stp, z, q, masks, w, post, has_out, out_mask, out_starts, out_order, dt, tau_s, counts, kmax, ev_p, ev_i,
            ev_t, n_ev, p0, p_real, fired, cand, delta, done, leaf, sc):
    """Event phase, one block: in each network, neurons fire in the order they cross; a spike resets its
    neuron and raises its targets' inputs for the rest of the step (moving their projections and
    crossings), and leaves its share of g and s at the step's end in GADD and SADD."""
    L = _lanes(z)
    t = stp * dt
    n_leaf = 0
    M = z.shape[1] * L   # flat rows with an unsigned index: no negative-index wraparound code on hot accesses
    zf, qf, cf = z.reshape((z.shape[0], M)), q.reshape((q.shape[0], M)), counts.reshape(M)
    third = leaf.size // 3
    for p in range(L):
        simple = True
        nc = 0
        for wd in range(masks.shape[0]):
            m = masks[wd, p]
            masks[wd, p] = 0
            if m & out_mask[wd]:
                simple = False
            while m != 0:
                low = m & -m
                i = wd * BITS + _CTZ[((low * _DEBRUIJN_I64) >> 58) & 63]
                m ^= low
                cand[nc] = i
                nc += 1
        if simple:   # no crossing neuron has targets: no ordering needed, batched below
            for c_ in range(nc):
                i = cand[c_]
                leaf[n_leaf] = i * L + p
                leaf[n_leaf + third] = i
                leaf[n_leaf + 2 * third] = p
                n_leaf += 1
            continue
        for c_ in range(nc):
            i = cand[c_]
            mi = np.uint64(i * L + p)
            if zf[V, mi] >= qf[VTH, mi]:
                delta[i] = 0.0
            else:
                g = zf[G, mi]
                delta[i] = _CROSS(zf[VEND, mi], qf[A, mi] + zf[IN, mi] + g * qf[D, mi], qf[B, mi] + g,
                                  qf[VTH, mi], dt, 0.0)
        nf = 0
        t_loc = 0.0
        while nc > 0:
            best = math.inf
            jq = 0
            for c_ in range(nc):   # earliest crossing; ties go to the lowest neuron index
                i = cand[c_]
                dl = delta[i]
                if dl < best or (dl == best and i < cand[jq]):
                    best = dl
                    jq = c_
            j = cand[jq]
            mj = np.uint64(j * L + p)
            nc -= 1
            cand[jq] = cand[nc]
            if best > t_loc:
                t_loc = best
            rem = dt - t_loc
            fired[j] = True
            done[nf] = j
            nf += 1
            zf[TLAST, mj] = t + t_loc   # record and reset: written out here and in the batch below (a call
            n = cf[mj]                  # with array arguments costs reference counting on every spike)
            if n < kmax and p0 + p < p_real:
                mm = n_ev[0]
                ev_p[mm] = p0 + p
                ev_i[mm] = j
                ev_t[mm] = t + t_loc
                n_ev[0] = mm + 1
            cf[mj] = n + 1
            g_path = zf[G, mj] + qf[GINC, mj]      # held for the rest of the step
            kj = qf[B, mj] + g_path
            dj = qf[A, mj] + zf[IN, mj] + g_path * qf[D, mj]
            rf = rem - qf[TREF, mj]       # the rest of the step after its refractory period
            sc[S_X2] = -kj * rf if rf > 0.0 else 0.0   # the three exps of this spike, in one vector call
            sc[S_X2 + 1] = -rem / qf[TAU, mj]
            sc[S_X2 + 2] = -rem / tau_s
            sc[S_X2 + 3] = 0.0
            exp4(sc, sc, S_X2)
            if not rf > 0.0:
                zf[VEND, mj] = qf[C, mj]
            elif kj > K_MIN:
                v_inf = dj / kj
                zf[VEND, mj] = v_inf + (qf[C, mj] - v_inf) * sc[S_X2]
            else:
                zf[VEND, mj] = qf[C, mj] + dj * rf
            zf[GADD, mj] = qf[GINC, mj] * sc[S_X2 + 1]
            if not has_out[j]:
                continue
            zf[SADD, mj] = sc[S_X2 + 2]
            if not rem > 0.0:
                continue
            h = -tau_s / rem * math.expm1(-rem / tau_s)   # mean of the new synaptic kernel over the rest
            c_hi = out_starts[j + 1]
            for c0 in range(out_starts[j], c_hi, 4):   # targets four at a time: their expm1 as one vector call
                g4 = min(4, c_hi - c0)
                for u in range(4):
                    sc[S_X1 + u] = 0.0
                for u in range(g4):
                    i = post[out_order[c0 + u]]
                    mi = np.uint64(i * L + p)
                    gi = zf[G, mi] + qf[GINC, mi] if fired[i] else zf[G, mi]
                    sc[S_K + u] = qf[B, mi] + gi
                    ri = rem   # the input acts on the target's path only after its refractory period
                    if qf[TREF, mi] > 0.0:
                        ri = min(rem, max(t + dt - (zf[TLAST, mi] + qf[TREF, mi]), 0.0))
                    sc[S_T + u] = ri
                    sc[S_X1 + u] = -sc[S_K + u] * ri
                expm1_4(sc, sc, S_X1)
                for u in range(g4):
                    e = out_order[c0 + u]
                    i = post[e]
                    mi = np.uint64(i * L + p)
                    dI = w[e, p] * h
                    zf[IN, mi] += dI
                    ki = sc[S_K + u]
                    if ki > K_MIN:
                        zf[VEND, mi] += -dI * sc[S_X1 + u] / ki
                    else:
                        zf[VEND, mi] += dI * sc[S_T + u]
                    if fired[i] or zf[V, mi] >= qf[VTH, mi]:   # fired, or due at t_loc = 0 whatever the input
                        continue
                    qi = -1
                    for c2 in range(nc):
                        if cand[c2] == i:
                            qi = c2
                    if zf[VEND, mi] > qf[VTH, mi]:
                        gi = zf[G, mi]
                        delta[i] = _CROSS(zf[VEND, mi], qf[A, mi] + zf[IN, mi] + gi * qf[D, mi], ki, qf[VTH, mi],
                                          dt, t_loc)
                        if qi < 0:
                            cand[nc] = i
                            nc += 1
                    elif qi >= 0:
                        nc -= 1
                        cand[qi] = cand[nc]
        for c_ in range(nf):
            fired[done[c_]] = False
    # the batched spikes of networks without ordering, four at a time: their log and exps run as vector calls
    # (controller.spiking.vecmath) on the four lanes of the scratch sc (rows of 4 at the offsets below)
    for c0 in range(0, n_leaf, 4):
        g4 = min(4, n_leaf - c0)
        for u in range(4):
            sc[S_R + u] = 1.0
            sc[S_T + u] = 0.0
            sc[S_K + u] = 1.0
            sc[S_X1 + u] = 0.0
            sc[S_X2 + u] = 0.0
        for u in range(g4):
            m = np.uint64(leaf[c0 + u])
            g = zf[G, m]
            k = qf[B, m] + g
            if zf[V, m] < qf[VTH, m]:
                drive = qf[A, m] + zf[IN, m] + g * qf[D, m]
                if k > K_MIN:   # the log argument of _cross, taken below for all four at once
                    v_inf = drive / k
                    sc[S_R + u] = (qf[VTH, m] - v_inf) / (zf[VEND, m] - v_inf)
                    sc[S_T + u] = math.nan
                    sc[S_K + u] = k
                else:
                    sc[S_T + u] = _CROSS(zf[VEND, m], drive, k, qf[VTH, m], dt, 0.0)
        log4(sc, sc, S_R)
        for u in range(g4):
            m = np.uint64(leaf[c0 + u])
            t_loc = sc[S_T + u]
            if t_loc != t_loc:
                x = dt - sc[S_R + u] / sc[S_K + u]
                t_loc = 0.0 if not x >= 0.0 else (dt if x > dt else x)
            rem = dt - t_loc
            zf[TLAST, m] = t + t_loc
            n = cf[m]
            p = leaf[c0 + u + 2 * third]
            if n < kmax and p0 + p < p_real:
                mm = n_ev[0]
                ev_p[mm] = p0 + p
                ev_i[mm] = leaf[c0 + u + third]
                ev_t[mm] = t + t_loc
                n_ev[0] = mm + 1
            cf[m] = n + 1
            g_path = zf[G, m] + qf[GINC, m]      # held for the rest of the step
            kj = qf[B, m] + g_path
            dj = qf[A, m] + zf[IN, m] + g_path * qf[D, m]
            rf = rem - qf[TREF, m]               # the rest of the step after its refractory period
            sc[S_K + u] = kj
            sc[S_VI + u] = dj / kj if kj > K_MIN else dj
            sc[S_T + u] = rf
            sc[S_X1 + u] = -kj * rf if rf > 0.0 else 0.0
            sc[S_X2 + u] = -rem / qf[TAU, m]
        exp4(sc, sc, S_X1)
        exp4(sc, sc, S_X2)
        for u in range(g4):
            m = np.uint64(leaf[c0 + u])
            if not sc[S_T + u] > 0.0:
                zf[VEND, m] = qf[C, m]
            elif sc[S_K + u] > K_MIN:
                zf[VEND, m] = sc[S_VI + u] + (qf[C, m] - sc[S_VI + u]) * sc[S_X1 + u]
            else:
                zf[VEND, m] = qf[C, m] + sc[S_VI + u] * sc[S_T + u]
            zf[GADD, m] = qf[GINC, m] * sc[S_X2 + u]


def _finish_start(stp, z, q, x, has_out, w, pre, post, in_starts, in_order, dt, dec_s, f_avg):
    """Dense, one block: end step stp (v from its projection; g and s decayed plus the step's spikes, s only
    for neurons with targets) and start step stp + 1 (adaptation reset after t_reset of silence, X = -k dt
    for exp(), step-average inputs)."""
    N, L = z.shape[1], _lanes(z)
    t = (stp + 1) * dt
    # short loops that each write one row, so LLVM's runtime alias checks stay few and the loops vectorise
    for i in range(N):
        for p in range(L):
            z[V, i, p] = z[VEND, i, p]
        for p in range(L):
            g = z[G, i, p] * q[DECG, i, p] + z[GADD, i, p]
            if t - z[TLAST, i, p] > q[TRESET, i, p]:
                g = 0.0
            z[G, i, p] = g
        for p in range(L):
            z[GADD, i, p] = 0.0
        for p in range(L):
            x[i, p] = -(q[B, i, p] + z[G, i, p]) * _FREE_TIME(z[TLAST, i, p], q[TREF, i, p], t, dt)
        if has_out[i]:
            for p in range(L):
                z[S, i, p] = z[S, i, p] * dec_s + z[SADD, i, p]
            for p in range(L):
                z[SADD, i, p] = 0.0
            for p in range(L):
                z[EFF, i, p] = z[S, i, p] * f_avg
    for i in range(N):
        if in_starts[i + 1] > in_starts[i]:   # summed in in_order, from the first edge (0.0 + x is x)
            e = in_order[in_starts[i]]
            src = pre[e]
            for p in range(L):
                z[IN, i, p] = w[e, p] * z[EFF, src, p]
            for c_ in range(in_starts[i] + 1, in_starts[i + 1]):
                e = in_order[c_]
                src = pre[e]
                for p in range(L):
                    z[IN, i, p] += w[e, p] * z[EFF, src, p]


def _run(stp0, n_steps, Z, Q, X, E, masks, has_out, out_mask, w, pre, post, in_starts, in_order, out_starts, out_order,
         dt, tau_s, counts, kmax, ev_p, ev_i, ev_t, n_ev, p_real, fired, cand, delta, done, leaf, sc):
    """Steps stp0 .. stp0 + n_steps - 1 of every network (X holds -k dt of step stp0's start)."""
    dec_s = math.exp(-dt / tau_s)
    f_avg = tau_s / dt * (1.0 - dec_s)
    L = Z.shape[3]
    xf, ef = X.reshape(X.size), E.reshape(E.size)
    for stp in range(stp0, stp0 + n_steps):
        vexp(xf, ef)
        for blk in range(Z.shape[0]):
            z, q = Z[blk], Q[blk]
            _PROJECT(z, q, E[blk], masks[blk], dt, stp * dt)
            _EVENTS(stp, z, q, masks[blk], w[blk], post, has_out, out_mask, out_starts, out_order, dt, tau_s,
                    counts[blk], kmax, ev_p, ev_i, ev_t, n_ev, blk * L, p_real, fired, cand, delta, done, leaf, sc)
            _FINISH_START(stp, z, q, X[blk], has_out, w[blk], pre, post, in_starts, in_order, dt, dec_s, f_avg)


def _compact(counts, kmax, ev_p, ev_i, ev_t, n, starts, flat):
    """The event log (time order) into `flat`, the per-network, per-neuron store of Spikes, whose offsets
    (P, N) it writes to starts (flat has room for min(counts, kmax) of every neuron)."""
    P, N = starts.shape
    used = 0
    for p in range(P):
        for i in range(N):
            starts[p, i] = used
            used += min(counts[p, i], kmax)
    pos = starts.copy()
    for m in range(n):
        p = ev_p[m]
        i = ev_i[m]
        flat[pos[p, i]] = ev_t[m]
        pos[p, i] += 1


if numba is not None:
    _jit = numba.njit(cache=True, error_model="numpy")   # numpy: x / 0 is inf or nan, as in the NumPy path
    _lanes, _one_lane = (numba.njit(inline="always")(f) for f in (_lanes, _one_lane))
    _CROSS, _FREE_TIME, _PROJECT, _EVENTS, _FINISH_START, _RUN, _COMPACT = (
        _jit(f) for f in (_cross, _free_time, _project, _events, _finish_start, _run, _compact))
    # one network per block (controller.spiking.stepper)
    _PROJECT1, _EVENTS1, _FINISH_START1 = (_jit(_single_network(f)) for f in (_project, _events, _finish_start))
else:  # pragma: no cover - exercised only on a broken install
    _CROSS, _FREE_TIME, _PROJECT, _EVENTS, _FINISH_START, _RUN, _COMPACT = (
        _cross, _free_time, _project, _events, _finish_start, _run, _compact)
    _PROJECT1, _EVENTS1, _FINISH_START1 = _project, _events, _finish_start


_POOL = threading.local()


def _log_buffers(capacity: int, pooled: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Event-log arrays (network, neuron, time) of at least `capacity` entries. Pooled buffers are kept per
    thread and handed to the next simulate() call in that thread, so a GA's generations reuse memory the
    kernel has already touched instead of faulting in fresh pages every generation."""
    if pooled:
        buf = getattr(_POOL, "log", None)
        if buf is not None and buf[2].size >= capacity:
            return buf
    buf = (np.empty(capacity, dtype=np.int32), np.empty(capacity, dtype=np.int32), np.empty(capacity))
    if pooled:
        _POOL.log = buf
    return buf


def _blocked(arr: np.ndarray, n_blocks: int, lanes: int) -> np.ndarray:
    """(P, M) -> (blocks, M, lanes), padded with copies of network 0 (their results are never read)."""
    P = arr.shape[0]
    pad = np.concatenate([arr, np.repeat(arr[:1], n_blocks * lanes - P, axis=0)]) if n_blocks * lanes > P else arr
    # always a fresh writeable copy: a read-only view (P = 1) would be a different numba type than the same
    # kernel after pickling, i.e. a second compiled specialisation to load on the first step after a swap
    return np.array(pad.reshape(n_blocks, lanes, -1).transpose(0, 2, 1), order="C", copy=True)


class _Kernel:
    """State of P networks on the compiled path; advance(n) integrates n whole steps."""

    def __init__(self, pop: Population, dt: float, kmax: int, log_capacity: int, pooled: bool = False) -> None:
        P, N = pop.a.shape
        self.P, self.N, self.dt, self.kmax, self._pooled = P, N, float(dt), int(kmax), pooled
        L = min(LANES, P)
        nb = -(-P // L)
        self.Q = np.empty((nb, 10, N, L))
        for row, arr in ((A, pop.a), (B, pop.b), (GINC, pop.ginc), (D, pop.d), (TAU, pop.tau), (VTH, pop.v_thresh),
                         (C, pop.c), (TRESET, pop.t_reset), (DECG, np.exp(-self.dt / pop.tau)), (TREF, pop.t_ref)):
            self.Q[:, row] = _blocked(arr, nb, L)
        self.Z = np.zeros((nb, 9, N, L))
        self.Z[:, V] = _blocked(pop.v0, nb, L)
        self.Z[:, TLAST] = -np.inf                  # never fired: not refractory
        self.X = -self.Q[:, B] * self.dt            # step 0: g = 0, no input yet
        self.E = np.empty_like(self.X)
        self.masks = np.zeros((nb, (N + BITS - 1) // BITS, L), dtype=np.int64)
        self.w = _blocked(pop.w, nb, L)
        self.pre, self.post, self.tau_s = pop.pre, pop.post, float(pop.tau_s)
        self.has_out = np.bincount(pop.pre, minlength=N) > 0
        self.out_mask = np.zeros(self.masks.shape[1], dtype=np.int64)   # mask bits of the neurons with targets
        for i in np.nonzero(self.has_out)[0]:
            self.out_mask[i // BITS] |= 1 << int(i % BITS)
        self.in_starts, self.in_order = _csr(pop.post, N)
        self.out_starts, self.out_order = _csr(pop.pre, N)
        self.counts = np.zeros((nb, N, L), dtype=np.int64)
        self.fired = np.zeros(N, dtype=np.bool_)
        self.cand = np.empty(N, dtype=np.int64)
        self.done = np.empty(N, dtype=np.int64)
        self.delta = np.empty(N)
        self.leaf = np.empty(3 * N * L, dtype=np.int64)   # flat index, neuron, network of each batched spike
        self.sc = np.zeros(24)
        self.ev_p, self.ev_i, self.ev_t = _log_buffers(max(log_capacity, 2 * P * N), pooled)
        self.n_ev = np.zeros(1, dtype=np.int64)
        self.n_steps = 0

    def advance(self, n_steps: int) -> None:
        """n_steps whole steps of every network, in chunks the event log has room for."""
        room = self.P * self.N     # at most one spike per neuron per step
        done = 0
        while done < n_steps:
            free = (self.ev_t.size - int(self.n_ev[0])) // room
            if free < min(64, n_steps - done):
                self._grow()
                continue
            chunk = min(free, n_steps - done)
            _RUN(self.n_steps, chunk, self.Z, self.Q, self.X, self.E, self.masks, self.has_out, self.out_mask, self.w,
                 self.pre, self.post, self.in_starts, self.in_order, self.out_starts, self.out_order, self.dt,
                 self.tau_s, self.counts, self.kmax, self.ev_p, self.ev_i, self.ev_t, self.n_ev, self.P, self.fired,
                 self.cand, self.delta, self.done, self.leaf, self.sc)
            self.n_steps += chunk
            done += chunk

    def run_args(self) -> tuple:
        """_RUN's arguments after the step range (a caller that steps the kernel from compiled code itself)."""
        return (self.Z, self.Q, self.X, self.E, self.masks, self.has_out, self.out_mask, self.w, self.pre, self.post,
                self.in_starts, self.in_order, self.out_starts, self.out_order, self.dt, self.tau_s, self.counts,
                self.kmax, self.ev_p, self.ev_i, self.ev_t, self.n_ev, self.P, self.fired, self.cand, self.delta,
                self.done, self.leaf, self.sc)

    def _grow(self) -> None:
        n = int(self.n_ev[0])
        grown = _log_buffers(2 * self.ev_t.size + 64 * self.P * self.N, self._pooled)
        for old, new in zip((self.ev_p, self.ev_i, self.ev_t), grown):
            new[:n] = old[:n]
        self.ev_p, self.ev_i, self.ev_t = grown

    def state(self, row: int) -> np.ndarray:
        """One state row as (P, N) (a copy)."""
        z = self.Z[:, row].transpose(0, 2, 1).reshape(-1, self.N)
        return z[:self.P].copy()

    def counts_pn(self) -> np.ndarray:
        return self.counts.transpose(0, 2, 1).reshape(-1, self.N)[:self.P].copy()

    def spikes(self) -> Spikes:
        counts = self.counts_pn()
        starts = np.zeros((self.P, self.N), dtype=np.int64)
        flat = np.empty(int(np.minimum(counts, self.kmax).sum()))   # NumPy's allocator: huge pages if large
        _COMPACT(counts, self.kmax, self.ev_p, self.ev_i, self.ev_t, int(self.n_ev[0]), starts, flat)
        return Spikes(counts=counts, duration_s=self.n_steps * self.dt, flat=flat, starts=starts, k=self.kmax)


def _simulate_numpy(pop: Population, n_steps: int, dt: float, times: np.ndarray, counts: np.ndarray) -> None:
    """Vectorised over networks and neurons; the same arithmetic as _project, _events and _finish_start."""
    P, N = pop.a.shape
    kmax = times.shape[2]
    a, b, ginc, d, tau, vth, c, t_reset = pop.a, pop.b, pop.ginc, pop.d, pop.tau, pop.v_thresh, pop.c, pop.t_reset
    t_ref = pop.t_ref
    tau_s = pop.tau_s
    v = pop.v0.copy()
    g = np.zeros((P, N))
    t_last = np.full((P, N), -np.inf)
    s = np.zeros((P, N))
    eff = np.zeros((P, N))
    dec_g = np.exp(-dt / tau)
    dec_s = math.exp(-dt / tau_s)
    f_avg = tau_s / dt * (1.0 - dec_s)
    in_order = np.argsort(pop.post, kind="stable")
    out_order = np.argsort(pop.pre, kind="stable")
    rows = np.arange(P)

    def cross(ve, drive, k, thr, t0):
        lin = dt - (ve - thr) / drive
        v_inf = drive / k
        x = np.where(k > K_MIN, dt - np.log((thr - v_inf) / (ve - v_inf)) / k, lin)
        x = np.where(x >= t0, x, t0)
        return np.minimum(x, dt)

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for stp in range(n_steps):
            t = stp * dt
            I = np.zeros((P, N))  # noqa: E741 (the input current, as in the model's equations)
            for e in in_order:
                I[:, pop.post[e]] += pop.w[:, e] * eff[:, pop.pre[e]]
            g = np.where(t - t_last > t_reset, 0.0, g)
            k = b + g
            r0 = t_last + t_ref - t
            te = np.where(r0 <= 0.0, dt, np.where(r0 >= dt, 0.0, dt - r0))   # the step after the refractory period
            E = np.exp(-k * te)
            drive = a + I + g * d
            v_inf = drive / k
            vend = np.where(te > 0.0, np.where(k > K_MIN, v_inf + (v - v_inf) * E, v + drive * te), v)
            above = v >= vth
            delta = np.where(above & (te >= dt), 0.0, np.where(vend > vth, cross(vend, drive, k, vth, 0.0), np.inf))
            fired = np.zeros((P, N), dtype=bool)
            g_held = g.copy()                      # g of each neuron's path: g, or g + ginc once it fired
            rem = np.zeros((P, N))
            t_loc = np.zeros(P)
            for _ in range(N):
                j = np.argmin(delta, axis=1)        # ties: the lowest index, as the compiled path
                best = delta[rows, j]
                pa = np.nonzero(np.isfinite(best))[0]
                if pa.size == 0:
                    break
                jj = j[pa]
                t_loc[pa] = np.maximum(t_loc[pa], best[pa])
                r = dt - t_loc[pa]
                delta[pa, jj] = np.inf
                fired[pa, jj] = True
                rem[pa, jj] = r
                t_last[pa, jj] = t + t_loc[pa]
                n = counts[pa, jj]
                ok = n < kmax
                times[pa[ok], jj[ok], n[ok]] = t + t_loc[pa[ok]]
                counts[pa, jj] = n + 1
                g_path = g[pa, jj] + ginc[pa, jj]
                kj = b[pa, jj] + g_path
                dj = a[pa, jj] + I[pa, jj] + g_path * d[pa, jj]
                k[pa, jj] = kj
                g_held[pa, jj] = g_path
                vij = dj / kj
                rf = r - t_ref[pa, jj]
                rfp = np.maximum(rf, 0.0)
                vend[pa, jj] = np.where(rf > 0.0, np.where(kj > K_MIN, vij + (c[pa, jj] - vij) * np.exp(-kj * rfp),
                                                           c[pa, jj] + dj * rfp), c[pa, jj])
                h = np.where(r > 0.0, -tau_s / r * np.expm1(-r / tau_s), 0.0)
                for e in out_order:
                    m = (jj == pop.pre[e]) & (r > 0.0)
                    if not m.any():
                        continue
                    pm, i = pa[m], pop.post[e]
                    rm, dI = r[m], pop.w[pm, e] * h[m]
                    I[pm, i] += dI
                    ki = k[pm, i]
                    tr = t_ref[pm, i]   # the input acts on the target's path only after its refractory period
                    ri = np.where(tr > 0.0, np.minimum(rm, np.maximum(t + dt - (t_last[pm, i] + tr), 0.0)), rm)
                    vend[pm, i] += np.where(ki > K_MIN, -dI * np.expm1(-ki * ri) / ki, dI * ri)
                    free = ~fired[pm, i] & ~above[pm, i]
                    ve = vend[pm, i]
                    tl = t_loc[pm]
                    dr = a[pm, i] + I[pm, i] + g_held[pm, i] * d[pm, i]
                    new = np.where(ve > vth[pm, i], cross(ve, dr, ki, vth[pm, i], tl), np.inf)
                    delta[pm, i] = np.where(free, new, delta[pm, i])
            v = vend
            g = np.where(fired, g * dec_g + ginc * np.exp(-rem / tau), np.where(g != 0.0, g * dec_g, g))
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
    kmax = int(math.ceil(duration_s * max_rate_hz)) + 1
    P, N = pop.a.shape
    if backend == "numba" and numba is not None:
        kern = _Kernel(pop, dt_s, kmax, log_capacity=P * N * 16, pooled=True)
        kern.advance(n_steps)
        return kern.spikes()
    if backend in ("numpy", "numba"):
        counts = np.zeros((P, N), dtype=np.int64)
        times = np.full((P, N, kmax), np.nan)
        _simulate_numpy(pop, n_steps, dt_s, times, counts)
        return Spikes(times=times, counts=counts, duration_s=n_steps * dt_s)
    raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")


class Stepper:
    """One network advanced one tick at a time; the same spikes as simulate() for that network
    (it runs the same compiled step)."""

    def __init__(self, pop: Population, dt_s: float = DEFAULTS.dt_s) -> None:
        if pop.n_networks != 1:
            raise ValueError(f"Stepper takes one network, got {pop.n_networks}")
        if not (math.isfinite(dt_s) and 0 < dt_s <= 0.01):
            raise ValueError(f"dt_s must be in (0, 0.01] s, got {dt_s}")
        self.pop = pop
        self.dt_s = float(dt_s)
        self._k = _Kernel(pop, self.dt_s, kmax=2 ** 62, log_capacity=4 * pop.n_neurons)
        self._a0 = self._k.Q[0, A, :, 0].copy()

    def set_input(self, current) -> None:
        """An external input current into each neuron (in a's units), held from the next step on until the
        next call (sensory input: it adds to the neuron's constant drive a)."""
        self._k.Q[0, A, :, 0] = self._a0 + current

    # state views (network 0), for inspection and tests
    v = property(lambda self: self._k.Z[0, V, :, 0])
    g = property(lambda self: self._k.Z[0, G, :, 0])
    t_last = property(lambda self: self._k.Z[0, TLAST, :, 0])
    s = property(lambda self: self._k.Z[0, S, :, 0])
    eff = property(lambda self: self._k.Z[0, EFF, :, 0])

    @property
    def n_steps(self) -> int:
        return self._k.n_steps

    @property
    def t_s(self) -> float:
        """Time at the start of the next step."""
        return self._k.n_steps * self.dt_s

    def step(self) -> list[tuple[int, float]]:
        """Advance one tick; return [(neuron index, spike time s), ...] for the spikes in this tick."""
        ev_i, ev_t = self.step_events()
        return [(int(i), float(t)) for i, t in zip(ev_i, ev_t)]

    def step_events(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance one tick; (neuron indices, spike times s) of its spikes, as views valid until the next step."""
        k = self._k
        k.n_ev[0] = 0
        k.advance(1)
        n = int(k.n_ev[0])
        return k.ev_i[:n], k.ev_t[:n]
