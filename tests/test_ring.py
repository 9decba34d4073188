"""Six-oscillator ring (B3): common period, travelling-wave lags from the seeded start, multistability, outputs."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from controller.matsuoka import oscillator as mk
from controller.matsuoka import ring as rg

LH, RH = rg.JOINTS.index("LH"), rg.JOINTS.index("RH")


def _circ(a, b):
    """Distance between angles in degrees."""
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


@pytest.fixture(scope="module")
def default_run():
    rp = rg.RingParams()
    dt = 2.0 / 301
    return rg.ring_outputs(rp, 8.0, dt)


def test_b3_six_outputs_share_one_period_and_hips_are_in_antiphase(default_run):
    t, y, _ = default_run
    lags, periods = rg.phase_lags_deg(t, y, ref=LH)
    assert np.ptp(periods) / periods.mean() < 0.005
    assert periods.mean() == pytest.approx(mk.DEFAULT_PERIOD_S, rel=0.01)   # ring time scale = gait cycle
    assert _circ(lags[RH], 180.0) < 10.0
    # the whole travelling wave: each joint 60 deg behind its ring predecessor
    expected = np.array([60.0 * rg.RingParams().order.index(j) for j in rg.JOINTS])
    assert np.max(_circ(lags, expected)) < 2.0


def test_zero_crossing_and_cross_correlation_lags_agree(default_run):
    t, y, _ = default_run
    lags, _ = rg.phase_lags_deg(t, y, ref=LH)
    assert np.max(_circ(lags, rg.phase_lags_xcorr_deg(t, y, ref=LH))) < 2.0


def test_lag_measures_recover_a_known_shift():
    t = np.arange(0, 10, 1e-3)
    y = np.array([np.sin(2 * np.pi * 0.7 * t - np.radians(d)) ** 3 for d in (0.0, 37.0, 250.0)])
    lags, periods = rg.phase_lags_deg(t, y)
    np.testing.assert_allclose(periods, 1 / 0.7, rtol=1e-4)
    assert np.max(_circ(lags, [0.0, 37.0, 250.0])) < 0.1
    assert np.max(_circ(rg.phase_lags_xcorr_deg(t, y), [0.0, 37.0, 250.0])) < 0.5


def test_ring_is_multistable_an_in_phase_start_stays_synchronised():
    rp = replace(rg.RingParams(), wave_step_deg=0.0)
    t, y, _ = rg.ring_outputs(rp, 6.0, 0.01)
    lags, _ = rg.phase_lags_deg(t, y, ref=LH)
    assert np.max(_circ(lags, 0.0)) < 5.0      # same coupling, other start: no walking pattern


def test_ring_order_sets_the_wave():
    order = ("LH", "RA", "RK", "RH", "LA", "LK")
    rp = replace(rg.RingParams(), order=order)
    t, y, _ = rg.ring_outputs(rp, 6.0, 0.01)
    lags, _ = rg.phase_lags_deg(t, y, ref=LH)
    expected = np.array([60.0 * order.index(j) for j in rg.JOINTS])
    assert np.max(_circ(lags, expected)) < 2.0
    assert _circ(lags[rg.JOINTS.index("RA")], 60.0) < 2.0


def test_ydot_is_the_derivative_of_y():
    rp = rg.RingParams()
    dt = 1e-3
    t, y, ydot = rg.ring_outputs(rp, 2.0, dt, transient_s=3.0)
    fd = (y[:, 2:] - y[:, :-2]) / (2 * dt)
    np.testing.assert_allclose(ydot[:, 1:-1], fd, atol=2e-4 * np.max(np.abs(fd)))


def test_sample_count_and_spacing_for_the_cmacs():
    dt = 2.0 / 301
    t, y, ydot = rg.ring_outputs(rg.RingParams(), 602 * dt, dt, transient_s=1.0)
    assert t.shape == (602,) and y.shape == (6, 602) and ydot.shape == (6, 602)
    np.testing.assert_allclose(np.diff(t), dt)
    assert t[0] == 0.0


def test_substeps_do_not_change_the_samples():
    rp = rg.RingParams()
    x0 = rg.initial_state(rp, seed=3)
    _, y_coarse, _ = rg.ring_outputs(rp, 1.0, 0.02, transient_s=0.0, x0=x0)      # 8 RK4 sub-steps per sample
    _, y_fine, _ = rg.ring_outputs(rp, 1.0, 0.0025, transient_s=0.0, x0=x0)     # 1 sub-step per sample
    np.testing.assert_allclose(y_coarse, y_fine[:, ::8], atol=1e-8)


def test_coupling_matrix_follows_order_sign_and_direction():
    rp = replace(rg.RingParams(), sign=-1, coupling=0.3)
    a = rg.coupling_matrix(rp)
    assert a[rg.JOINTS.index("LK"), LH] == pytest.approx(-0.3)
    assert a[LH, rg.JOINTS.index("RA")] == pytest.approx(-0.3)
    assert np.count_nonzero(a) == 6
    b = rg.coupling_matrix(replace(rp, bidirectional=True))
    np.testing.assert_array_equal(b, b.T)
    assert np.count_nonzero(b) == 12


def test_initial_state_is_seeded():
    rp = rg.RingParams()
    np.testing.assert_array_equal(rg.initial_state(rp, 1), rg.initial_state(rp, 1))
    assert np.max(np.abs(rg.initial_state(rp, 1) - rg.initial_state(rp, 2))) > 0


@pytest.mark.parametrize("kw, match", [(dict(order=("LH", "LK", "LA", "RH", "RK", "LH")), "order"),
                                       (dict(sign=0), "sign"), (dict(coupling=float("inf")), "coupling"),
                                       (dict(noise=-1.0), "noise")])
def test_bad_ring_parameters_name_the_field(kw, match):
    with pytest.raises(rg.RingParamsError, match=match):
        rg.RingParams(**kw)


def test_bad_ring_output_requests_are_rejected():
    with pytest.raises(ValueError, match="dt_s"):
        rg.ring_outputs(rg.RingParams(), 1.0, 0.0)
    with pytest.raises(ValueError, match="x0"):
        rg.ring_outputs(rg.RingParams(), 1.0, 0.01, x0=np.zeros((5, 4)))
    with pytest.raises(ValueError, match="row"):
        rg.phase_lags_deg(np.arange(10.0), np.ones((2, 10)))


def test_ring_period_can_be_set_to_another_gait_cycle():
    rp = rg.ring_period_for(rg.RingParams(), 1.5)
    assert rg.measure_ring_period_s(rp) == pytest.approx(1.5, rel=1e-3)
    assert rg.measure_ring(rp)["lh_rh_deg"] == pytest.approx(180.0, abs=2.0)


def test_figures_are_written(tmp_path, default_run):
    from controller.matsuoka import plots_osc as plots
    t, y, _ = default_run
    out = plots.fig_ring_outputs(tmp_path / "fig4.png", t, y)
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = plots.fig_phase_portrait(tmp_path / "fig2.png", n_starts=2)
    assert out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="y: shape"):
        plots.fig_ring_outputs(tmp_path / "bad.png", t, y[:5])
