"""Seed B pipeline (Lu & Tian 2015): oscillator analysis -> six-CPG ring -> gait plan + xed/xsd grid search ->
six parallel CA-CMACs (one per joint, 2-D input from that joint's oscillator, see CMAC_INPUTS) -> planned angles,
then the gait rebuilt from the CMAC angles and its ZMP. Pure computation; `run(config)` returns a SeedBResult whose `summary()` is the CLI's JSON.

Sampling: one gait cycle 2 Tc = 301 planned samples (end excluded, so sample i and i + 301 share a phase). The
ring runs at its own measured period T_ring (H10 tunes it to 2 Tc) and is sampled at T_ring / 301, so its 602
samples are exactly two cycles: the first 301 train the CMACs against the 301 planned angles, the second 301 test.
The learned gait keeps the planned hip path and rebuilds the legs from the six test-cycle CMAC angles by forward
kinematics (the CMACs give joint angles only).

Per-tick API for a controller (e.g. a future `--cpg matsuoka`): `SeedBModel` (trained once by `train_model`)
with `planned_angles_at(t_s)`, `cmac_angles_at(t_s)`, `planned_pulses(t_s, cals)` / `cmac_pulses(t_s, cals)`,
and `CmacGaitStepper(model).step(dt_s)`, which integrates the ring itself tick by tick and maps it through the CMACs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from controller.matsuoka import cmac as cm
from controller.matsuoka import oscillator as mk
from controller.matsuoka import ring as rg
from controller.matsuoka import stability as st
from controller.matsuoka.choices import CMAC_INPUTS, CONVENTIONS
from controller.matsuoka.gaitplan import JOINTS, Gait, GaitParams, cycle_times, gait_from_angles, plan_gait
from controller.matsuoka.zmp import ZmpReport, grid_search, zmp_report

N_CYCLE = 301
"""Samples per gait cycle: the seed's 301 planned angles (and 602 = 2 x 301 ring samples)."""


LEARNED_HARMONICS_WHY = (
    "The CMAC output is piecewise constant in its input, so second differences at 301 samples per cycle turn its "
    "steps into accelerations of tens of m/s^2 and the ZMP moves by metres. Servo commands are band-limited anyway: "
    "the learned angles keep their first 10 harmonics (5 Hz at a 2 s cycle) before the ZMP; the unfiltered "
    "margin is reported too.")


class SeedBError(ValueError):
    """The pipeline cannot run with these inputs (the message says why, e.g. the oscillation condition)."""


@dataclass(frozen=True)
class SeedBConfig:
    """Everything the pipeline needs; each default is a recorded choice (SEED-NOTES 9)."""

    gait: GaitParams = field(default_factory=GaitParams)
    ring: rg.RingParams | None = None          # None: H10's default ring re-timed so its period is 2 Tc
    grid_n: int = 25                           # Huang's xed/xsd search: 25 x 25 inside (0, 0.5 Ds)
    grid_refine: int = 9                       # then 9 x 9 over +-1 coarse step (the margin ridge is narrow)
    convention: str = "guarded"                # SEED-NOTES 8 B5; see controller.matsuoka.zmp
    include_inertia: bool = False              # seed B's ZMP has no inertia term
    cmac: cm.CmacConfig = field(default_factory=cm.CmacConfig)
    epochs: int = 30                           # SEED-NOTES 5 [C]
    tol_deg: float = 1.0                       # "epochs to 1 degree" training RMSE
    cmac_input: str = "state"                  # see CMAC_INPUTS
    learned_harmonics: int = 10                # low-pass of the CMAC angles before the ZMP (0 = none)
    seed: int = 0                              # ring start-state noise and the limit-cycle start

    def __post_init__(self) -> None:
        if not (isinstance(self.grid_n, int) and 2 <= self.grid_n <= 200):
            raise SeedBError(f"grid_n must be an integer in 2..200, got {self.grid_n!r}")
        if not (isinstance(self.grid_refine, int) and 0 <= self.grid_refine <= 200):
            raise SeedBError(f"grid_refine must be an integer in 0..200, got {self.grid_refine!r}")
        if self.convention not in CONVENTIONS:
            raise SeedBError(f"convention must be one of {', '.join(CONVENTIONS)}, got {self.convention!r}")
        if not (isinstance(self.epochs, int) and 1 <= self.epochs <= 10000):
            raise SeedBError(f"epochs must be an integer in 1..10000, got {self.epochs!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**32):
            raise SeedBError(f"seed must be an integer in 0..2**32-1, got {self.seed!r}")
        if self.cmac_input not in CMAC_INPUTS:
            raise SeedBError(f"cmac_input must be one of {', '.join(CMAC_INPUTS)}, got {self.cmac_input!r}")
        if not (isinstance(self.learned_harmonics, int) and 0 <= self.learned_harmonics < N_CYCLE // 2):
            raise SeedBError(f"learned_harmonics must be an integer in 0..{N_CYCLE // 2 - 1}, "
                             f"got {self.learned_harmonics!r}")
        if not (math.isfinite(self.tol_deg) and self.tol_deg > 0):
            raise SeedBError(f"tol_deg must be > 0, got {self.tol_deg!r}")

    def ring_params(self) -> rg.RingParams:
        """The ring, re-timed so its period is the gait cycle 2 Tc (H10's default already is, for Tc = 1 s)."""
        rp = rg.RingParams() if self.ring is None else self.ring
        if self.ring is not None or not math.isclose(self.gait.cycle_s, mk.DEFAULT_PERIOD_S, rel_tol=1e-12):
            rp = rg.ring_period_for(rp, self.gait.cycle_s)
        return rp


# ---------------------------------------------------------------------------------------------- per-tick model


@dataclass
class SeedBModel:
    """Trained CMACs plus what is needed to evaluate the plan or the CMAC gait at any time."""

    gait: GaitParams
    ring: rg.RingParams
    ring_period_s: float
    cmacs: tuple                       # six CA-CMACs, JOINTS order, outputs in rad
    ring_t_s: np.ndarray               # the 602 ring samples the CMACs saw
    ring_y: np.ndarray                 # (6, 602)
    ring_ydot: np.ndarray              # (6, 602)
    ring_x0: np.ndarray                # ring state (6, 4) at ring_t_s[0]
    cmac_input: str = "state"
    ring_inputs: np.ndarray | None = None   # (6, 602, 2) the CMAC inputs

    def planned_angles_at(self, t_s: float) -> np.ndarray:
        """Six planned joint angles (rad, JOINTS order) at gait time t_s."""
        return plan_gait(self.gait, np.array([float(t_s)])).angles_rad[:, 0]

    def cmac_angles_at(self, t_s: float) -> np.ndarray:
        """Six CMAC joint angles (rad) at ring time t_s, from the recorded ring cycle (periodic interpolation)."""
        n = N_CYCLE
        tt = self.ring_t_s[n:] - self.ring_t_s[n]           # the test cycle, one full period
        ph = math.fmod(float(t_s), self.ring_period_s)
        ph += self.ring_period_s if ph < 0 else 0.0
        inp = np.array([[np.interp(ph, tt, self.ring_inputs[j, n:, d], period=self.ring_period_s) for d in range(2)]
                        for j in range(6)])
        return self.angles_from_inputs(inp)

    def angles_from_inputs(self, inputs: np.ndarray) -> np.ndarray:
        """Six CMAC joint angles (rad) for one ring sample's CMAC inputs (6, 2)."""
        return np.array([c.predict(inputs[j:j + 1])[0][0] for j, c in enumerate(self.cmacs)])

    def angles_from_state(self, x: np.ndarray) -> np.ndarray:
        """Six CMAC joint angles (rad) for one ring state (6, 4)."""
        return self.angles_from_inputs(cmac_inputs(x[None], self.ring, self.cmac_input)[:, 0])

    def planned_pulses(self, t_s: float, cals) -> np.ndarray:
        """Pulse widths (us) of the planned angles through six ServoCalibrations in JOINTS order."""
        return _pulses(self.planned_angles_at(t_s), cals)

    def cmac_pulses(self, t_s: float, cals) -> np.ndarray:
        """Pulse widths (us) of the CMAC angles through six ServoCalibrations in JOINTS order."""
        return _pulses(self.cmac_angles_at(t_s), cals)


def _pulses(angles_rad: np.ndarray, cals) -> np.ndarray:
    if len(cals) != 6:
        raise SeedBError(f"need 6 servo calibrations in order {', '.join(JOINTS)}, got {len(cals)}")
    return np.array([c.pulse_us(math.degrees(a)) for a, c in zip(angles_rad, cals)])


class CmacGaitStepper:
    """The ring integrated tick by tick (RK4) and mapped through the CMACs: the live CPG -> angle path."""

    def __init__(self, model: SeedBModel) -> None:
        self.model = model
        self.x = np.array(model.ring_x0, dtype=float)
        self._a = rg.coupling_matrix(model.ring)
        self._h_max = st.default_dt_s(model.ring.osc)

    def step(self, dt_s: float) -> np.ndarray:
        """Advance the ring by dt_s; return the six CMAC angles (rad) at the new time."""
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise SeedBError(f"dt_s must be > 0, got {dt_s!r}")
        rp = self.model.ring
        sub = max(1, math.ceil(dt_s / self._h_max - 1e-9))
        self.x = mk.network_rk4(rp.osc, self.x, self._a, dt_s / sub, sub, record_every=sub)[-1]
        return self.model.angles_from_state(self.x)


# ---------------------------------------------------------------------------------------------- pipeline


@dataclass
class SeedBResult:
    config: SeedBConfig
    analysis: st.Analysis
    verdict: st.Verdict
    cycle: st.LimitCycle
    ring_t_s: np.ndarray
    ring_y: np.ndarray
    ring_ydot: np.ndarray
    ring_lags_deg: np.ndarray
    ring_periods_s: np.ndarray
    grid: object
    planned: Gait
    zmp_planned: ZmpReport
    zmp_planned_alt: ZmpReport
    ca: cm.TrainResult
    conv: cm.TrainResult
    ca_test_rad: np.ndarray            # (6, 301) CA-CMAC test-cycle angles
    conv_test_rad: np.ndarray
    ca_stats: list
    conv_stats: list
    learned: Gait
    zmp_learned: ZmpReport
    zmp_learned_alt: ZmpReport
    model: SeedBModel
    other_input: dict                  # the same CMAC runs with the other CMAC_INPUTS mode
    zmp_learned_unfiltered: ZmpReport

    def summary(self) -> dict:
        """The JSON the CLI prints (SI units except the *_deg fields)."""
        c = self.config
        tgt = np.degrees(self.planned.angles_rad)
        ca_err = [cm.rmse(np.degrees(self.ca_test_rad[j]), tgt[j]) for j in range(6)]
        cv_err = [cm.rmse(np.degrees(self.conv_test_rad[j]), tgt[j]) for j in range(6)]
        rng = np.ptp(tgt, axis=1)
        per = lambda v: dict(zip(JOINTS, [float(x) for x in v]))  # noqa: E731
        alt = [k for k in CONVENTIONS if k != c.convention][0]
        o = self.other_input
        ep = lambda r: None if r is None else int(r)  # noqa: E731
        return {
            "equilibrium_class": self.analysis.kind,
            "equilibrium_why": self.analysis.why,
            "oscillation_ok": self.verdict.ok,
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.analysis.eigenvalues],
            "limit_cycle_period_s": self.cycle.period_s,
            "limit_cycle_amplitude": self.cycle.amplitude,
            "floquet_multipliers_abs": [float(abs(z)) for z in self.cycle.floquet_multipliers],
            "oscillator_time_scale": self.model.ring.osc.time_scale,
            "ring_period_s": self.model.ring_period_s,
            "ring_periods_s": per(self.ring_periods_s),
            "ring_phase_lags_deg": per(self.ring_lags_deg),
            "gait_cycle_s": c.gait.cycle_s,
            "xed_m": self.grid.best.xed_m,
            "xsd_m": self.grid.best.xsd_m,
            "grid": f"{c.grid_n}x{c.grid_n} over (0, 0.5 Ds) + {c.grid_refine}x{c.grid_refine} refine",
            "grid_infeasible_points": self.grid.n_infeasible,
            "zmp_convention": c.convention,
            "zmp_inertia_term": c.include_inertia,
            "zmp_margin_planned_m": self.zmp_planned.margin_m,
            "zmp_raw_worst_planned_m": self.zmp_planned.raw_worst_m,
            "zmp_raw_worst_planned_t_s": self.zmp_planned.raw_worst_t_s,
            f"zmp_margin_planned_{alt}_m": self.zmp_planned_alt.margin_m,
            "joint_range_deg": per(rng),
            "cmac_test_rmse_deg": per(ca_err),
            "cmac_test_rmse_pct_of_range": per(100 * np.array(ca_err) / rng),
            "conventional_cmac_test_rmse_deg": per(cv_err),
            "cacmac_epochs_to_1deg": ep(self.ca.epochs_to_tol_all),
            "cmac_epochs_to_1deg": ep(self.conv.epochs_to_tol_all),
            "cacmac_epochs_to_1deg_per_joint": dict(zip(JOINTS, self.ca.epochs_to_tol)),
            "cmac_epochs_to_1deg_per_joint": dict(zip(JOINTS, self.conv.epochs_to_tol)),
            "cacmac_train_rmse_deg_by_epoch": np.degrees(self.ca.train_rmse.max(axis=1)).tolist(),
            "cmac_train_rmse_deg_by_epoch": np.degrees(self.conv.train_rmse.max(axis=1)).tolist(),
            "cmac_untrained": dict(zip(JOINTS, [s.as_dict() for s in self.ca_stats])),
            "cmac_input": c.cmac_input,
            "learned_harmonics": c.learned_harmonics,
            "zmp_margin_learned_m": self.zmp_learned.margin_m,
            "zmp_margin_learned_unfiltered_m": self.zmp_learned_unfiltered.margin_m,
            "zmp_raw_worst_learned_m": self.zmp_learned.raw_worst_m,
            f"zmp_margin_learned_{alt}_m": self.zmp_learned_alt.margin_m,
            f"with_cmac_input_{o['input']}": {
                "cmac_test_rmse_deg": per([cm.rmse(np.degrees(o["ca_pred"][j]), tgt[j]) for j in range(6)]),
                "cacmac_epochs_to_1deg": ep(o["ca"].epochs_to_tol_all),
                "cmac_epochs_to_1deg": ep(o["conv"].epochs_to_tol_all),
                "untrained_cell_hits": int(sum(s.untrained_cell_hits for s in o["ca_stats"])),
                "zmp_margin_learned_m": o["zmp"].margin_m},
            "epochs": c.epochs,
            "samples_per_cycle": N_CYCLE,
        }


def cmac_inputs(xs: np.ndarray, rp: rg.RingParams, mode: str) -> np.ndarray:
    """CMAC inputs (6, n, 2) from ring states xs (n, 6, 4): see CMAC_INPUTS."""
    a = rg.coupling_matrix(rp)
    if mode == "output":
        first = mk.output(xs, rp.osc)
        second = mk.output_rate(xs, rp.osc, rg.ring_feed(xs, rp, a))
    else:
        dx = rg.ring_derivatives(xs, rp, a)
        first, second = xs[..., 0] - xs[..., 2], dx[..., 0] - dx[..., 2]
    return np.stack([first.T, second.T], axis=-1)


def ring_samples(rp: rg.RingParams, seed: int, n_cycles: int = 2):
    """The ring after its transient: measured lags/periods, then n_cycles x 301 states at T_ring / 301.

    Returns (lags_deg (6,), periods_s (6,), t_ring_s, t_s (n,), states (n, 6, 4))."""
    lags_t, lags_y, _ = rg.ring_outputs(rp, 6 * rp.osc.tau_prime_eff_s * 1.7, st.default_dt_s(rp.osc), seed=seed)
    lags, periods = rg.phase_lags_deg(lags_t, lags_y, ref=0)
    t_ring = float(np.mean(periods))
    dt = t_ring / N_CYCLE
    sub = max(1, math.ceil(dt / st.default_dt_s(rp.osc) - 1e-9))
    x0 = _ring_start(rp, seed)
    n = n_cycles * N_CYCLE
    xs = mk.network_rk4(rp.osc, x0, rg.coupling_matrix(rp), dt / sub, (n - 1) * sub, record_every=sub)
    return lags, periods, t_ring, np.arange(n) * dt, xs


def train_model(gait: GaitParams, rp: rg.RingParams, planned: Gait, config: SeedBConfig, samples,
                credit_assigned: bool = True, cmac_input: str | None = None):
    """Six CMACs trained on the first ring cycle against `planned`, tested on the second."""
    mode = config.cmac_input if cmac_input is None else cmac_input
    _, _, t_ring, t, xs = samples
    inputs = cmac_inputs(xs, rp, mode)
    res = cm.train_parallel([x[:N_CYCLE] for x in inputs], planned.angles_rad,
                            replace(config.cmac, credit_assigned=credit_assigned), config.epochs,
                            math.radians(config.tol_deg))
    pred, stats = cm.predict_parallel(res.cmacs, [x[N_CYCLE:] for x in inputs])
    y = mk.output(xs, rp.osc).T
    ydot = mk.output_rate(xs, rp.osc, rg.ring_feed(xs, rp)).T
    model = SeedBModel(gait, rp, t_ring, res.cmacs, t, y, ydot, xs[0].copy(), mode, inputs)
    return model, res, pred, stats


def lowpass_cycle(a: np.ndarray, harmonics: int) -> np.ndarray:
    """Keep the mean and the first `harmonics` harmonics of periodic samples (last axis); 0 = unchanged."""
    if harmonics <= 0:
        return np.array(a, dtype=float)
    f = np.fft.rfft(a, axis=-1)
    f[..., harmonics + 1:] = 0.0
    return np.fft.irfft(f, a.shape[-1], axis=-1)


def _ring_start(rp: rg.RingParams, seed: int) -> np.ndarray:
    """Ring state after the default transient from the seeded wave start (the same point ring_outputs starts at)."""
    transient = 20.0 * rp.osc.tau_prime_eff_s
    h = st.default_dt_s(rp.osc)
    n = int(round(transient / h))
    return mk.network_rk4(rp.osc, rg.initial_state(rp, seed), rg.coupling_matrix(rp), h, n, record_every=n)[-1]


def run(config: SeedBConfig = SeedBConfig()) -> SeedBResult:
    """The whole seed B pipeline. Raises SeedBError (oscillation condition) or InfeasiblePlan (gait)."""
    osc = (rg.RingParams() if config.ring is None else config.ring).osc
    verdict = st.check_oscillation(osc)            # the class does not depend on the time scale
    if not verdict.ok:
        raise SeedBError(f"the oscillator does not oscillate: {verdict.why}")
    rp = config.ring_params()
    analysis = st.analyse(rp.osc)
    cycle = st.find_limit_cycle(rp.osc, seed=config.seed)
    grid = grid_search(config.gait, config.grid_n, N_CYCLE, config.convention, config.include_inertia,
                       config.grid_refine)
    gp = grid.best
    planned = plan_gait(gp, cycle_times(gp, N_CYCLE))
    alt = [k for k in CONVENTIONS if k != config.convention][0]
    zp = zmp_report(planned, config.convention, config.include_inertia)
    zp_alt = zmp_report(planned, alt, config.include_inertia)
    samples = ring_samples(rp, config.seed)
    model, ca, ca_pred, ca_stats = train_model(gp, rp, planned, config, samples, True)
    _, conv, conv_pred, conv_stats = train_model(gp, rp, planned, config, samples, False)
    other = "output" if config.cmac_input == "state" else "state"
    _, ca_o, ca_o_pred, ca_o_stats = train_model(gp, rp, planned, config, samples, True, other)
    _, conv_o, _, _ = train_model(gp, rp, planned, config, samples, False, other)

    def rebuilt(pred):
        g = gait_from_angles(gp, planned.t_s, planned.hip_xz, lowpass_cycle(pred, config.learned_harmonics))
        return (zmp_report(g, config.convention, config.include_inertia),
                zmp_report(g, alt, config.include_inertia), g)

    zl, zl_alt, learned = rebuilt(ca_pred)
    zl_unfiltered = zmp_report(gait_from_angles(gp, planned.t_s, planned.hip_xz, ca_pred), config.convention,
                               config.include_inertia)
    zl_other = rebuilt(ca_o_pred)[0]
    return SeedBResult(config, analysis, verdict, cycle, model.ring_t_s, model.ring_y, model.ring_ydot,
                       samples[0], samples[1], grid, planned, zp, zp_alt, ca, conv, ca_pred, conv_pred, ca_stats,
                       conv_stats, learned, zl, zl_alt, model,
                       {"input": other, "ca": ca_o, "conv": conv_o, "ca_pred": ca_o_pred, "ca_stats": ca_o_stats,
                        "zmp": zl_other}, zl_unfiltered)
