"""Staged ("hierarchical") evolution of seed A: frequency, then gait (hip-knee phase), then joint profiles.

Each stage runs the breeder GA (controller.spiking.ga) on only its own genes; the others stay as the previous
stage left them. One GA generation = one population simulation of the stage's sub-network (only the
neurons the stage's fitness reads, plus what feeds them), so a stage is fast.

A network is defined by the model, not by the integrator's step: a candidate that meets a stage's stop
threshold at the evolve step (dt_s, 1 ms by default) is re-simulated at the reference step (0.1 ms) and
scored with the worse of the two, so the GA accepts only networks that meet the seed's targets at both.

Trial solutions ("reasonable initial conditions", seed A section IV) [C]: the frequency trial is the
1 Hz half-centre of SEED-NOTES 1.2 time-scaled to the target period (ginc ~ 1/T, tau ~ T,
t_reset = T/2; a, b at twice the 1 Hz values, and ~ 1/T above 2 Hz); the knee trial rests the knee neuron
far below threshold, so the hip burst charges it in about the desired delay and it then bursts; the pools
start from a staircase of delays after their two source neurons' bursts. The GA then does the fine tuning.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controller.spiking import fitness as fit
from controller.spiking import ifa
from controller.spiking.bursts import GAP_FRACTION, detect_bursts
from controller.spiking.ga import BreederGA, GenerationReport
from controller.spiking.network import Network

FREQ_RANGE_HZ = (0.5, 3.5)
DISCARD_PERIODS = 2      # [C] start-up transient not scored
MEASURE_PERIODS = 3      # [C] periods averaged
WINDOW_MARGIN = 1.0      # [C] periods simulated after them (0.6 before version 2 lost the third burst at times)
T_RESET_FRACTION = 0.5   # seed A: t_reset ~ 50 % of the walking period
NO_RESET_T_RESET_S = 1e3  # --no-adaptation-reset (claim A11): longer than any scored window
REFERENCE_DT_S = 1e-4    # [C] the fine step every result is also checked at
VERIFY_MAX = 16          # candidates per generation re-simulated at the reference step (the best first)
PERTURBATIONS = (0.0, 0.005, -0.005)   # [C] v0 shifts (x v_thresh, a fixed pattern over the neurons) checked at the
                         # reference step: a network whose rhythm another start (or integrator) changes fails
ANGLE_SAMPLES = 360      # samples per period of the joint-angle waveforms the angle phase is read from
ANGLE_SMOOTH_S = 0.01    # [C] moving average before the angle's fastest rise is found (fitness.rise_phase)
KNEE_REST = 20.0         # [C] knee trial: rest at -KNEE_REST * v_thresh, so it bursts once it reaches threshold
RELAY = {"hip": (0.0, 40.0), "knee": (5.0, 60.0)}   # [C] no profile: (lowest angle, range) deg of the relay
RELAY_W = 3000.0         # [C] 1/s per unit trace: a relay neuron fires right after its source's first spike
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
    """(t_from_s, duration_s) of the scored window: skip DISCARD_PERIODS, score MEASURE_PERIODS, + one more
    period, so the last scored burst is complete (followed by its gap) wherever the rhythm starts."""
    return DISCARD_PERIODS * period_s, (DISCARD_PERIODS + MEASURE_PERIODS + WINDOW_MARGIN) * period_s


class StagedEvolution:
    """The three stages for one target frequency and phase on one network topology."""

    def __init__(self, network: Network, freq_hz: float, phase_deg: float, seed: int = 0, pop_size: int = 200,
                 dt_s: float = ifa.DEFAULTS.dt_s, backend: str = "numba",
                 on_generation: Callable[[str, GenerationReport], None] | None = None,
                 period_term: bool = False, t_ref_s: float = ifa.DEFAULTS.t_ref,
                 reference_dt_s: float | None = REFERENCE_DT_S, adaptation_reset: bool = True,
                 tau_s: float = ifa.DEFAULTS.tau_s, c: float = ifa.DEFAULTS.c) -> None:
        self.net = network
        self.tau_s, self.c = float(tau_s), float(c)   # synapse time constant and reset value (a file's own)
        self.period_term = period_term   # extension: also score the measured period (fitness.frequency_fitness)
        self.freq_hz = float(freq_hz)
        self.period_s = 1.0 / self.freq_hz
        self.phase_deg = float(phase_deg)
        self.t_reset_s = T_RESET_FRACTION * self.period_s if adaptation_reset else NO_RESET_T_RESET_S
        self.t_ref_s = float(t_ref_s)
        self.dt_s = dt_s
        self.reference_dt_s = reference_dt_s
        self.verify = reference_dt_s is not None and reference_dt_s < dt_s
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
        self.knee_r = roles.get("knee_right")
        self.v0_shift = 0.0   # the start-state perturbation simulate() applies (PERTURBATIONS)
        self._v0_pattern = {name: 2.0 * ((0.6180339887 * (k + 1)) % 1.0) - 1.0
                            for k, name in enumerate(network.topology.neurons)}   # fixed, in [-1, 1]

    @property
    def min_isi_s(self) -> float:
        """Inter-spike intervals below 1.5 steps are not resolved by the fixed step (fitness.half_centre)."""
        return 1.5 * self.dt_s

    # ---------------------------------------------------------------- simulation helpers
    def simulate(self, genes: np.ndarray, neurons, dt_s: float | None = None) -> tuple[ifa.Spikes, list[str]]:
        dt = self.dt_s if dt_s is None else dt_s
        pop, names = self.net.population(genes, self.t_reset_s, neurons=neurons, tau_s=self.tau_s, c=self.c,
                                         t_ref_s=self.t_ref_s)
        if self.v0_shift:
            pop.v0 = pop.v0 + self.v0_shift * np.array([self._v0_pattern[n] for n in names])
        _, duration = window(self.period_s)
        return ifa.simulate(pop, duration, dt, backend=self.backend,
                            max_rate_hz=1.0 / max(self.t_ref_s, dt) + 10.0), names

    def _half_centre(self, sp: ifa.Spikes, names: list[str], p: int, dt: float) -> fit.HalfCentre:
        t_from, _ = window(self.period_s)
        return fit.half_centre(sp.train(p, names.index(self.hip)), sp.train(p, names.index(self.hip_r)),
                               self.period_s, t_from, sp.duration_s, 1.5 * dt)

    def _knee_phase(self, hc: fit.HalfCentre, sp: ifa.Spikes, names: list[str], p: int
                    ) -> tuple[float, bool, np.ndarray]:
        """(mean onset phase deg, knee leads, the phase of every scored period)."""
        t_from, _ = window(self.period_s)
        phases, leads = fit.knee_phases_deg(hc, sp.train(p, names.index(self.knee)), self.period_s, t_from,
                                            sp.duration_s)
        return (float(phases.mean()) if phases.size else float("nan")), leads, phases

    def measure(self, genes: np.ndarray, dt_s: float | None = None) -> list[dict]:
        """Half-centre and knee measurements of each row of genes (at dt_s, default the evolve step)."""
        dt = self.dt_s if dt_s is None else dt_s
        genes = np.atleast_2d(genes)
        sp, names = self.simulate(genes, self.net.topology.upstream([self.hip, self.hip_r, self.knee]), dt)
        out = []
        for p in range(genes.shape[0]):
            hc = self._half_centre(sp, names, p, dt)
            phase, leads, phases = self._knee_phase(hc, sp, names, p)
            out.append({"hc": hc, "phase_deg": phase, "knee_leads": leads,
                        "frequency_fitness": fit.frequency_fitness(hc, self.period_s, self.period_term),
                        "gait_fitness": fit.gait_fitness(phases, leads, self.phase_deg)})
        return out

    def _verified(self, scores: np.ndarray, stop: float, at_reference: Callable[[np.ndarray], np.ndarray]
                  ) -> np.ndarray:
        """The stage fitness: scores at the evolve step; the best candidates under the stop threshold (at most
        VERIFY_MAX) are re-simulated at the reference step, from the nominal start and from each perturbed one
        (PERTURBATIONS), and get the worst of their scores; the other candidates under it get stop + score
        (kept as parents, never accepted unchecked)."""
        f = np.array(scores, dtype=np.float64)
        if not self.verify:
            return f
        ok = np.nonzero(f < stop)[0]
        if ok.size == 0:
            return f
        ok = ok[np.argsort(f[ok], kind="stable")]
        chk, rest = ok[:VERIFY_MAX], ok[VERIFY_MAX:]
        for shift in PERTURBATIONS:
            self.v0_shift = shift
            try:
                f[chk] = np.maximum(f[chk], np.asarray(at_reference(chk), dtype=np.float64))
            finally:
                self.v0_shift = 0.0
        f[rest] = stop + f[rest]
        return f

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

    def source_bursts(self, genes: np.ndarray, neuron: str) -> tuple[float, float, np.ndarray, np.ndarray]:
        """(mean synaptic trace s during the bursts, mean burst width s, onsets, ends) of one neuron in the
        scored window of the first network of genes."""
        sp, names = self.simulate(np.atleast_2d(genes)[:1], self.net.topology.upstream([neuron]))
        t_from, _ = window(self.period_s)
        b = detect_bursts(sp.train(0, names.index(neuron)), GAP_FRACTION * self.period_s, t_from, sp.duration_s)
        if len(b) == 0 or b.width_s.sum() <= 0:   # no bursts: assume the ~130 Hz neuron of seed A
            return 130.0 * ifa.DEFAULTS.tau_s, 0.5 * self.period_s, b.onset_s, b.end_s
        trace = float((b.n_spikes - 1).sum() / b.width_s.sum() * ifa.DEFAULTS.tau_s)
        return trace, float(b.width_s.mean()), b.onset_s, b.end_s

    def hip_trace(self, genes: np.ndarray) -> float:
        """Mean synaptic trace s of the left hip neuron during its bursts (rate in burst * tau_s)."""
        return self.source_bursts(genes, self.hip)[0]

    def gait_trial(self, genes: np.ndarray) -> np.ndarray:
        """Knee neuron at rest far below threshold (a / b = -KNEE_REST v_thresh, relaxed within a third of a
        period); the hip burst's drive w s charges it to threshold in the desired delay, after which it resets
        to c = 0, much nearer threshold, and bursts until the hip burst ends."""
        g = genes.copy()
        T = self.period_s
        delay = self.phase_deg / 360.0 * T
        s_mean = self.hip_trace(g)
        b, vth = 6.0 / T, 1.0
        drive = b * vth * (1.0 + KNEE_REST) / (1.0 - math.exp(-b * delay))   # w s that reaches vth at `delay`
        for p, v in (("a", -KNEE_REST * b * vth), ("b", b), ("ginc", 0.5 / T), ("d", -1.0), ("tau", 0.5 * T),
                     ("v_thresh", vth)):
            g[self.net.gene(f"knee.{p}")] = v
        g[self.net.gene("w.w_knee")] = drive / s_mean
        return g

    # ---------------------------------------------------------------- stages
    def _frequency_scores(self, full: np.ndarray, dt: float) -> np.ndarray:
        """Seed A's frequency fitness; a network outside claim A1's tolerances scores at least the stop value."""
        sp, names = self.simulate(full, self.net.topology.upstream([self.hip, self.hip_r]), dt)
        stop = STAGE_LIMITS["frequency"][1]
        out = np.empty(full.shape[0])
        for p in range(full.shape[0]):
            hc = self._half_centre(sp, names, p, dt)
            out[p] = fit.frequency_fitness(hc, self.period_s, self.period_term)
            if math.isfinite(out[p]) and not fit.within_tolerance(hc, self.period_s):
                out[p] += stop
        return out

    def run_frequency(self, genes: np.ndarray, trial: np.ndarray | None = None) -> tuple[np.ndarray, StageResult]:
        """Frequency stage on the 7 shared half-centre genes; `trial` (full genome) overrides the scaled trial."""
        idx = np.concatenate([self.net.genes_of(["osc."]), [self.net.gene("w.w_osc")]])
        stop = STAGE_LIMITS["frequency"][1]

        def batch(full: np.ndarray) -> np.ndarray:
            return self._verified(self._frequency_scores(full, self.dt_s), stop,
                                  lambda rows: self._frequency_scores(full[rows], self.reference_dt_s))

        trial = self.frequency_trial(genes) if trial is None else np.asarray(trial, dtype=np.float64).copy()
        return self._run("frequency", trial, idx, trial[idx], batch)

    def _gait_scores(self, full: np.ndarray, dt: float) -> np.ndarray:
        sp, names = self.simulate(full, self.net.topology.upstream([self.hip, self.hip_r, self.knee]), dt)
        out = np.empty(full.shape[0])
        for p in range(full.shape[0]):
            _, leads, phases = self._knee_phase(self._half_centre(sp, names, p, dt), sp, names, p)
            out[p] = fit.gait_fitness(phases, leads, self.phase_deg)
        return out

    def run_gait(self, genes: np.ndarray) -> tuple[np.ndarray, StageResult]:
        """Gait stage on the 7 shared knee-neuron genes (CPG3/CPG4 and their input weight)."""
        idx = np.concatenate([self.net.genes_of(["knee."]), [self.net.gene("w.w_knee")]])
        stop = STAGE_LIMITS["gait"][1]

        def batch(full: np.ndarray) -> np.ndarray:
            return self._verified(self._gait_scores(full, self.dt_s), stop,
                                  lambda rows: self._gait_scores(full[rows], self.reference_dt_s))

        trial = self.gait_trial(genes)
        return self._run("gait", trial, idx, trial[idx], batch)

    # ---------------------------------------------------------------- joint profiles
    def _joint(self, joint: str):
        return next(jj for jj in self.net.topology.joints if jj.name == joint)

    def _phase_rates(self, sp: ifa.Spikes, names: list[str], p: int, joint, dt: float, n: int
                     ) -> np.ndarray | None:
        """Phase-averaged filtered rates (n_terms, n) of a joint's terms over one period from CPG1's burst
        onsets, or None (no oscillation, or a term neuron firing faster than the step resolves)."""
        from controller.spiking.stepper import lpf_sample

        t_from, _ = window(self.period_s)
        on = detect_bursts(sp.train(p, names.index(self.hip)), GAP_FRACTION * self.period_s, t_from,
                           sp.duration_s).onset_s
        if on.size < 2:
            return None
        trains = [sp.train(p, names.index(neuron)) for neuron, _ in joint.terms]
        if fit.max_rate_hz(trains, t_from) * 1.5 * dt > 1.0:   # the step-artefact rule, on the pool too
            return None
        period = float(np.diff(on).mean())
        starts = on[on + period <= sp.duration_s][:MEASURE_PERIODS]
        if starts.size == 0:
            return None
        ts = (starts[:, None] + period * np.arange(n)[None, :] / n).ravel()
        return np.stack([lpf_sample(tr, ts, joint.lpf_tau_s).reshape(starts.size, n).mean(axis=0) for tr in trains])

    def joint_terms(self, genes: np.ndarray, joint: str, dt_s: float | None = None, n: int = fit.N_PROFILE
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-network phase-averaged filtered rates of each term of `joint` over one period.

        Returns (rates (P, n_terms, n) in Hz, ok (P,) bool: the network oscillates)."""
        dt = self.dt_s if dt_s is None else dt_s
        genes = np.atleast_2d(genes)
        j = self._joint(joint)
        sp, names = self.simulate(genes, self.net.topology.upstream([self.hip] + [m for m, _ in j.terms]), dt)
        rates = np.full((genes.shape[0], len(j.terms), n), np.nan)
        ok = np.zeros(genes.shape[0], dtype=bool)
        for p in range(genes.shape[0]):
            r = self._phase_rates(sp, names, p, j, dt, n)
            if r is not None:
                rates[p], ok[p] = r, True
        return rates, ok

    def _coefs(self, genes_row: np.ndarray, joint: str) -> np.ndarray:
        j = self._joint(joint)
        return np.array([genes_row[self.net.gene(f"gain.{g}")] for _, g in j.terms]
                        + [genes_row[self.net.gene(f"offset.{j.offset}")]])

    def joint_profile(self, genes: np.ndarray, joint: str, dt_s: float | None = None, n: int = fit.N_PROFILE
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Per-network one-period joint angle (deg), (P, n), NaN where no oscillation."""
        genes = np.atleast_2d(genes)
        rates, ok = self.joint_terms(genes, joint, dt_s, n)
        out = np.full((genes.shape[0], n), np.nan)
        for p in np.nonzero(ok)[0]:
            out[p] = fit.apply_gains(rates[p], self._coefs(genes[p], joint))
        return out, ok

    def _pool(self, joint: str):
        """(joint, term neurons, gene indices of their groups and incoming weights) of a joint."""
        t = self.net.topology
        j = self._joint(joint)
        neurons = [n for n, _ in j.terms]
        groups = sorted({t.neuron_group[t.index(n)] for n in neurons})
        weights = sorted({w for pre, post, w in t.edges if post in neurons})
        idx = np.concatenate([self.net.genes_of([f"{g}." for g in groups]),
                              [self.net.gene(f"w.{w}") for w in weights]]).astype(np.int64)
        return j, neurons, idx

    def pool_sources(self, joint: str) -> tuple[str, str | None]:
        """(own, antagonist) source neurons of a joint's pool: the side's hip or knee neuron (topology roles)
        and the other side's, among the neurons that feed the pool."""
        t = self.net.topology
        _, neurons, _ = self._pool(joint)
        pres = {pre for pre, post, _ in t.edges if post in neurons}
        side, kind = joint.split("_", 1)
        other = "right" if side == "left" else "left"
        roles = t.roles
        for k in (kind, "hip"):
            own = roles.get(f"{k}_{side}")
            if own in pres:
                anta = roles.get(f"{k}_{other}")
                return own, anta if anta in pres else None
        raise ValueError(f"joint {joint!r}: its pool has no hip or knee role neuron among its inputs {sorted(pres)}")

    def profile_trial(self, genes: np.ndarray, joint: str, drive: float = 300.0) -> np.ndarray:
        """Staircase pool [C]: half the motor neurons fire with the pool's own source neuron, half with the
        antagonist; within each half, neuron j starts j/m of the source's burst width late (m per half).

        The delay is post-inhibitory: during the antagonist's burst v relaxes towards a negative v_inf (leak
        b = 5/s), then it needs (v_thresh - v) / drive from the source's onset to reach threshold; after its
        first spike it resets to c = 0 and fires fast. Weights are scaled by the measured synaptic traces."""
        g = genes.copy()
        t = self.net.topology
        _, neurons, _ = self._pool(joint)
        own, anta = self.pool_sources(joint)
        info = {n: self.source_bursts(g, n) for n in (own, anta) if n is not None}

        def gap(on_src: str, off_src: str) -> tuple[float, float]:
            """(antagonist's burst width, mean silence from its burst end to the next source onset)."""
            _, w_off, _, ends = info[off_src]
            _, _, onsets, _ = info[on_src]
            gaps = [float(onsets[onsets > e][0] - e) for e in ends if (onsets > e).any()]
            return w_off, (float(np.mean(gaps)) if gaps else 0.0)

        m = max(len(neurons) // 2, 1)
        b, vth = 5.0, 1.0
        for k, n in enumerate(neurons):
            half, jj = divmod(k, m)
            on_src, off_src = (own, anta) if half == 0 else (anta, own)
            if on_src is None:
                on_src, off_src = own, None
            s_on, w_on_burst = info[on_src][0], info[on_src][1]
            delay = jj / m * w_on_burst + 0.005
            if off_src is not None:
                w_off, silence = gap(on_src, off_src)
                v_inf = (vth - drive * delay) / ((1.0 - math.exp(-b * w_off)) * math.exp(-b * silence))
            grp = t.neuron_group[t.index(n)]
            for p, v in (("a", 1e-3), ("b", b), ("ginc", 1e-3), ("d", -1.0), ("tau", 0.3 * self.period_s),
                         ("v_thresh", vth)):
                g[self.net.gene(f"{grp}.{p}")] = v
            for pre, post, w in t.edges:
                if post != n:
                    continue
                if pre == on_src:
                    g[self.net.gene(f"w.{w}")] = drive / max(s_on, 1e-3)
                elif pre == off_src:
                    g[self.net.gene(f"w.{w}")] = v_inf * b / max(info[off_src][0], 1e-3)
        return g

    def _set_gains(self, genes: np.ndarray, joint: str, coefs: np.ndarray) -> None:
        j = self._joint(joint)
        for (_, gain), c in zip(j.terms, coefs[:-1]):
            genes[self.net.gene(f"gain.{gain}")] = c
        genes[self.net.gene(f"offset.{j.offset}")] = coefs[-1]

    def relay_readout(self, genes: np.ndarray, hip_joint: str = "left_hip", knee_joint: str = "left_knee"
                      ) -> np.ndarray:
        """Joint angles without a profile stage (the paper's Fig. 7a situation) [C]: in each pool one motor neuron
        relays the pool's own source neuron, the others stay silent. A relay neuron has no tonic drive and a
        fixed strong weight (RELAY_W per unit of the source's trace), so it fires within a fraction of a
        millisecond of its source's first spike and then near 1 / t_ref whatever the source's rate. Each joint
        flexes with its own CPG neuron's burst (hip: CPG1, knee: CPG3; RELAY gives the angle ranges), so the
        joint angles carry the same timing, and the same hip-to-knee phase, as the neurons."""
        g = genes.copy()
        t = self.net.topology
        for joint, kind in ((hip_joint, "hip"), (knee_joint, "knee")):
            _, neurons, _ = self._pool(joint)
            own, _ = self.pool_sources(joint)
            relays = {neurons[0]: own}
            for n in neurons:
                grp = t.neuron_group[t.index(n)]
                for p, v in (("a", 0.0), ("b", 5.0), ("ginc", 0.0), ("d", -1.0), ("tau", 0.3 * self.period_s),
                             ("v_thresh", 1.0)):
                    g[self.net.gene(f"{grp}.{p}")] = v
                for pre, post, w in t.edges:
                    if post == n:
                        g[self.net.gene(f"w.{w}")] = RELAY_W if relays.get(n) == pre else 0.0
            rates, ok = self.joint_terms(g, joint)
            coefs = np.zeros(len(neurons) + 1)
            if ok[0]:
                wave = rates[0, 0]
                lo, span = RELAY[kind]
                gain = span / max(float(np.ptp(wave)), 1e-9)
                coefs[0] = gain
                coefs[-1] = lo - gain * float(wave.min())
            self._set_gains(g, joint, coefs)
        return g

    def _profile_stage(self, g: np.ndarray, joint: str, ref: np.ndarray, stage: str,
                       floor: np.ndarray | None = None, floor_ref: np.ndarray | None = None):
        """One profile stage on a joint's pool (from its staircase trial): every candidate is scored with its
        least-squares gains at its best shift of max(floor, MSE) (floor: the other joint's MSE per shift, so
        both meet the threshold at one alignment), and checked at the reference step with the same gains at
        the same shift. Returns (genes, StageResult, MSE and coefs per shift at the evolve step, MSE per shift
        at the reference step (None without the check), the trial's MSE per shift and coefs)."""
        ref_dt = self.reference_dt_s
        _, _, idx = self._pool(joint)
        g = self.profile_trial(g, joint)
        stop = STAGE_LIMITS[stage][1]

        def batch(full: np.ndarray) -> np.ndarray:
            rates, ok = self.joint_terms(full, joint)
            best = []
            for p in range(full.shape[0]):
                if not ok[p]:
                    best.append((np.inf, 0, None))
                    continue
                mse, coefs = fit.fit_gains(rates[p], ref)
                score = mse if floor is None else np.maximum(floor, mse)
                s = int(np.argmin(score))
                best.append((float(score[s]), s, coefs[s]))

            def at_ref(rows: np.ndarray) -> np.ndarray:
                rr, rok = self.joint_terms(full[rows], joint, ref_dt)
                out = np.full(rows.size, np.inf)
                for k, r in enumerate(rows):
                    _, s, coefs = best[r]
                    if rok[k]:
                        out[k] = fit.profile_mse(fit.apply_gains(rr[k], coefs), ref, shift=s)[0]
                        if floor_ref is not None:
                            out[k] = max(out[k], floor_ref[s])
                return out

            return self._verified([b[0] for b in best], stop, at_ref)

        rates0, _ = self.joint_terms(g, joint)
        trial_mse, trial_coefs = fit.fit_gains(rates0[0], ref)
        g, res = self._run(stage, g, idx, g[idx], batch)
        rates, _ = self.joint_terms(g, joint)
        mse_all, coefs_all = fit.fit_gains(rates[0], ref)
        ref_all = None
        if self.verify:   # the final pool with each shift's gains at the reference step
            rr, rok = self.joint_terms(g, joint, ref_dt)
            ref_all = np.array([fit.profile_mse(fit.apply_gains(rr[0], coefs_all[s]), ref, shift=s)[0]
                                if rok[0] else np.inf for s in range(ref.size)])
        return g, res, mse_all, coefs_all, ref_all, trial_mse, trial_coefs

    def run_profile(self, genes: np.ndarray, hip_ref_deg: np.ndarray, knee_ref_deg: np.ndarray,
                    hip_joint: str = "left_hip", knee_joint: str = "left_knee") -> tuple[np.ndarray, list[StageResult], dict]:
        """Knee stage, then hip stage (each <= 20 generations, stop < 7.5 deg^2), gains by least squares.

        The knee stage also picks where the hip onset sits in the reference cycle (best circular shift) [C]:
        the knee pool's sources (the knee neurons) are active for only part of the cycle, so the knee
        constrains the alignment most; the hip pool (fed by the half-centre, active all cycle) then fits at it.
        The hip stage scores min over shifts of max(knee MSE, hip MSE), so both joints meet the threshold at
        one common alignment; the knee pool stays fixed in the hip stage. Gains fitted at the evolve step are
        the network's: the reference-step check scores the same gains at the same shift."""
        g = genes.copy()
        g, r_knee, knee_mse_all, knee_coefs, knee_ref_all, kmse0, kcoef0 = self._profile_stage(
            g, knee_joint, knee_ref_deg, "profile_knee")
        g, r_hip, hip_mse_all, hip_coefs, _, hmse0, hcoef0 = self._profile_stage(
            g, hip_joint, hip_ref_deg, "profile_hip", floor=knee_mse_all, floor_ref=knee_ref_all)
        s_pre = int(np.argmin(np.maximum(kmse0, hmse0)))
        g_pre = self.profile_trial(self.profile_trial(genes, knee_joint), hip_joint)   # the trial pools, best gains
        self._set_gains(g_pre, knee_joint, kcoef0[s_pre])
        self._set_gains(g_pre, hip_joint, hcoef0[s_pre])
        shift = int(np.argmin(np.maximum(hip_mse_all, knee_mse_all)))
        self._set_gains(g, hip_joint, hip_coefs[shift])
        self._set_gains(g, knee_joint, knee_coefs[shift])
        info = {"shift": shift, "mse_hip_deg2": float(hip_mse_all[shift]), "mse_knee_deg2": float(knee_mse_all[shift]),
                "pre_genes": g_pre, "pre_mse_hip_deg2": float(hmse0[s_pre]), "pre_mse_knee_deg2": float(kmse0[s_pre]),
                "pre": {"hip_shift": s_pre}}
        return g, [r_knee, r_hip], info

    # ---------------------------------------------------------------- what a network achieves
    def figures(self, genes_row: np.ndarray, dt_s: float, hip_ref_deg: np.ndarray | None = None,
                knee_ref_deg: np.ndarray | None = None, shift: int = 0, hip_joint: str = "left_hip",
                knee_joint: str = "left_knee") -> dict:
        """Every figure of one network at one step, from one simulation of the whole network: frequency
        (onset-to-onset and seed A's), duty, hip-knee onset phase, the same phase on the joint angles, the
        profile MSEs (with a reference), and the fastest neuron that feeds a joint."""
        genes = np.atleast_2d(genes_row)[:1]
        sp, names = self.simulate(genes, None, dt_s)
        t_from, _ = window(self.period_s)
        hc = self._half_centre(sp, names, 0, dt_s)
        phase, leads, phases = self._knee_phase(hc, sp, names, 0)
        feeds = self.net.joint_neurons()
        out = {"frequency_hz": hc.frequency_hz if hc.oscillates else None,
               "frequency_paper_hz": hc.frequency_paper_hz if hc.oscillates else None,
               "duty": hc.pulse_width1_s / self.period_s if hc.oscillates else None,
               "phase_deg": phase if math.isfinite(phase) else None, "knee_leads": leads,
               "frequency_fitness": fit.frequency_fitness(hc, self.period_s, self.period_term),
               "gait_fitness": fit.gait_fitness(phases, leads, self.phase_deg),
               "within_a1_tolerance": fit.within_tolerance(hc, self.period_s),
               "max_rate_hz": fit.max_rate_hz([sp.train(0, names.index(n)) for n in feeds], t_from)}
        waves = {}
        for joint, ref, key in ((hip_joint, hip_ref_deg, "hip"), (knee_joint, knee_ref_deg, "knee")):
            j = self._joint(joint)
            fine = self._phase_rates(sp, names, 0, j, dt_s, ANGLE_SAMPLES)
            waves[key] = None if fine is None else fit.apply_gains(fine, self._coefs(genes[0], joint))
            if ref is not None:
                r = self._phase_rates(sp, names, 0, j, dt_s, fit.N_PROFILE)
                out[f"mse_{key}_deg2"] = (None if r is None else
                                         fit.profile_mse(fit.apply_gains(r, self._coefs(genes[0], joint)), ref,
                                                         shift=shift)[0])
        smooth = max(1, int(round(ANGLE_SMOOTH_S / self.period_s * ANGLE_SAMPLES)))
        lag = (fit.angle_lag_deg(waves["hip"], waves["knee"], smooth) if waves["hip"] is not None
               and waves["knee"] is not None else float("nan"))
        out["angle_phase_deg"] = lag if math.isfinite(lag) else None
        return out


class EvolutionError(RuntimeError):
    """A stage found no acceptable network (e.g. none of the population oscillates)."""


# the figures evolve reports at both steps (the reference step's carry the suffix _at_reference_dt)
FIGURES = ("frequency_hz", "frequency_paper_hz", "duty", "phase_deg", "angle_phase_deg", "mse_hip_deg2",
           "mse_knee_deg2", "max_rate_hz")


def accepted(achieved: dict, target: dict) -> bool:
    """The seed's targets at both steps (and at the reference step from the perturbed starts): A1's frequency
    and duty tolerances and the frequency fitness, the phase within 1 deg (gait fitness < 1 deg^2), and with
    a profile both MSEs < 7.5 deg^2."""
    def below(key: str, limit: float) -> bool:
        v = achieved.get(key)
        return v is not None and v < limit

    ok = True
    for suffix in ("", "_at_reference_dt"):
        ok &= bool(achieved.get(f"within_a1_tolerance{suffix}"))
        ok &= below(f"frequency_fitness{suffix}", STAGE_LIMITS["frequency"][1])
        ok &= below(f"gait_fitness{suffix}", STAGE_LIMITS["gait"][1])
        if target.get("profile"):
            ok &= below(f"mse_hip_deg2{suffix}", STAGE_LIMITS["profile_hip"][1])
            ok &= below(f"mse_knee_deg2{suffix}", STAGE_LIMITS["profile_knee"][1])
    for p in achieved.get("perturbed_at_reference_dt", []):   # and from the perturbed starts
        ok &= accepted({k: v for k, v in p.items() if k != "v0_shift"} | {
            f"{k}_at_reference_dt": v for k, v in p.items() if k != "v0_shift"}, target)
    return bool(ok)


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
    reference: dict | None = None  # the params file's "achieved" block (both steps)

    def to_json(self) -> dict:
        a = self.reference or {}
        out = {"stages": [s.to_dict() for s in self.stages], "frequency_hz": self.frequency_hz,
               "frequency_paper_hz": self.frequency_paper_hz, "phase_deg": self.phase_deg}
        if self.mse_hip_deg2 is not None:
            out.update(mse_hip_deg2=self.mse_hip_deg2, mse_knee_deg2=self.mse_knee_deg2)
        for k in FIGURES:
            for key in (k, f"{k}_at_reference_dt"):
                if key in a and key not in out and (not k.startswith("mse_") or self.mse_hip_deg2 is not None):
                    out[key] = a[key]
        out.update(reference_dt_s=a.get("reference_dt_s"), accepted=a.get("accepted"),
                   adaptation_reset=a.get("adaptation_reset", True))
        return out


def check_targets(freq_hz: float, phase_deg: float) -> None:
    """ValueError naming what is allowed when a target is out of the network's range."""
    lo, hi = FREQ_RANGE_HZ
    if not (math.isfinite(freq_hz) and lo <= freq_hz <= hi):
        raise ValueError(f"frequency {freq_hz} Hz is outside what the network reaches: {lo}..{hi} Hz")
    if not (math.isfinite(phase_deg) and 1.0 <= phase_deg <= 175.0):
        raise ValueError(f"phase {phase_deg} deg is not allowed: the knee must lag the hip by 1..175 deg")


def achieved_figures(ev: StagedEvolution, genes: np.ndarray, hip_ref=None, knee_ref=None, shift: int = 0) -> dict:
    """The parameter file's `achieved` block: every figure at the evolve step and at the reference step."""
    out: dict = {}
    for dt, suffix in ((ev.dt_s, ""), (REFERENCE_DT_S, "_at_reference_dt")):
        f = ev.figures(genes, dt, hip_ref, knee_ref, shift)
        if hip_ref is None:
            f.pop("mse_hip_deg2", None)
            f.pop("mse_knee_deg2", None)
        out.update({k + suffix: v for k, v in f.items()})
    perturbed = []
    for v0_shift in PERTURBATIONS:
        if v0_shift:
            ev.v0_shift = v0_shift
            try:
                f = ev.figures(genes, REFERENCE_DT_S, hip_ref, knee_ref, shift)
            finally:
                ev.v0_shift = 0.0
            perturbed.append({"v0_shift": v0_shift, **{k: f.get(k) for k in (
                "frequency_hz", "phase_deg", "mse_hip_deg2", "mse_knee_deg2", "frequency_fitness", "gait_fitness",
                "within_a1_tolerance")}})
    out["perturbed_at_reference_dt"] = perturbed
    for k in ("mse_hip_deg2", "mse_knee_deg2", "mse_hip_deg2_at_reference_dt", "mse_knee_deg2_at_reference_dt"):
        out.setdefault(k, None)
    out["reference_dt_s"] = REFERENCE_DT_S
    out["adaptation_reset"] = ev.t_reset_s < NO_RESET_T_RESET_S
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, list):
            return [{k: clean(x) for k, x in d.items()} for d in v]
        return v

    return {k: clean(v) for k, v in out.items()}


def evolution_for(params, seed: int = 0) -> StagedEvolution:
    """The stages for a parameter file's own target and model (its step, refractory period, synapse, reset
    and adaptation reset), to measure it or to run a stage on it again."""
    target = params.target or {}
    if not target.get("frequency_hz") or target.get("phase_deg") is None:
        raise ValueError("params: no target frequency and phase to measure against")
    ev = StagedEvolution(params.network, target["frequency_hz"], target["phase_deg"], seed=seed, dt_s=params.dt_s,
                         period_term=bool(target.get("period_term")), t_ref_s=params.t_ref_s, tau_s=params.tau_s,
                         c=params.c)
    ev.t_reset_s = params.t_reset_s
    return ev


def refigured(params) -> dict:
    """The `achieved` block of a parameter file measured again for its own genes, the way evolve measures it.

    A stage outside the staged GA (the walk stage) changes profile genes, so the figures the file was made
    with no longer describe it; frequency and phase are re-measured too. `accepted` keeps its meaning: the
    seed's targets hold at both steps and every staged-GA stage converged."""
    target = params.target or {}
    ev = evolution_for(params)
    hip_ref = knee_ref = None
    if target.get("profile_hip_deg") is not None and target.get("profile_knee_deg") is not None:
        hip_ref, knee_ref = np.asarray(target["profile_hip_deg"]), np.asarray(target["profile_knee_deg"])
    achieved = achieved_figures(ev, params.genes, hip_ref, knee_ref, int(target.get("profile_shift_samples", 0)))
    staged = [s for s in params.stages if s.get("name") not in ("walk", "stretch")]
    achieved["accepted"] = accepted(achieved, target) and all(s.get("converged") for s in staged)
    return achieved


def evolve(freq_hz: float, phase_deg: float, profile=None, seed: int = 0, topology: str = "redbot",
           dt_s: float = ifa.DEFAULTS.dt_s, backend: str = "numba",
           on_generation: Callable[[str, GenerationReport], None] | None = None,
           period_term: bool = False, adaptation_reset: bool = True,
           t_ref_s: float = ifa.DEFAULTS.t_ref) -> EvolveResult:
    """Run the stages (frequency, gait, and with a gait profile the hip and knee profile stages); without a
    profile the pools get the relay readout (StagedEvolution.relay_readout)."""
    from controller.spiking.network import load_topology
    from controller.spiking.params import NetworkParams, default_servo_map

    check_targets(freq_hz, phase_deg)
    net = Network(load_topology(topology))
    ev = StagedEvolution(net, freq_hz, phase_deg, seed=seed, dt_s=dt_s, backend=backend, on_generation=on_generation,
                         period_term=period_term, adaptation_reset=adaptation_reset, t_ref_s=t_ref_s)
    g, r_freq = ev.run_frequency(net.default_genes)
    if r_freq.fitness >= fit.NO_OSCILLATION_S2:
        raise EvolutionError(f"no network of the population oscillates at {freq_hz} Hz (best fitness {r_freq.fitness:.3g})")
    g, r_gait = ev.run_gait(g)
    if r_gait.fitness >= fit.KNEE_LEADS_DEG2:
        raise EvolutionError(f"no network has a knee burst that lags the hip (best gait fitness {r_gait.fitness:.3g})")
    stages = [r_freq, r_gait]
    prof_info = None
    mse_hip = mse_knee = None
    hip_ref = knee_ref = None
    shift = 0
    if profile is not None:
        hip_ref, knee_ref = profile.resample(fit.N_PROFILE)
        g, rs, prof_info = ev.run_profile(g, hip_ref, knee_ref)
        stages += rs
        shift = prof_info["shift"]
    else:
        g = ev.relay_readout(g)
    achieved = achieved_figures(ev, g, hip_ref, knee_ref, shift)
    if profile is not None:
        mse_hip, mse_knee = achieved["mse_hip_deg2"], achieved["mse_knee_deg2"]
    target = {"frequency_hz": freq_hz, "phase_deg": phase_deg,
              "profile": None if profile is None else profile.source, "period_term": period_term}
    if prof_info is not None:   # the resampled reference itself, so the file alone re-checks its MSEs
        target.update(profile_shift_samples=shift, profile_hip_deg=hip_ref.tolist(), profile_knee_deg=knee_ref.tolist())
    achieved["accepted"] = accepted(achieved, target) and all(s.converged for s in stages)
    params = NetworkParams(topology=net.topology, genes=g, t_reset_s=ev.t_reset_s, dt_s=dt_s, t_ref_s=ev.t_ref_s,
                           topology_ref=None, topology_name=net.topology.name,
                           target=target, achieved=achieved, servo_map=default_servo_map(net.topology),
                           stages=[s.to_dict() for s in stages], seed=seed)
    return EvolveResult(params=params, stages=stages, frequency_hz=achieved["frequency_hz"],
                        frequency_paper_hz=achieved["frequency_paper_hz"], phase_deg=achieved["phase_deg"],
                        mse_hip_deg2=mse_hip, mse_knee_deg2=mse_knee, profile=prof_info, reference=achieved)


SWEEP_FREQS_HZ = tuple(0.5 + 0.25 * k for k in range(13))   # seed A Figs 3 and 6
SWEEP_PHASES_DEG = (15.0, 30.0, 45.0, 60.0, 75.0, 90.0)      # seed A Fig. 5


def _sweep_row(ev: StagedEvolution, g: np.ndarray) -> dict:
    """The half-centre and phase figures of one evolved network at the evolve and the reference step."""
    row = {}
    for dt, suffix in ((ev.dt_s, ""), (REFERENCE_DT_S, "_at_reference_dt")):
        m = ev.measure(g, dt)[0]
        hc = m["hc"]
        row.update({f"frequency_hz{suffix}": hc.frequency_hz, f"frequency_paper_hz{suffix}": hc.frequency_paper_hz,
                    f"duty{suffix}": hc.pulse_width1_s / hc.period_s, f"phase_deg{suffix}": m["phase_deg"]})
    return row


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
        rows.append({"target_hz": f, **_sweep_row(ev, g),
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
        row = _sweep_row(ev, g)
        rows.append({"target_deg": ph, "phase_deg": row["phase_deg"],
                     "phase_deg_at_reference_dt": row["phase_deg_at_reference_dt"], "gait_generations": r.generations,
                     "gait_fitness": r.fitness, "gait_converged": r.converged, "wall_s": r.wall_s})
    return rows
