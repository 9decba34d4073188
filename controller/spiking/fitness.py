"""Seed A's staged fitness functions (SEED-NOTES 3.4), evaluated on recorded spikes; all minimised.

Frequency [s^2]:  error1 = (T/2 - delay(CPG1, CPG2))^2, error2 = (T/2 - pulse_width(CPG1))^2,
                  error3 = 10000 when CPG1 does not burst-and-stop (no oscillation); fitness = sum.
Gait [deg^2]:     actualphase = delay(CPG3 onset after CPG1 onset) * f * 360, error1 = (desired - actual)^2,
                  error2 = 100000 when the knee onset comes before the hip onset; fitness = error1 + error2.
Joint [deg^2]:    mean squared error over n = 67 samples of one period against the reference.

Choices [C], because the seed does not say: measurements are means over the complete bursts whose onset
lies after a discarded start-up transient (the caller's t_from_s, 2 periods); f is the measured oscillation
frequency (1 / mean interval of CPG1 onsets). A network that does not oscillate gets the penalty PLUS a
margin (T^2 for frequency, 10000 for gait), so any oscillating network scores better than any
non-oscillating one and an elitist GA can never prefer a silent or tonic network.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.spiking.bursts import GAP_FRACTION, detect_bursts

NO_OSCILLATION_S2 = 10000.0   # seed A error3
KNEE_LEADS_DEG2 = 100000.0    # seed A gait error2
NO_KNEE_BURST_DEG2 = KNEE_LEADS_DEG2 + 10000.0  # [C] knee silent, tonic, or not one burst per hip cycle
N_PROFILE = 67                # seed A: n = 67 samples per period


@dataclass(frozen=True)
class HalfCentre:
    """Measured half-centre rhythm of one network (NaN where it does not oscillate)."""

    oscillates: bool
    pulse_width1_s: float
    pulse_width2_s: float
    delay12_s: float
    period_s: float            # mean interval of CPG1 onsets
    onsets1_s: np.ndarray
    resolved: bool = True      # False: some inter-spike interval is shorter than the integrator resolves

    @property
    def frequency_paper_hz(self) -> float:
        """Seed A's f = 1 / (pulse_width(CPG1) + pulse_width(CPG2))."""
        return 1.0 / (self.pulse_width1_s + self.pulse_width2_s)

    @property
    def frequency_hz(self) -> float:
        return 1.0 / self.period_s


def half_centre(train1: np.ndarray, train2: np.ndarray, target_period_s: float, t_from_s: float,
                t_end_s: float, min_isi_s: float = 0.0) -> HalfCentre:
    """Burst statistics of the CPG1/CPG2 pair over [t_from_s, t_end_s].

    min_isi_s [C]: a network whose hip neurons fire with an ISI below it (1.5 steps in the stages) is marked
    unresolved: the fixed-step integrator allows at most one spike per step, so such a rhythm is a
    numerical artefact that a finer step would not reproduce."""
    gap = GAP_FRACTION * target_period_s
    resolved = True
    if min_isi_s > 0:
        for tr in (train1, train2):
            t = tr[tr >= t_from_s]
            if t.size > 1 and np.diff(t).min() < min_isi_s:
                resolved = False
    b1 = detect_bursts(train1, gap, t_from_s, t_end_s)
    b2 = detect_bursts(train2, gap, t_from_s, t_end_s)
    nan = float("nan")
    if len(b1) < 2 or len(b2) < 1:
        return HalfCentre(False, nan, nan, nan, nan, b1.onset_s)
    delays = []
    for k in range(len(b1)):
        nxt = b1.onset_s[k + 1] if k + 1 < len(b1) else np.inf
        later = b2.onset_s[(b2.onset_s > b1.onset_s[k]) & (b2.onset_s < nxt)]
        if later.size:
            delays.append(later[0] - b1.onset_s[k])
    if not delays:
        return HalfCentre(False, nan, nan, nan, nan, b1.onset_s)
    return HalfCentre(True, float(b1.width_s.mean()), float(b2.width_s.mean()), float(np.mean(delays)),
                      float(np.diff(b1.onset_s).mean()), b1.onset_s, resolved)


def frequency_fitness(hc: HalfCentre, target_period_s: float, period_term: bool = False) -> float:
    """Seed A frequency fitness [s^2] of one measured half-centre (inf when not resolved by the step).

    period_term (an extension, off by default): add (T - measured period)^2. Seed A's terms pin the
    CPG1->CPG2 delay and CPG1's burst width but not the period itself, so without it the onset-to-onset
    frequency can miss the target by a few percent (docs/reproduction.md)."""
    if not hc.resolved:
        return float("inf")
    if not hc.oscillates:
        return NO_OSCILLATION_S2 + target_period_s ** 2
    half = target_period_s / 2.0
    out = (half - hc.delay12_s) ** 2 + (half - hc.pulse_width1_s) ** 2
    if period_term:
        out += (target_period_s - hc.period_s) ** 2
    return out


def knee_phase_deg(hc: HalfCentre, knee_train: np.ndarray, target_period_s: float, t_from_s: float,
                   t_end_s: float) -> tuple[float, bool]:
    """Mean hip-to-knee onset phase (deg) and whether the knee ever leads; NaN phase if no clean knee burst.

    For each CPG1 burst the knee must have exactly one burst onset within half a period of it."""
    if not hc.oscillates:
        return float("nan"), False
    kb = detect_bursts(knee_train, GAP_FRACTION * target_period_s, t_from_s - target_period_s, t_end_s,
                       min_spikes=1)
    half = hc.period_s / 2.0
    delays = []
    for o1 in hc.onsets1_s:
        near = kb.onset_s[(kb.onset_s >= o1 - half) & (kb.onset_s < o1 + half)]
        if near.size != 1:
            return float("nan"), False
        delays.append(near[0] - o1)
    delays = np.array(delays)
    return float(delays.mean() / hc.period_s * 360.0), bool((delays < 0).any())


def gait_fitness(phase_deg: float, knee_leads: bool, desired_phase_deg: float) -> float:
    """Seed A gait fitness [deg^2]."""
    if not np.isfinite(phase_deg):
        return NO_KNEE_BURST_DEG2
    return (desired_phase_deg - phase_deg) ** 2 + (KNEE_LEADS_DEG2 if knee_leads else 0.0)


def profile_mse(profile_deg: np.ndarray, desired_deg: np.ndarray, shift: int | None = None) -> tuple[float, int]:
    """MSE (deg^2) of a one-period profile against the reference, and the circular shift used.

    shift=None picks the shift (in samples) that minimises the MSE: where in the reference cycle the hip
    onset falls is a free alignment [C]; once chosen on the hip it is reused for the knee."""
    profile = np.asarray(profile_deg, dtype=np.float64)
    desired = np.asarray(desired_deg, dtype=np.float64)
    if profile.shape != desired.shape:
        raise ValueError(f"profile has {profile.shape} samples, reference {desired.shape}")
    if not np.isfinite(profile).all():
        return float("inf"), 0 if shift is None else shift
    if shift is not None:
        return float(np.mean((np.roll(desired, -shift) - profile) ** 2)), int(shift)
    n = desired.size
    mses = np.array([np.mean((np.roll(desired, -s) - profile) ** 2) for s in range(n)])
    best = int(np.argmin(mses))
    return float(mses[best]), best


def fit_gains(rates_hz: np.ndarray, desired_deg: np.ndarray, shifts=None, ridge: float = 1e-6,
              min_rate_hz: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Best joint gains and offset for one network by linear least squares, for each alignment shift.

    The joint angle is offset + sum_k gain_k * rate_k, linear in (gains, offset), so for a given spike
    pattern the MSE-optimal gains are solved exactly [C] (variable projection: the GA evolves the spiking
    genes and every candidate is scored with its best gains). Columns are scaled to unit peak and a small
    ridge keeps the solve well posed; a neuron whose filtered rate never exceeds min_rate_hz gets gain 0.

    rates_hz (K, n); returns (mse (len(shifts),), coefs (len(shifts), K + 1) = gains..., offset)."""
    K, n = rates_hz.shape
    shifts = np.arange(n) if shifts is None else np.atleast_1d(np.asarray(shifts, dtype=np.int64))
    Y = np.stack([np.roll(desired_deg, -int(s)) for s in shifts], axis=1)          # (n, S)
    if not np.isfinite(rates_hz).all():
        return np.full(shifts.size, np.inf), np.zeros((shifts.size, K + 1))
    live = rates_hz.max(axis=1) > min_rate_hz
    X = np.concatenate([rates_hz[live].T, np.ones((n, 1))], axis=1)
    scale = np.abs(X).max(axis=0)
    Xs = X / scale
    B = np.linalg.solve(Xs.T @ Xs + ridge * np.eye(Xs.shape[1]), Xs.T @ Y)         # (k+1, S)
    mse = ((Y - Xs @ B) ** 2).mean(axis=0)
    coefs = np.zeros((shifts.size, K + 1))
    coefs[:, np.concatenate([live, [True]])] = (B / scale[:, None]).T
    return mse, coefs
