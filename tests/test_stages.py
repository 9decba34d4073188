"""Staged evolution acceptance on representative targets (fixed seeds; the full sweeps are in
docs/reproduction.md). Seed A: frequency < 9e-6 s^2 in <= 10 generations, phase within 1 deg in <= 10,
hip and knee MSE < 7.5 deg^2 in <= 20; every figure also at the 0.1 ms reference step."""
from __future__ import annotations

import numpy as np
import pytest

from controller.spiking import fitness as fit
from controller.spiking.gaitdata import human_profile
from controller.spiking.network import Network, load_topology
from controller.spiking.stages import STAGE_LIMITS, StagedEvolution, evolve


@pytest.fixture(scope="module")
def net() -> Network:
    return Network(load_topology("redbot"))


@pytest.mark.parametrize("freq_hz", [pytest.param(0.5, marks=pytest.mark.integration), 2.0, 3.5])  # 0.5 Hz: 12 s
def test_frequency_and_45_deg_gait_reach_the_seeds_thresholds(freq_hz):                            # per candidate
    res = evolve(freq_hz, 45.0, seed=0)
    freq, gait = res.stages
    assert freq.converged and freq.fitness < 9e-6 and freq.generations <= 10
    assert gait.converged and gait.fitness < 1.0 and gait.generations <= 10
    assert abs(res.phase_deg - 45.0) < 1.0
    a = res.reference   # the same network at the 0.1 ms reference step meets the same targets
    assert a["accepted"] and a["reference_dt_s"] == 1e-4
    assert abs(a["frequency_hz_at_reference_dt"] - freq_hz) / freq_hz < 0.02
    assert abs(a["phase_deg_at_reference_dt"] - 45.0) < 1.0
    assert a["max_rate_hz"] <= 1.0 / res.params.t_ref_s + 1e-6   # the refractory period, not the step, caps it
    # A1: seed A's frequency formula within 2 %. The onset-to-onset frequency is not pinned by the seed's
    # fitness (it scores delay and pulse width, not the period); docs/reproduction.md reports it per target.
    assert abs(res.frequency_paper_hz - freq_hz) / freq_hz < 0.02
    assert abs(res.frequency_hz - freq_hz) / freq_hz < 0.05
    hc = StagedEvolution(Network(load_topology("redbot")), freq_hz, 45.0).measure(res.params.genes)[0]["hc"]
    assert abs(hc.pulse_width1_s - 0.5 / freq_hz) < 0.05 / freq_hz   # half-centre duty ~ 50 %


@pytest.mark.parametrize("phase_deg", [15.0, 90.0])
def test_phase_at_1_hz_within_1_deg(net, phase_deg):
    ev = StagedEvolution(net, 1.0, phase_deg, seed=0)
    g, freq = ev.run_frequency(net.default_genes)
    g, gait = ev.run_gait(g)
    m = ev.measure(g)[0]
    assert gait.generations <= STAGE_LIMITS["gait"][0]
    assert abs(m["phase_deg"] - phase_deg) < 1.0 and not m["knee_leads"]


def test_profile_stage_matches_the_human_curve_at_1p5_hz():
    res = evolve(1.5, 45.0, profile=human_profile(), seed=0)
    names = [s.name for s in res.stages]
    assert names == ["frequency", "gait", "profile_knee", "profile_hip"]
    for s in res.stages[2:]:
        assert s.generations <= 20
    assert res.mse_hip_deg2 < 7.5 and res.mse_knee_deg2 < 7.5
    a = res.reference
    assert a["mse_hip_deg2_at_reference_dt"] < 7.5 and a["mse_knee_deg2_at_reference_dt"] < 7.5 and a["accepted"]
    # with a profile the joint-angle phase is the reference curve's own (the pools shape the knee on top of CPG3),
    # to within what an MSE of a few deg^2 leaves (the human knee rises at up to 4 deg per % of the cycle)
    hip360, knee360 = human_profile().resample(360)
    assert a["angle_phase_deg"] == pytest.approx(fit.angle_lag_deg(hip360, knee360), abs=15.0)
    # the stored genes (gains included) reproduce the reported MSE
    ev = StagedEvolution(Network(load_topology("redbot")), 1.5, 45.0)
    hip_ref, knee_ref = human_profile().resample(fit.N_PROFILE)
    shift = res.params.target["profile_shift_samples"]
    for joint, ref, mse in (("left_hip", hip_ref, res.mse_hip_deg2), ("left_knee", knee_ref, res.mse_knee_deg2)):
        prof, ok = ev.joint_profile(res.params.genes, joint)
        assert ok[0]
        assert fit.profile_mse(prof[0], ref, shift=shift)[0] == pytest.approx(mse, rel=1e-6)


def test_ga_never_returns_a_non_oscillating_best(net):
    # Seed A's initial condition: CPG1 tonic at ~125 spikes/s, CPG2 silent - no oscillation at all.
    ev = StagedEvolution(net, 1.0, 45.0, seed=2)
    trial = net.default_genes.copy()
    for p, v in (("a", 130.0), ("b", 1.0), ("ginc", 0.05), ("d", -1.0), ("tau", 0.5), ("v_thresh", 1.0)):
        trial[net.gene(f"osc.{p}")] = v
    trial[net.gene("w.w_osc")] = -400.0
    assert not ev.measure(trial)[0]["hc"].oscillates
    g, res = ev.run_frequency(net.default_genes, trial=trial)
    hc = ev.measure(g)[0]["hc"]
    assert res.fitness < fit.NO_OSCILLATION_S2 and hc.oscillates
    assert all(a.best_fitness >= b.best_fitness for a, b in zip(res.history, res.history[1:]))  # elitism


def test_a_population_that_cannot_oscillate_is_reported_not_hidden(net):
    ev = StagedEvolution(net, 1.0, 45.0, seed=0)
    trial = net.default_genes.copy()
    trial[net.gene("osc.a")] = 0.0            # no drive: U(0,5) scalings of 0 stay 0, nobody ever fires
    trial[net.gene("w.w_osc")] = 0.0
    _, res = ev.run_frequency(net.default_genes, trial=trial)
    assert not res.converged and res.fitness >= fit.NO_OSCILLATION_S2


def test_same_seed_same_result():
    a = evolve(2.5, 30.0, seed=7)
    b = evolve(2.5, 30.0, seed=7)
    np.testing.assert_array_equal(a.params.genes, b.params.genes)
    assert [s.generations for s in a.stages] == [s.generations for s in b.stages]


@pytest.mark.parametrize("freq, phase", [(0.4, 45.0), (3.6, 45.0), (1.0, 0.0), (1.0, 200.0), (float("nan"), 45.0)])
def test_targets_outside_the_range_are_rejected(freq, phase):
    with pytest.raises(ValueError, match="Hz|deg"):
        evolve(freq, phase)


@pytest.mark.parametrize("freq_hz", [1.0])
def test_the_knee_angle_follows_the_gait_stage_phase(freq_hz):
    # the knee is driven through CPG3: the same frequency evolved at 30 and at 75 deg gives joint-angle lags
    # (fitness.angle_lag_deg) 45 +- 3 deg apart, at both steps
    a = evolve(freq_hz, 30.0, seed=0).reference
    b = evolve(freq_hz, 75.0, seed=0).reference
    for suffix in ("", "_at_reference_dt"):
        assert b[f"angle_phase_deg{suffix}"] - a[f"angle_phase_deg{suffix}"] == pytest.approx(45.0, abs=3.0)


def test_knee_pools_take_their_input_from_the_knee_neurons_only(net):
    t = net.topology
    knee_pool = {n for j in t.joints if j.name.endswith("knee") for n, _ in j.terms}
    pres = {pre for pre, post, _ in t.edges if post in knee_pool}
    assert pres == {t.roles["knee_left"], t.roles["knee_right"]}
