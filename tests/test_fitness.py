"""Seed A's staged fitness on synthetic spike trains with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from controller.spiking import fitness as fit


def bursts(onsets, width, isi=0.005):
    return np.sort(np.concatenate([o + np.arange(0, width + 1e-12, isi) for o in onsets]))


T = 1.0
ON1 = np.arange(0, 8) * T


def test_perfect_half_centre_scores_zero():
    hc = fit.half_centre(bursts(ON1, 0.5), bursts(ON1 + 0.5, 0.5), T, t_from_s=2.0, t_end_s=8.0)
    assert hc.oscillates
    assert hc.delay12_s == pytest.approx(0.5) and hc.pulse_width1_s == pytest.approx(0.5)
    assert fit.frequency_fitness(hc, T) == pytest.approx(0.0, abs=1e-20)
    assert hc.frequency_hz == pytest.approx(1.0)
    assert hc.frequency_paper_hz == pytest.approx(1.0)


def test_frequency_errors_are_the_seeds_squares():
    hc = fit.half_centre(bursts(ON1, 0.4), bursts(ON1 + 0.45, 0.4), T, 2.0, 8.0)
    assert fit.frequency_fitness(hc, T) == pytest.approx((0.5 - 0.45) ** 2 + (0.5 - 0.4) ** 2)


@pytest.mark.parametrize("train1", [np.arange(0, 8, 0.008), np.array([])], ids=["tonic", "silent"])
def test_no_oscillation_scores_worse_than_any_oscillation(train1):
    hc = fit.half_centre(train1, bursts(ON1 + 0.5, 0.5), T, 2.0, 8.0)
    assert not hc.oscillates
    bad = fit.frequency_fitness(hc, T)
    assert bad > fit.NO_OSCILLATION_S2
    # worst oscillating network we can build: 10 s delay and a 5 ms width at T = 2 s
    worst = fit.half_centre(bursts([0, 12, 24, 36], 0.005), bursts([10, 22, 34], 0.005), 2.0, 1.0, 40.0)
    assert worst.oscillates and fit.frequency_fitness(worst, 2.0) < bad


def test_gait_phase_and_knee_lead_penalty():
    hc = fit.half_centre(bursts(ON1, 0.5), bursts(ON1 + 0.5, 0.5), T, 2.0, 8.0)
    knee = bursts(ON1 + 0.125, 0.375)               # 45 deg after the hip, bursting until the hip burst ends
    phase, leads = fit.knee_phase_deg(hc, knee, T, 2.0, 8.0)
    assert phase == pytest.approx(45.0) and not leads
    assert fit.gait_fitness(phase, leads, 45.0) == pytest.approx(0.0, abs=1e-18)
    assert fit.gait_fitness(phase, leads, 30.0) == pytest.approx(225.0)
    early = bursts(ON1 - 0.05, 0.55)                 # knee 18 deg BEFORE the hip
    phase, leads = fit.knee_phase_deg(hc, early, T, 2.0, 8.0)
    assert leads and fit.gait_fitness(phase, leads, 45.0) >= fit.KNEE_LEADS_DEG2


def test_a_knee_burst_that_stops_before_its_hip_burst_or_has_too_few_spikes_is_no_burst():
    # CPG3 drives the knee pool: its burst must last while the hip drives it, and be more than a spike or two
    hc = fit.half_centre(bursts(ON1, 0.5), bursts(ON1 + 0.5, 0.5), T, 2.0, 8.0)
    for knee in (bursts(ON1 + 0.125, 0.2), bursts(ON1 + 0.125, 0.005)):
        phase, leads = fit.knee_phase_deg(hc, knee, T, 2.0, 8.0)
        assert np.isnan(phase) and fit.gait_fitness(phase, leads, 45.0) > fit.KNEE_LEADS_DEG2


def test_gait_fitness_of_every_period_is_seed_a_for_a_periodic_knee_and_penalises_drift():
    assert fit.gait_fitness(np.array([44.0, 44.0, 44.0]), False, 45.0) == pytest.approx(1.0)
    # a mean of 45 deg from 40 and 50 deg is not a 45 deg gait
    assert fit.gait_fitness(np.array([40.0, 50.0]), False, 45.0) == pytest.approx(25.0)


def test_silent_or_double_knee_gets_the_largest_gait_penalty():
    hc = fit.half_centre(bursts(ON1, 0.5), bursts(ON1 + 0.5, 0.5), T, 2.0, 8.0)
    for knee in (np.array([]), bursts(np.sort(np.concatenate([ON1 + 0.1, ON1 + 0.4])), 0.02)):
        phase, leads = fit.knee_phase_deg(hc, knee, T, 2.0, 8.0)
        assert np.isnan(phase)
        assert fit.gait_fitness(phase, leads, 45.0) > fit.KNEE_LEADS_DEG2


def test_profile_mse_with_free_and_fixed_alignment():
    x = np.arange(fit.N_PROFILE) / fit.N_PROFILE
    ref = 20 * np.sin(2 * np.pi * x)
    shifted = np.roll(ref, -10)
    mse, shift = fit.profile_mse(shifted, ref)
    assert shift == 10 and mse == pytest.approx(0.0, abs=1e-20)
    mse0, _ = fit.profile_mse(shifted, ref, shift=0)
    assert mse0 > 50
    assert fit.profile_mse(shifted + 2.0, ref, shift=10)[0] == pytest.approx(4.0)
    assert fit.profile_mse(np.full(fit.N_PROFILE, np.nan), ref)[0] == np.inf


def test_angle_lag_is_the_phase_lag_of_sinusoids_and_the_onset_lag_of_filtered_bursts():
    x = np.arange(360) / 360
    assert fit.angle_lag_deg(np.sin(2 * np.pi * x), np.sin(2 * np.pi * (x - 0.1))) == pytest.approx(36.0, abs=0.1)

    def burst(on, width):   # a unit burst low-pass filtered (tau = 0.05 periods), one period sampled
        t = np.arange(3 * 360) / 360
        u = ((t % 1 >= on) & (t % 1 < on + width)).astype(float)
        y = np.zeros_like(u)
        for i in range(1, u.size):
            y[i] = y[i - 1] + (u[i] - y[i - 1]) / (0.05 * 360)
        return y[-360:]

    # the knee's burst shorter than the hip's (it ends with it): still the onset lag, 0.2 periods
    assert fit.angle_lag_deg(burst(0.0, 0.5), burst(0.2, 0.3)) == pytest.approx(72.0, abs=1.5)
    assert np.isnan(fit.angle_lag_deg(np.zeros(360), burst(0.2, 0.3)))
