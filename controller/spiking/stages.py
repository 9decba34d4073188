"""Staged ("hierarchical") evolution of seed A: frequency, then gait (hip-knee phase), then joint profiles.

Each stage runs the breeder GA (controller.spiking.ga) on only its own genes; the others stay as the previous
stage left them. One GA generation = one population simulation of the stage's sub-network (only the
neurons the stage's fitness reads, plus what feeds them), so a stage is fast.

Trial solutions ("reasonable initial conditions", seed A section IV) [C]: the frequency trial is the
1 Hz half-centre of SEED-NOTES 1.2 time-scaled to the target period (ginc ~ 1/T, tau ~ T,
t_reset = T/2; a, b at twice the 1 Hz values, and ~ 1/T above 2 Hz); the knee trial sets the knee neuron's drive so that its charge time
from the hip burst onset is about the desired delay; the pools start from a spread of delays with gains
that give a human-sized range. The GA then does the fine tuning.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controller.spiking import fitness as fit
from controller.spiking import ifa
from controller.spiking.ga import BreederGA, GenerationReport
from controller.spiking.network import Network

FREQ_RANGE_HZ = (0.5, 3.5)
DISCARD_PERIODS = 2      # [C] start-up transient not scored
MEASURE_PERIODS = 3      # [C] periods averaged
T_RESET_FRACTION = 0.5   # seed A: t_reset ~ 50 % of the walking period
REFERENCE_DT_S = 1e-4    # [C] the fine step the 1 ms GA results are re-checked at
STAGE_LIMITS = {         # seed A: (max generations, stop threshold)
    "frequency": (10, 9e-6),
    "gait": (10, 1.0),
    "profile_hip": (20, 7.5),
    "profile_knee": (20, 7.5),
}


@dataclass
class StageResult:
    name: str
    generations: int
    fitness: float
    wall_s: float
    converged: bool
    history: list[GenerationReport] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"name": self.name, "generations": self.generations, "fitness": self.fitness,
                "wall_s": round(self.wall_s, 4), "converged": self.converged}


def window(period_s: float) -> tuple[float, float]:
    """(t_from_s, duration_s) of the scored window: skip DISCARD_PERIODS, score MEASURE_PERIODS, + margin."""
    return DISCARD_PERIODS * period_s, (DISCARD_PERIODS + MEASURE_PERIODS + 0.6) * period_s


class StagedEvolution:
    """The three stages for one target frequency and phase on one network topology."""

    def __init__(self, network: Network, freq_hz: float, phase_deg: float, seed: int = 0, pop_size: int = 200,
                 dt_s: float = ifa.DEFAULTS.dt_s, backend: str = "numba",
                 on_generation: Callable[[str, GenerationReport], None] | None = None,
                 period_term: bool = False) -> None:
        self.net = network
        self.period_term = period_term   # extension: also score the measured period (fitness.frequency_fitness)
        self.freq_hz = float(freq_hz)
        self.period_s = 1.0 / self.freq_hz
        self.phase_deg = float(phase_deg)
        self.t_reset_s = T_RESET_FRACTION * self.period_s
        self.dt_s = dt_s
        self.min_isi_s = 1.5 * dt_s   # faster firing is not resolved by the fixed step (fitness.half_centre)
        self.backend = backend
        self.pop_size = pop_size
        self.rng = np.random.default_rng(seed)
        self.on_generation = on_generation
        roles = network.topology.roles
        need = [f"{g}.{p}" for g in ("osc", "knee") for p in ("a", "tau")] + ["w.w_osc", "w.w_knee"]
        missing = [n for n in need if n not in network.gene_names]
        missing += [f"roles.{r}" for r in ("hip_left", "hip_right", "knee_left") if r not in roles]
        if missing:
            from controller.spiking.network import TopologyError

            raise TopologyError(f"topology {network.topology.name!r} cannot be staged: the stages need the redbot "
                                f"layout (groups 'osc', 'knee', weights 'w_osc', 'w_knee', hip/knee roles); "
                                f"missing {missing}")
        self.hip, self.hip_r, self.knee = roles["hip_left"], roles["hip_right"], roles["knee_left"]

    # ---------------------------------------------------------------- simulation helpers
    def simulate(self, genes: np.ndarray, neurons) -> tuple[ifa.Spikes, list[str]]:
        pop, names = self.net.population(genes, self.t_reset_s, neurons=neurons)
        _, duration = window(self.period_s)
        return ifa.simulate(pop, duration, self.dt_s, backend=self.backend), names

    def measure(self, genes: np.ndarray) -> list[dict]:
        """Half-centre and knee measurements of each row of genes."""
        genes = np.atleast_2d(genes)
        sp, names = self.simulate(genes, self.net.topology.upstream([self.hip, self.hip_r, self.knee]))
        t_from, _ = window(self.period_s)
        out = []
        for p in range(genes.shape[0]):
            hc = fit.half_centre(sp.train(p, names.index(self.hip)), sp.train(p, names.index(self.hip_r)),
                                 self.period_s, t_from, sp.duration_s, self.min_isi_s)
            phase, leads = fit.knee_phase_deg(hc, sp.train(p, names.index(self.knee)), self.period_s, t_from,
                                              sp.duration_s)
            out.append({"hc": hc, "phase_deg": phase, "knee_leads": leads,
                        "frequency_fitness": fit.frequency_fitness(hc, self.period_s, self.period_term),
                        "gait_fitness": fit.gait_fitness(phase, leads, self.phase_deg)})
        return out

    def _run(self, name: str, base: np.ndarray, idx: np.ndarray, trial: np.ndarray,
             batch_fitness: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, StageResult]:
        max_gen, stop = STAGE_LIMITS[name]

        def fitness(x: np.ndarray) -> np.ndarray:
            full = np.repeat(base[None, :], x.shape[0], axis=0)
            full[:, idx] = x
            return batch_fitness(full)

        cb = None if self.on_generation is None else (lambda rep: self.on_generation(name, rep))
        ga = BreederGA(pop_size=self.pop_size, rng=self.rng)
        t0 = time.perf_counter()
        # Physical bounds: time constants and thresholds > 0, leak and adaptation jump >= 0.
        lower = np.full(idx.size, -np.inf)
        for k, gi in enumerate(idx):
            param = self.net.gene_names[gi].rsplit(".", 1)[-1]
            if not self.net.gene_names[gi].startswith(("w.", "gain.", "offset.")):
                lower[k] = {"tau": 1e-3, "v_thresh": 1e-3, "b": 0.0, "ginc": 0.0}.get(param, -np.inf)
        res = ga.run(fitness, trial, max_generations=max_gen, stop_below=stop, lower=lower, on_generation=cb)
        wall = time.perf_counter() - t0
        best = base.copy()
        best[idx] = res.best
        return best, StageResult(name, res.generations, float(res.best_fitness), wall, res.converged, res.history)

    # ---------------------------------------------------------------- trial solutions
    def frequency_trial(self, genes: np.ndarray) -> np.ndarray:
        """The 1 Hz half-centre of SEED-NOTES 1.2 (a 130, b 1, ginc 3, tau 1 s, w -400) time-scaled to T."""
        g = genes.copy()
        T = self.period_s
        # Adaptation scales with the period (tau ~ T, ginc ~ 1/T). Above 2 Hz the membrane rates (a, b) scale
        # with 1/T as well, so the dynamics are the 1 Hz ones sped up (only the fixed 10 ms synapse does not
        # scale; the weight stays because the synaptic trace grows with the firing rate). Below 2 Hz they stay
        # at twice the 1 Hz values: a scan of trial fitness over 0.5-3.5 Hz (a, b x 1, 1.5, 2; tau x 0.9-1.1)
        # found this the most uniformly good rule.
        rate = max(2.0, 1.0 / T)
        for p, v in (("a", 130.0 * rate), ("b", 1.0 * rate), ("ginc", 3.0 / T), ("d", -1.0), ("tau", 1.0 * T),
                     ("v_thresh", 1.0)):
            g[self.net.gene(f"osc.{p}")] = v
        g[self.net.gene("w.w_osc")] = -400.0
        return g

    def hip_trace(self, genes: np.ndarray) -> float:
        """Mean synaptic trace s of the left hip neuron during its bursts (rate in burst * tau_s)."""
        sp, names = self.simulate(np.atleast_2d(genes)[:1], self.net.topology.upstream([self.hip, self.hip_r]))
        t_from, _ = window(self.period_s)
        from controller.spiking.bursts import GAP_FRACTION, detect_bursts

        b = detect_bursts(sp.train(0, names.index(self.hip)), GAP_FRACTION * self.period_s, t_from, sp.duration_s)
        if len(b) == 0 or b.width_s.sum() <= 0:
            return 130.0 * ifa.DEFAULTS.tau_s     # no bursts: assume the ~130 Hz default neuron
        return float((b.n_spikes - 1).sum() / b.width_s.sum() * ifa.DEFAULTS.tau_s)

    def gait_trial(self, genes: np.ndarray) -> np.ndarray:
        """Knee neuron below threshold at rest, charged by the hip burst in about the desired delay:
        drive a + w * s = v_thresh / delay, with s the measured synaptic trace of the hip burst."""
        g = genes.copy()
        delay = self.phase_deg / 360.0 * self.period_s
        s_mean = self.hip_trace(g)
        for p, v in (("a", 0.5), ("b", 1.0), ("ginc", 0.5 / self.period_s), ("d", -1.0),
                     ("tau", 0.5 * self.period_s), ("v_thresh", 1.0)):
            g[self.net.gene(f"knee.{p}")] = v
        g[self.net.gene("w.w_knee")] = (1.0 / delay) / s_mean
        return g

    # ---------------------------------------------------------------- stages
    def run_frequency(self, genes: np.ndarray, trial: np.ndarray | None = None) -> tuple[np.ndarray, StageResult]:
        """Frequency stage on the 7 shared half-centre genes; `trial` (full genome) overrides the scaled trial."""
        idx = np.concatenate([self.net.genes_of(["osc."]), [self.net.gene("w.w_osc")]])
        neurons = self.net.topology.upstream([self.hip, self.hip_r])
        t_from, _ = window(self.period_s)

        def batch(full: np.ndarray) -> np.ndarray:
            sp, names = self.simulate(full, neurons)
            i1, i2 = names.index(self.hip), names.index(self.hip_r)
            return np.array([fit.frequency_fitness(fit.half_centre(sp.train(p, i1), sp.train(p, i2), self.period_s,
                                                                   t_from, sp.duration_s, self.min_isi_s),
                                                   self.period_s, self.period_term)
                             for p in range(full.shape[0])])

        trial = self.frequency_trial(genes) if trial is None else np.asarray(trial, dtype=np.float64).copy()
        return self._run("frequency", trial, idx, trial[idx], batch)

    def run_gait(self, genes: np.ndarray) -> tuple[np.ndarray, StageResult]:
        """Gait stage on the 7 shared knee-neuron genes (CPG3/CPG4 and their input weight)."""
        idx = np.concatenate([self.net.genes_of(["knee."]), [self.net.gene("w.w_knee")]])
        neurons = self.net.topology.upstream([self.hip, self.hip_r, self.knee])
        t_from, _ = window(self.period_s)

        def batch(full: np.ndarray) -> np.ndarray:
            sp, names = self.simulate(full, neurons)
            i1, i2, i3 = names.index(self.hip), names.index(self.hip_r), names.index(self.knee)
            out = np.empty(full.shape[0])
            for p in range(full.shape[0]):
                hc = fit.half_centre(sp.train(p, i1), sp.train(p, i2), self.period_s, t_from, sp.duration_s)
                phase, leads = fit.knee_phase_deg(hc, sp.train(p, i3), self.period_s, t_from, sp.duration_s)
                out[p] = fit.gait_fitness(phase, leads, self.phase_deg)
            return out

        trial = self.gait_trial(genes)
        return self._run("gait", trial, idx, trial[idx], batch)

    # ---------------------------------------------------------------- joint profiles
    def joint_terms(self, genes: np.ndarray, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """Per-network phase-averaged filtered rates of each term of `joint` over one period.

        Returns (rates (P, n_terms, N_PROFILE) in Hz, ok (P,) bool: the network oscillates)."""
        genes = np.atleast_2d(genes)
        j = next(jj for jj in self.net.topology.joints if jj.name == joint)
        neurons = self.net.topology.upstream([self.hip] + [n for n, _ in j.terms])
        sp, names = self.simulate(genes, neurons)
        t_from, _ = window(self.period_s)
        n = fit.N_PROFILE
        rates = np.full((genes.shape[0], len(j.terms), n), np.nan)
        ok = np.zeros(genes.shape[0], dtype=bool)
        from controller.spiking.bursts import GAP_FRACTION, detect_bursts
        from controller.spiking.stepper import lpf_sample
        for p in range(genes.shape[0]):
            on = detect_bursts(sp.train(p, names.index(self.hip)), GAP_FRACTION * self.period_s, t_from,
                               sp.duration_s).onset_s
            if on.size < 2:
                continue
            period = float(np.diff(on).mean())
            starts = on[on + period <= sp.duration_s][:MEASURE_PERIODS]
            if starts.size == 0:
                continue
            ts = (starts[:, None] + period * np.arange(n)[None, :] / n).ravel()
            for k, (neuron, _) in enumerate(j.terms):
                r = lpf_sample(sp.train(p, names.index(neuron)), ts, j.lpf_tau_s)
                rates[p, k] = r.reshape(starts.size, n).mean(axis=0)
            ok[p] = True
        return rates, ok

    def joint_profile(self, genes: np.ndarray, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """Per-network one-period joint angle (deg), (P, N_PROFILE), NaN where no oscillation."""
        genes = np.atleast_2d(genes)
        j = next(jj for jj in self.net.topology.joints if jj.name == joint)
        rates, ok = self.joint_terms(genes, joint)
        gains = genes[:, [self.net.gene(f"gain.{g}") for _, g in j.terms]]
        offset = genes[:, self.net.gene(f"offset.{j.offset}")]
        return offset[:, None] + np.einsum("pk,pkn->pn", gains, rates), ok

    def _pool(self, joint: str):
        """(term neurons, their gene indices, own/other-hip incoming weight gene indices) of a joint."""
        t = self.net.topology
        j = next(jj for jj in t.joints if jj.name == joint)
        neurons = [n for n, _ in j.terms]
        groups = sorted({t.neuron_group[t.index(n)] for n in neurons})
        weights = sorted({w for pre, post, w in t.edges if post in neurons})
        idx = np.concatenate([self.net.genes_of([f"{g}." for g in groups]),
                              [self.net.gene(f"w.{w}") for w in weights]]).astype(np.int64)
        return j, neurons, idx

    def profile_trial(self, genes: np.ndarray, joint: str) -> np.ndarray:
        """Staircase pool [C]: half the motor neurons fire with the own hip, half with the other hip; within
        each half, neuron j starts j/(2m) of a period late.

        The delay is post-inhibitory: the antagonist hip drives the motor neuron's v down during its half
        (leak b = 5/s) and it then needs (v_thresh - v) / drive to reach threshold; after its first spike it
        resets to c = 0 and fires fast. Weights are scaled by the measured synaptic trace of the hip burst."""
        g = genes.copy()
        T = self.period_s
        s_hip = max(self.hip_trace(g), 1e-3)
        t = self.net.topology
        j, neurons, _ = self._pool(joint)
        m = max(len(neurons) // 2, 1)
        drive, b, vth = 300.0, 5.0, 1.0
        own_src = self.hip_r if joint.startswith("right") else self.hip
        for k, n in enumerate(neurons):
            half, jj = divmod(k, m)
            delay = jj / (2.0 * m) * T + 0.005
            v_inf = (vth - drive * delay) / (1.0 - math.exp(-b * T / 2.0))
            w_on, w_off = drive / s_hip, v_inf * b / s_hip
            grp = t.neuron_group[t.index(n)]
            for p, v in (("a", 1e-3), ("b", b), ("ginc", 1e-3), ("d", -1.0), ("tau", 0.3 * T), ("v_thresh", vth)):
                g[self.net.gene(f"{grp}.{p}")] = v
            for pre, post, w in t.edges:
                if post != n or pre not in (self.hip, self.hip_r):
                    continue
                on_half = (pre == own_src) == (half == 0)
                g[self.net.gene(f"w.{w}")] = w_on if on_half else w_off
        return g

    def _set_gains(self, genes: np.ndarray, joint: str, coefs: np.ndarray) -> None:
        j = next(jj for jj in self.net.topology.joints if jj.name == joint)
        for (_, gain), c in zip(j.terms, coefs[:-1]):
            genes[self.net.gene(f"gain.{gain}")] = c
        genes[self.net.gene(f"offset.{j.offset}")] = coefs[-1]

    def run_profile(self, genes: np.ndarray, hip_ref_deg: np.ndarray, knee_ref_deg: np.ndarray,
                    hip_joint: str = "left_hip", knee_joint: str = "left_knee") -> tuple[np.ndarray, list[StageResult], dict]:
        """Hip stage, then knee stage (each <= 20 generations, stop < 7.5 deg^2), gains by least squares.

        The hip stage also picks where the hip onset sits in the reference cycle (best circular shift).
        The knee stage scores min over shifts of max(hip MSE, knee MSE), so both joints meet the threshold
        at one common alignment; the hip pool stays fixed in the knee stage."""
        g = genes.copy()
        info: dict = {}
        results = []

        # --- hip
        j, _, idx = self._pool(hip_joint)
        g = self.profile_trial(g, hip_joint)

        def hip_batch(full: np.ndarray) -> np.ndarray:
            rates, ok = self.joint_terms(full, hip_joint)
            return np.array([fit.fit_gains(rates[p], hip_ref_deg)[0].min() if ok[p] else np.inf
                             for p in range(full.shape[0])])

        rates0, _ = self.joint_terms(g, hip_joint)
        mse0, coef0 = fit.fit_gains(rates0[0], hip_ref_deg)
        info["pre"] = {"hip_shift": int(np.argmin(mse0)), "hip_deg": None}
        g_pre = g.copy()
        self._set_gains(g_pre, hip_joint, coef0[int(np.argmin(mse0))])
        g, res = self._run("profile_hip", g, idx, g[idx], hip_batch)
        results.append(res)
        rates, _ = self.joint_terms(g, hip_joint)
        hip_mse_all, hip_coefs = fit.fit_gains(rates[0], hip_ref_deg)

        # --- knee
        j, _, idx = self._pool(knee_joint)
        g = self.profile_trial(g, knee_joint)

        def knee_batch(full: np.ndarray) -> np.ndarray:
            rates, ok = self.joint_terms(full, knee_joint)
            return np.array([np.maximum(hip_mse_all, fit.fit_gains(rates[p], knee_ref_deg)[0]).min() if ok[p]
                             else np.inf for p in range(full.shape[0])])

        rates0, _ = self.joint_terms(g, knee_joint)
        kmse0, kcoef0 = fit.fit_gains(rates0[0], knee_ref_deg)
        s_pre = info["pre"]["hip_shift"]
        self._set_gains(g_pre, knee_joint, kcoef0[s_pre])
        g_pre[idx] = g[idx]
        g, res = self._run("profile_knee", g, idx, g[idx], knee_batch)
        results.append(res)
        rates, _ = self.joint_terms(g, knee_joint)
        knee_mse_all, knee_coefs = fit.fit_gains(rates[0], knee_ref_deg)
        shift = int(np.argmin(np.maximum(hip_mse_all, knee_mse_all)))
        self._set_gains(g, hip_joint, hip_coefs[shift])
        self._set_gains(g, knee_joint, knee_coefs[shift])
        info.update(shift=shift, mse_hip_deg2=float(hip_mse_all[shift]), mse_knee_deg2=float(knee_mse_all[shift]),
                    pre_genes=g_pre, pre_mse_hip_deg2=float(mse0[s_pre]), pre_mse_knee_deg2=float(kmse0[s_pre]))
        info["pre"]["hip_deg"] = None
        return g, results, info


class EvolutionError(RuntimeError):
    """A stage found no acceptable network (e.g. none of the population oscillates)."""


@dataclass
class EvolveResult:
    """Outcome of `evolve`: the parameter file object plus what was measured."""

    params: "object"
    stages: list[StageResult]
    frequency_hz: float          # 1 / mean interval of CPG1 burst onsets
    frequency_paper_hz: float    # seed A's f = 1 / (pulse_width(CPG1) + pulse_width(CPG2))
    phase_deg: float
    mse_hip_deg2: float | None = None
    mse_knee_deg2: float | None = None
    profile: dict | None = None  # shift, pre-evolution genes and MSEs (for Fig. 7b)
    reference: dict | None = None  # the params file's "achieved" block (includes the 0.1 ms re-check)

    def to_json(self) -> dict:
        out = {"stages": [s.to_dict() for s in self.stages], "frequency_hz": self.frequency_hz,
               "frequency_paper_hz": self.frequency_paper_hz, "phase_deg": self.phase_deg}
        if self.mse_hip_deg2 is not None:
            out.update(mse_hip_deg2=self.mse_hip_deg2, mse_knee_deg2=self.mse_knee_deg2)
        if self.reference is not None:
            out.update({k: self.reference[k] for k in ("frequency_hz_at_reference_dt", "phase_deg_at_reference_dt")})
        return out


def check_targets(freq_hz: float, phase_deg: float) -> None:
    """ValueError naming what is allowed when a target is out of the network's range."""
    lo, hi = FREQ_RANGE_HZ
    if not (math.isfinite(freq_hz) and lo <= freq_hz <= hi):
        raise ValueError(f"frequency {freq_hz} Hz is outside what the network reaches: {lo}..{hi} Hz")
    if not (math.isfinite(phase_deg) and 1.0 <= phase_deg <= 175.0):
        raise ValueError(f"phase {phase_deg} deg is not allowed: the knee must lag the hip by 1..175 deg")


def evolve(freq_hz: float, phase_deg: float, profile=None, seed: int = 0, topology: str = "redbot",
           dt_s: float = ifa.DEFAULTS.dt_s, backend: str = "numba",
           on_generation: Callable[[str, GenerationReport], None] | None = None,
           period_term: bool = False) -> EvolveResult:
    """Run the stages (frequency, gait, and with a gait profile the hip and knee profile stages)."""
    from controller.spiking.network import load_topology
    from controller.spiking.params import NetworkParams, default_servo_map

    check_targets(freq_hz, phase_deg)
    net = Network(load_topology(topology))
    ev = StagedEvolution(net, freq_hz, phase_deg, seed=seed, dt_s=dt_s, backend=backend, on_generation=on_generation,
                         period_term=period_term)
    g, r_freq = ev.run_frequency(net.default_genes)
    if r_freq.fitness >= fit.NO_OSCILLATION_S2:
        raise EvolutionError(f"no network of the population oscillates at {freq_hz} Hz (best fitness {r_freq.fitness:.3g})")
    g, r_gait = ev.run_gait(g)
    if r_gait.fitness >= fit.KNEE_LEADS_DEG2:
        raise EvolutionError(f"no network has a knee burst that lags the hip (best gait fitness {r_gait.fitness:.3g})")
    stages = [r_freq, r_gait]
    prof_info = None
    mse_hip = mse_knee = None
    if profile is not None:
        hip_ref, knee_ref = profile.resample(fit.N_PROFILE)
        g, rs, prof_info = ev.run_profile(g, hip_ref, knee_ref)
        stages += rs
        mse_hip, mse_knee = prof_info["mse_hip_deg2"], prof_info["mse_knee_deg2"]
    m = ev.measure(g)[0]
    hc = m["hc"]
    # The same network at the 0.1 ms reference step, so every run states how much its 1 ms result moves.
    ref = StagedEvolution(net, freq_hz, phase_deg, dt_s=REFERENCE_DT_S, backend=backend).measure(g)[0]
    achieved = {"frequency_hz": hc.frequency_hz, "frequency_paper_hz": hc.frequency_paper_hz,
                "phase_deg": m["phase_deg"], "mse_hip_deg2": mse_hip, "mse_knee_deg2": mse_knee,
                "reference_dt_s": REFERENCE_DT_S,
                "frequency_hz_at_reference_dt": ref["hc"].frequency_hz if ref["hc"].oscillates else None,
                "phase_deg_at_reference_dt": ref["phase_deg"] if math.isfinite(ref["phase_deg"]) else None}
    target = {"frequency_hz": freq_hz, "phase_deg": phase_deg,
              "profile": None if profile is None else profile.source, "period_term": period_term}
    if prof_info is not None:
        target["profile_shift_samples"] = prof_info["shift"]
    params = NetworkParams(topology=net.topology, genes=g, t_reset_s=ev.t_reset_s, dt_s=dt_s,
                           topology_ref=topology if not topology.endswith(".json") else None,
                           target=target, achieved=achieved, servo_map=default_servo_map(net.topology),
                           stages=[s.to_dict() for s in stages], seed=seed)
    return EvolveResult(params=params, stages=stages, frequency_hz=hc.frequency_hz,
                        frequency_paper_hz=hc.frequency_paper_hz, phase_deg=m["phase_deg"],
                        mse_hip_deg2=mse_hip, mse_knee_deg2=mse_knee, profile=prof_info,
                        reference=achieved)


SWEEP_FREQS_HZ = tuple(0.5 + 0.25 * k for k in range(13))   # seed A Figs 3 and 6
SWEEP_PHASES_DEG = (15.0, 30.0, 45.0, 60.0, 75.0, 90.0)      # seed A Fig. 5


def sweep_frequencies(freqs=SWEEP_FREQS_HZ, phase_deg: float = 45.0, seed: int = 0, topology: str = "redbot",
                      dt_s: float = ifa.DEFAULTS.dt_s, period_term: bool = False) -> list[dict]:
    """Frequency + gait stages at each frequency (Figs 3 and 6): one row per target."""
    from controller.spiking.network import load_topology

    net = Network(load_topology(topology))
    rows = []
    for f in freqs:
        ev = StagedEvolution(net, f, phase_deg, seed=seed, dt_s=dt_s, period_term=period_term)
        g, r1 = ev.run_frequency(net.default_genes)
        g, r2 = ev.run_gait(g)
        m = ev.measure(g)[0]
        rows.append({"target_hz": f, "frequency_hz": m["hc"].frequency_hz,
                     "frequency_paper_hz": m["hc"].frequency_paper_hz,
                     "duty": m["hc"].pulse_width1_s / m["hc"].period_s, "phase_deg": m["phase_deg"],
                     "frequency_generations": r1.generations, "frequency_fitness": r1.fitness,
                     "frequency_converged": r1.converged, "gait_generations": r2.generations,
                     "gait_fitness": r2.fitness, "gait_converged": r2.converged,
                     "wall_s": r1.wall_s + r2.wall_s})
    return rows


def sweep_phases(freq_hz: float = 1.0, phases=SWEEP_PHASES_DEG, seed: int = 0, topology: str = "redbot",
                 dt_s: float = ifa.DEFAULTS.dt_s, period_term: bool = False) -> list[dict]:
    """One frequency stage, then a gait stage per desired phase (Fig. 5)."""
    from controller.spiking.network import load_topology

    net = Network(load_topology(topology))
    ev0 = StagedEvolution(net, freq_hz, phases[0], seed=seed, dt_s=dt_s, period_term=period_term)
    g_freq, _ = ev0.run_frequency(net.default_genes)
    rows = []
    for ph in phases:
        ev = StagedEvolution(net, freq_hz, ph, seed=seed, dt_s=dt_s)
        g, r = ev.run_gait(g_freq)
        m = ev.measure(g)[0]
        rows.append({"target_deg": ph, "phase_deg": m["phase_deg"], "gait_generations": r.generations,
                     "gait_fitness": r.fitness, "gait_converged": r.converged, "wall_s": r.wall_s})
    return rows
