"""Seed A's staged fitness functions (SEED-NOTES 3.4), evaluated on recorded spikes; all minimised.

Frequency [s^2]:  error1 = (T/2 - delay(CPG1, CPG2))^2, error2 = (T/2 - pulse_width(CPG1))^2,
                  error3 = 10000 when CPG1 does not burst-and-stop (no oscillation); fitness = sum.
Gait [deg^2]:     actualphase = delay(CPG3 onset after CPG1 onset) * f * 360, error1 = (desired - actual)^2,
                  error2 = 100000 when the knee onset comes before the hip onset; fitness = error1 + error2.
Joint [deg^2]:    mean squared error over n = 67 samples of one period against the reference.

Choices [C], because the seed does not say: the errors are taken for every complete burst whose onset
lies after a discarded start-up transient (the caller's t_from_s, 2 periods) and averaged (the mean of the
squared errors: seed A's for a periodic network, and a network that drifts from period to period cannot pass
on its mean); f is the measured oscillation frequency (1 / mean interval of CPG1 onsets). A knee burst has
at least KNEE_MIN_SPIKES spikes and lasts while its hip burst drives it. A network that does not oscillate
gets the penalty PLUS a margin (T^2 for frequency, 10000 for gait), so any oscillating network scores better
than any non-oscillating one and an elitist GA can never prefer a silent or tonic network.

Also here: claim A1's tolerances (within_tolerance), the hip-to-knee phase on the joint angles
(angle_lag_deg) and the fastest neuron of a set of trains (max_rate_hz).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.spiking.bursts import GAP_FRACTION, detect_bursts

NO_OSCILLATION_S2 = 10000.0   # seed A error3
KNEE_LEADS_DEG2 = 100000.0    # seed A gait error2
NO_KNEE_BURST_DEG2 = KNEE_LEADS_DEG2 + 10000.0  # [C] knee silent, tonic, or not one burst per hip cycle
N_PROFILE = 67                # seed A: n = 67 samples per period
KNEE_MIN_SPIKES = 3           # [C] a knee burst is >= 3 spikes: CPG3 drives the knee pool, one spike cannot
KNEE_END_SLACK = 0.05         # [C] a knee burst lasts until its hip burst ends, to within 5 % of the period
FREQUENCY_TOLERANCE = 0.02    # claim A1: |f - f_d| < 2 % f_d
DUTY_TOLERANCE = 0.05         # claim A1: |pulse_width(CPG1) - T/2| < 5 % T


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
    delays12_s: np.ndarray | None = None   # every scored CPG1 -> CPG2 onset delay
    widths1_s: np.ndarray | None = None    # every scored CPG1 burst width (ends: onsets1_s + widths1_s)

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
                      float(np.diff(b1.onset_s).mean()), b1.onset_s, resolved, np.array(delays), b1.width_s)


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
    if hc.delays12_s is not None:   # [C] the mean squared error of every scored burst: seed A's for a periodic
        out = float(np.mean((half - hc.delays12_s) ** 2) + np.mean((half - hc.widths1_s) ** 2))   # network
    else:
        out = (half - hc.delay12_s) ** 2 + (half - hc.pulse_width1_s) ** 2
    if period_term:
        out += (target_period_s - hc.period_s) ** 2
    return out


def within_tolerance(hc: HalfCentre, target_period_s: float) -> bool:
    """Claim A1's tolerances: onset-to-onset frequency within 2 % of the target, CPG1's duty within 5 % of T/2."""
    if not (hc.oscillates and hc.resolved):
        return False
    f_err = abs(target_period_s / hc.period_s - 1.0)   # |f - f_d| / f_d
    return bool(f_err < FREQUENCY_TOLERANCE and abs(hc.pulse_width1_s - target_period_s / 2) < DUTY_TOLERANCE
                * target_period_s)


def knee_phase_deg(hc: HalfCentre, knee_train: np.ndarray, target_period_s: float, t_from_s: float,
                   t_end_s: float, min_spikes: int = KNEE_MIN_SPIKES) -> tuple[float, bool]:
    """Mean hip-to-knee onset phase (deg) and whether the knee ever leads; NaN phase if no clean knee burst.

    For each CPG1 burst the knee must have exactly one burst onset (of >= min_spikes spikes) within half a
    period of it."""
    phases, leads = knee_phases_deg(hc, knee_train, target_period_s, t_from_s, t_end_s, min_spikes)
    return (float(phases.mean()) if phases.size else float("nan")), leads


def knee_phases_deg(hc: HalfCentre, knee_train: np.ndarray, target_period_s: float, t_from_s: float,
                    t_end_s: float, min_spikes: int = KNEE_MIN_SPIKES) -> tuple[np.ndarray, bool]:
    """knee_phase_deg's phase of every scored CPG1 burst (deg; empty if no clean knee burst) and the lead flag.

    A clean knee burst [C] has >= min_spikes spikes and lasts while its hip burst drives it (it ends no more
    than KNEE_END_SLACK of the period before the hip burst does): the knee pool takes its timing from it."""
    empty = np.zeros(0)
    if not hc.oscillates:
        return empty, False
    kb = detect_bursts(knee_train, GAP_FRACTION * target_period_s, t_from_s - target_period_s, t_end_s,
                       min_spikes=min_spikes)
    half = hc.period_s / 2.0
    ends1 = hc.onsets1_s + hc.widths1_s if hc.widths1_s is not None else None
    delays = []
    for k, o1 in enumerate(hc.onsets1_s):
        sel = (kb.onset_s >= o1 - half) & (kb.onset_s < o1 + half)
        if sel.sum() != 1:
            return empty, False
        if ends1 is not None and kb.end_s[sel][0] < ends1[k] - KNEE_END_SLACK * hc.period_s:
            return empty, False
        delays.append(kb.onset_s[sel][0] - o1)
    delays = np.array(delays)
    return delays / hc.period_s * 360.0, bool((delays < 0).any())


def gait_fitness(phase_deg, knee_leads: bool, desired_phase_deg: float) -> float:
    """Seed A gait fitness [deg^2]: (desired - phase)^2 plus the knee-leads penalty. Given the phase of
    every scored period (an array), the mean of their squared errors [C]: the same for a periodic network,
    and a network whose knee drifts from period to period cannot pass on its mean."""
    ph = np.atleast_1d(np.asarray(phase_deg, dtype=np.float64))
    if ph.size == 0 or not np.isfinite(ph).all():
        return NO_KNEE_BURST_DEG2
    return float(np.mean((desired_phase_deg - ph) ** 2)) + (KNEE_LEADS_DEG2 if knee_leads else 0.0)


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


def apply_gains(rates_hz: np.ndarray, coefs: np.ndarray) -> np.ndarray:
    """Joint angle (deg) of (K, n) filtered rates with coefs = (gain_1..gain_K, offset), as fit_gains returns."""
    return coefs[-1] + coefs[:-1] @ np.nan_to_num(rates_hz)


def flexion_rate(wave: np.ndarray, smooth: int = 1) -> np.ndarray:
    """The positive part of a one-period waveform's rate of rise (circular central differences after a centred
    moving average over `smooth` samples, which takes the spikes' saw-tooth off a filtered rate)."""
    w = np.asarray(wave, dtype=np.float64)
    n = w.size
    if smooth > 1:
        k = np.arange(smooth) - (smooth - 1) / 2.0
        w = np.mean([np.interp((np.arange(n) + x) % n, np.arange(n + 1), np.append(w, w[0])) for x in k], axis=0)
    return np.maximum(np.roll(w, -1) - np.roll(w, 1), 0.0)


def angle_lag_deg(hip_wave: np.ndarray, knee_wave: np.ndarray, smooth: int = 1) -> float:
    """Hip-to-knee phase on the joint angles (deg, 0..360), the angle-level twin of knee_phase_deg: the lag
    that best aligns the knee's flexion (positive rate of rise) with the hip's, by circular cross-correlation
    (refined by a parabola through its peak). Amplitude-free and global: for two low-pass-filtered bursts of
    one shape it is their onset lag, for a sinusoid the phase lag, and a broad or double-humped flexion counts
    as a whole; NaN if either waveform never rises or is not finite."""
    h, k = np.asarray(hip_wave, dtype=np.float64), np.asarray(knee_wave, dtype=np.float64)
    if h.size != k.size or h.size < 3 or not (np.isfinite(h).all() and np.isfinite(k).all()):
        return float("nan")
    fh, fk = flexion_rate(h, smooth), flexion_rate(k, smooth)
    if not (fh.max() > 0 and fk.max() > 0):
        return float("nan")
    n = h.size
    xc = np.fft.irfft(np.conj(np.fft.rfft(fh)) * np.fft.rfft(fk), n)   # xc[L] = sum_i fh[i] fk[i + L]
    top = int(np.argmax(xc))
    y0, y1, y2 = xc[top - 1], xc[top], xc[(top + 1) % n]
    den = y0 - 2.0 * y1 + y2
    off = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float(((top + off) / n % 1.0) * 360.0)


def max_rate_hz(trains, t_from_s: float) -> float:
    """The fastest instantaneous rate (1 / shortest inter-spike interval) among trains, after t_from_s (0 if
    no train has two spikes there)."""
    best = 0.0
    for tr in trains:
        t = tr[tr >= t_from_s]
        if t.size > 1:
            best = max(best, 1.0 / float(np.diff(t).min()))
    return best
