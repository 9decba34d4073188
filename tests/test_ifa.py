"""IFA population simulation: seed A's neuron with a refractory period, exact spike times, numba == numpy ==
Stepper, and the 1 ms step against the 0.1 ms reference."""
from __future__ import annotations

import numpy as np
import pytest

from controller.spiking import ifa
from controller.spiking.ifa import DEFAULTS as D


def single(**kw) -> ifa.Population:
    base = dict(a=D.a, b=D.b, ginc=D.ginc, d=D.d, tau=D.tau, v_thresh=D.v_thresh, c=D.c, t_reset=D.t_reset, v0=0.0)
    base.update(kw)
    return ifa.Population(**{k: np.full((1, 1), float(v)) for k, v in base.items()}, pre=[], post=[],
                          w=np.zeros((1, 0)))


def half_centre(P: int = 1, rng=None, **kw) -> ifa.Population:
    """SEED-NOTES 1.2 sanity network: two neurons, mutual inhibition -400, tau 1 s, ginc 3, t_reset 0.5 s
    (the notes' model has no refractory period: t_ref 0 unless given)."""
    base = dict(a=130.0, b=1.0, ginc=3.0, d=-1.0, tau=1.0, v_thresh=1.0, c=0.0, t_reset=0.5, t_ref=0.0)
    base.update(kw)
    arr = {k: np.full((P, 2), float(v)) for k, v in base.items()}
    if rng is not None:
        for k in ("a", "ginc", "tau"):
            arr[k] *= rng.uniform(0.8, 1.2, (P, 1))
    arr["v0"] = np.tile([0.0, -1.0], (P, 1))
    t_ref = arr.pop("t_ref")
    return ifa.Population(**arr, pre=[0, 1], post=[1, 0], w=np.full((P, 2), -400.0), t_ref=t_ref)


def test_uncoupled_default_neuron_fires_125_hz():
    sp = ifa.simulate(single(), 3.0)
    t = sp.train(0, 0)
    rate = np.sum((t >= 1.0) & (t < 3.0)) / 2.0
    assert abs(rate - 125.0) <= 5.0, rate


def test_half_centre_alternates_at_about_1_hz():
    sp = ifa.simulate(half_centre(), 8.0)
    on = []
    for n in range(2):
        t = sp.train(0, n)
        on.append(t[1:][np.diff(t) > 0.2])
    period = np.diff(on[0][on[0] > 2.0]).mean()
    assert period == pytest.approx(1.0, abs=0.03)
    # the two neurons alternate: each CPG2 onset lies between consecutive CPG1 onsets
    o1 = on[0][on[0] > 2.0]
    for a, b in zip(o1[:-1], o1[1:]):
        assert np.sum((on[1] > a) & (on[1] < b)) == 1


@pytest.mark.parametrize("t_ref", [0.0, D.t_ref, 2.5e-3])
def test_numba_and_numpy_give_the_same_spikes(t_ref):
    pop = half_centre(P=6, rng=np.random.default_rng(3), t_ref=t_ref)
    s1 = ifa.simulate(pop, 3.0, backend="numba")
    s2 = ifa.simulate(pop, 3.0, backend="numpy")
    assert s1.counts.sum() > 100
    np.testing.assert_array_equal(s1.counts, s2.counts)
    np.testing.assert_allclose(s1.times, s2.times, atol=1e-6, equal_nan=True)


@pytest.mark.parametrize("dt", [1e-3, 1e-4, 1e-5])
def test_refractory_period_caps_the_rate_whatever_the_step(dt):
    # a neuron driven far above threshold: without the refractory period it fires once per step (the ceiling)
    pop = single(a=1e6, ginc=0.0)
    t = ifa.simulate(pop, 0.2, dt_s=dt).train(0, 0)
    isi = np.diff(t)
    assert isi.min() >= D.t_ref - 1e-12
    assert isi.mean() == pytest.approx(D.t_ref + np.log(1e6 / (1e6 - 1.0)), rel=1e-6)   # t_ref + charge time
    ceiling = ifa.simulate(single(a=1e6, ginc=0.0, t_ref=0.0), 0.2, dt_s=dt).train(0, 0)
    assert np.diff(ceiling).mean() == pytest.approx(dt, rel=1e-3)   # what the step alone would allow


def test_refractory_neuron_ignores_input_until_its_period_ends():
    # neuron 0 fires at t = 0 (v0 above threshold); neuron 1's strong excitation arrives during its refractory
    # period and only acts after it: the second spike comes t_ref + its charge time later
    base = dict(a=0.0, b=0.0, ginc=0.0, d=-1.0, tau=1.0, v_thresh=1.0, c=0.0, t_reset=10.0)
    arr = {k: np.full((1, 2), v) for k, v in base.items()}
    arr["v0"] = np.array([[2.0, 2.0]])
    for dt in (1e-3, 1e-4):
        pop = ifa.Population(**arr, pre=[1], post=[0], w=np.array([[500.0]]), t_ref=2e-3)
        t0 = ifa.simulate(pop, 0.02, dt_s=dt).train(0, 0)
        assert t0[0] == 0.0 and t0[1] > 2e-3
        # after t_ref the input 500 exp(-t / tau_s) charges v from 0: 500 tau_s (exp(-t_ref / tau_s) - exp(-t / tau_s)) = 1
        assert t0[1] == pytest.approx(-0.010 * np.log(np.exp(-2e-3 / 0.010) - 1.0 / (500.0 * 0.010)), abs=1e-4)


def test_compact_trains_and_the_dense_times_agree():
    # simulate() stores spikes compactly; the NaN-padded dense array is built on first access
    sp = ifa.simulate(half_centre(P=3, rng=np.random.default_rng(5)), 2.0, max_rate_hz=20.0)
    trains = [[sp.train(p, i) for i in range(2)] for p in range(3)]
    assert sp.overflow.any() and not sp.overflow.all() and sp.counts.sum() > 100
    for p in range(3):
        for i in range(2):
            k = min(sp.counts[p, i], sp.times.shape[2])
            assert trains[p][i].size == k
            np.testing.assert_array_equal(sp.times[p, i, :k], trains[p][i])
            assert np.isnan(sp.times[p, i, k:]).all()


def test_stepper_gives_the_same_spikes_as_simulate():
    pop = half_centre(P=1)
    sp = ifa.simulate(pop, 2.5)
    st = ifa.Stepper(pop, D.dt_s)
    got = [[], []]
    for _ in range(2500):
        for i, t in st.step():
            got[i].append(t)
    for n in range(2):
        np.testing.assert_allclose(got[n], sp.train(0, n), atol=1e-9)


def test_spike_times_are_sub_step_exact_for_constant_drive():
    # Without adaptation the exponential-Euler path is exact, so 1 ms and 0.01 ms steps agree closely.
    coarse = ifa.simulate(single(ginc=0.0), 0.5, dt_s=1e-3).train(0, 0)
    fine = ifa.simulate(single(ginc=0.0), 0.5, dt_s=1e-5).train(0, 0)
    assert coarse.size == fine.size > 50
    np.testing.assert_allclose(coarse, fine, atol=1e-9)
    # analytic: v held at 0 for t_ref, then v' = a - v charges from 0 to 1 in ln(a / (a - 1))
    isi_s = D.t_ref + np.log(1.0 / (1.0 - 1.0 / D.a))
    assert np.diff(coarse).mean() == pytest.approx(isi_s, rel=1e-9)


def test_adaptation_resets_after_t_reset_of_silence():
    # v0 above threshold: one spike at t = 0, then the drive (a < b*v_thresh) keeps the neuron silent.
    st = ifa.Stepper(single(a=0.5, v0=2.0, ginc=2.0, tau=1.0, t_reset=0.3), 1e-3)
    st.step()
    g_after_spike = st.g[0]
    assert g_after_spike > 1.5
    for _ in range(250):
        st.step()
    assert 0 < st.g[0] < g_after_spike   # decaying, not yet reset
    for _ in range(100):
        st.step()
    assert st.g[0] == 0.0                # silent for longer than t_reset: adaptation reset


def test_overflow_is_flagged_not_silently_truncated():
    sp = ifa.simulate(single(ginc=0.0), 1.0, max_rate_hz=10.0)
    assert sp.counts[0, 0] > sp.times.shape[2]
    assert sp.overflow[0, 0]


@pytest.mark.parametrize("field", ["tau", "t_reset"])
def test_non_positive_time_constants_are_rejected_by_name(field):
    with pytest.raises(ValueError, match=field):
        single(**{field: 0.0})


def test_bad_backend_and_duration_are_rejected():
    with pytest.raises(ValueError, match="backend"):
        ifa.simulate(single(), 0.1, backend="cuda")
    with pytest.raises(ValueError, match="duration_s"):
        ifa.simulate(single(), float("nan"))


def test_1_ms_steps_match_the_0p1_ms_reference_on_a_half_centre_with_a_knee():
    # CPG1/CPG2 half-centre plus a knee neuron charged by CPG1 (the gait stage's structure)
    base = dict(a=130.0, b=1.0, ginc=3.0, d=-1.0, tau=1.0, v_thresh=1.0, c=0.0, t_reset=0.5)
    arr = {k: np.array([[v, v, v]]) for k, v in base.items()}
    arr["a"][0, 2], arr["ginc"][0, 2], arr["tau"][0, 2] = 0.5, 1.0, 0.5
    arr["v0"] = np.array([[0.0, -1.0, 0.0]])
    pop = ifa.Population(**arr, pre=[0, 1, 0], post=[1, 0, 2], w=np.array([[-400.0, -400.0, 6.0]]))
    assert pop.t_ref[0, 0] == D.t_ref   # the model's refractory period by default
    res = {}
    for dt in (1e-3, 1e-4):
        sp = ifa.simulate(pop, 6.0, dt_s=dt)
        t1, t3 = sp.train(0, 0), sp.train(0, 2)
        on1 = t1[1:][np.diff(t1) > 0.2]
        on1 = on1[on1 > 2.0]
        delay = [t3[t3 > o][0] - o for o in on1]
        res[dt] = (np.diff(on1).mean(), np.mean(delay), sp.counts[0, 0])
    (p1, d1, n1), (p2, d2, n2) = res[1e-3], res[1e-4]
    assert p1 == pytest.approx(p2, rel=0.01)        # period within 1 %
    assert d1 == pytest.approx(d2, abs=1e-3)        # knee onset delay within 1 ms
    assert n1 == pytest.approx(n2, rel=0.02)        # spike counts within 2 %


def test_a_pickled_stepper_goes_on_with_the_same_spikes_and_the_same_compiled_code():
    # the controller swaps in steppers evolved (and pickled) in a worker process: the copy must continue
    # exactly, and without a second compiled specialisation (loading one took 5 ms on a live tick)
    import pickle

    import numba

    pop = half_centre(P=1)
    assert not pop.w.flags.writeable   # as from a parameter file: Population broadcasts to a read-only view
    a = ifa.Stepper(pop)
    for _ in range(700):
        a.step()
    b = pickle.loads(pickle.dumps(a))
    n_compiled = len(ifa._RUN.signatures)
    got_a, got_b = [], []
    for _ in range(1500):
        got_a += a.step()
        got_b += b.step()
    assert got_a == got_b and len(got_a) > 20
    assert len(ifa._RUN.signatures) == n_compiled
    for name, arr in vars(a._k).items():   # the same argument types, so the same compiled kernel
        if isinstance(arr, np.ndarray):
            assert numba.typeof(arr) == numba.typeof(getattr(b._k, name)), name
