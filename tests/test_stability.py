"""Linear stability (B1), oscillation condition, limit cycle and Floquet multipliers (B2) of the seed-B oscillator."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from controller.matsuoka import oscillator as mk
from controller.matsuoka import stability as st


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two multisets of complex numbers after pairing them greedily."""
    b = list(b)
    worst = 0.0
    for z in a:
        j = int(np.argmin([abs(z - w) for w in b]))
        worst = max(worst, abs(z - b.pop(j)))
    return worst


def test_b1_default_origin_is_an_unstable_focus_and_eigenvalues_match_quadratics():
    p = mk.MatsuokaParams()
    a = st.analyse(p)
    np.testing.assert_array_equal(a.x_star, np.zeros(4))
    assert a.kind == "unstable focus"
    anti = a.anti_phase.roots
    assert np.all(anti.real > 0) and np.all(np.abs(anti.imag) > 0)       # complex pair, Re > 0
    assert a.in_phase.max_real < 0
    quad_roots = np.concatenate([a.anti_phase.roots, a.in_phase.roots])
    assert _match(a.eigenvalues, quad_roots) < 1e-9
    assert _match(np.linalg.eigvals(a.jacobian), quad_roots) < 1e-9


@pytest.mark.parametrize("kw", [dict(u0=1.6), dict(u0=-0.7, w=2.2), dict(output="rectified_sin", u0=1.0),
                                dict(output="relu", u0=1.0), dict(beta=1.2, w=3.0), dict(w=0.5, time_scale=1.0)])
def test_eigenvalues_match_quadratics_away_from_the_default(kw):
    p = replace(mk.MatsuokaParams(), **kw)
    a = st.analyse(p)
    np.testing.assert_allclose(mk.derivatives(a.x_star, p), 0.0, atol=1e-12)   # it is an equilibrium
    _, fp = mk.output_fn(p.output)
    assert a.k == pytest.approx(float(fp(a.x_star[0])))
    scale = max(1.0, float(np.max(np.abs(a.eigenvalues))))
    assert _match(a.eigenvalues, np.concatenate([a.anti_phase.roots, a.in_phase.roots])) < 1e-9 * scale


@pytest.mark.parametrize("a1, a0, kind", [
    (-2.0, 5.0, "unstable focus"), (-5.0, 4.0, "unstable node"), (1.0, -3.0, "saddle"),
    (2.0, 5.0, "stable focus"), (5.0, 4.0, "stable node"), (0.0, 4.0, "centre/degenerate"),
    (3.0, 0.0, "centre/degenerate")])
def test_classify_quadratic_covers_every_class(a1, a0, kind):
    got, why = st.classify_quadratic(a1, a0)
    assert got == kind and why
    r = st.quadratic_roots(a1, a0)
    np.testing.assert_allclose(r * r + a1 * r + a0, 0.0, atol=1e-12)


def test_symmetric_equilibrium_with_tonic_input_solves_its_equation():
    p = replace(mk.MatsuokaParams(), u0=1.6)
    u = st.symmetric_equilibria(p)
    assert u.size >= 1
    assert np.all(np.abs(u + (p.beta + p.w) * np.sin(u) - p.u0) < 1e-12)
    assert 0 < u[0] < p.u0     # the principal one lies between 0 and u0 and is the nearest to 0


def test_weak_mutual_inhibition_is_rejected_with_reason_and_really_decays():
    p = replace(mk.MatsuokaParams(), w=1.05)
    v = st.check_oscillation(p)
    assert not v.ok and v.kind == "stable focus"
    assert "1 + tau/tau'" in v.why and "dies out" in v.why
    x = mk.advance(p, mk.random_states(3, seed=4), 40.0)
    assert np.max(np.abs(x)) < 1e-3
    with pytest.raises(ValueError, match="no limit cycle"):
        st.find_limit_cycle(p)


def test_strong_mutual_inhibition_is_a_saddle_and_one_neuron_wins():
    p = replace(mk.MatsuokaParams(), w=4.0)
    v = st.check_oscillation(p)
    assert not v.ok and v.kind == "saddle"
    assert "1 + beta k" in v.why and "one neuron wins" in v.why
    x = mk.advance(p, mk.random_states(3, seed=5), 30.0)
    np.testing.assert_allclose(mk.derivatives(x, p), 0.0, atol=1e-5)   # settled at an equilibrium ...
    assert np.all(np.abs(x[:, 0] - x[:, 2]) > 1.0)                       # ... with the neurons apart


def test_relu_without_tonic_input_is_degenerate():
    v = st.check_oscillation(replace(st.default_params("relu"), u0=0.0))
    assert not v.ok and v.kind == "centre/degenerate" and "not differentiable" in v.why


def test_default_passes_the_oscillation_check_without_other_stable_equilibria():
    v = st.check_oscillation(mk.MatsuokaParams())
    assert v.ok and v.kind == "unstable focus" and v.other_stable == ()
    eqs = st.equilibria(mk.MatsuokaParams())
    assert len(eqs) == 1 and np.allclose(eqs[0][0], 0.0)


def test_other_stable_equilibria_are_reported():
    p = replace(mk.MatsuokaParams(), w=2.5)
    v = st.check_oscillation(p)
    assert v.ok and len(v.other_stable) == 2 and "other stable equilibria" in v.why
    x = np.array(v.other_stable[0])
    np.testing.assert_allclose(mk.derivatives(x, p), 0.0, atol=1e-9)
    assert np.max(np.abs(mk.advance(p, x + 1e-3, 20.0) - x)) < 1e-6    # it really attracts


def test_b2_five_random_starts_converge_to_one_limit_cycle():
    p = mk.MatsuokaParams()
    x0 = mk.random_states(5, seed=11, scale=2.0)
    lcs = [st.find_limit_cycle(p, x0=x) for x in x0]
    periods = np.array([lc.period_crossings_s for lc in lcs])
    amps = np.array([lc.amplitude for lc in lcs])
    assert np.ptp(periods) / periods.mean() < 0.01
    assert np.ptp(amps) / amps.mean() < 0.02
    # one cycle, not five: every run crosses the section u_f = u_e at the same state
    sec = np.array([lc.x_section for lc in lcs])
    assert np.max(np.abs(sec - sec[0])) < 1e-6
    for lc in lcs:
        assert lc.stable and np.max(np.abs(lc.floquet_multipliers)) < 1.0
        assert abs(lc.trivial_multiplier - 1.0) < 1e-6


def test_floquet_multipliers_match_the_poincare_return_map():
    p = mk.MatsuokaParams()
    lc = st.find_limit_cycle(p)
    xn, t_ret = st.poincare_map(p, lc.x_section)
    np.testing.assert_allclose(xn, lc.x_section, atol=1e-9)
    assert t_ret == pytest.approx(lc.period_s, rel=1e-9)

    def section_map(z):  # coordinates on the section: (u_f = u_e, v_f, v_e)
        x, _ = st.poincare_map(p, np.array([z[0], z[1], z[0], z[2]]))
        return np.array([(x[0] + x[2]) / 2, x[1], x[3]])

    z0 = lc.x_section[[0, 1, 3]]
    eps = 1e-6
    jac = np.column_stack([(section_map(z0 + e) - section_map(z0 - e)) / (2 * eps) for e in np.eye(3) * eps])
    mu_map = np.sort(np.abs(np.linalg.eigvals(jac)))[::-1]
    assert mu_map[0] == pytest.approx(abs(lc.floquet_multipliers[0]), rel=1e-4)
    assert 0.01 < abs(lc.floquet_multipliers[0]) < 1.0


def test_relaxation_cycle_near_the_saddle_threshold_is_found():
    p = replace(mk.MatsuokaParams(), w=3.3)
    assert st.check_oscillation(p).kind == "unstable node"
    lc = st.find_limit_cycle(p)
    assert lc.stable and lc.period_s > 3 * mk.DEFAULT_PERIOD_S   # much slower than the focus case


def test_summary_is_json_ready_and_consistent():
    import json
    s = json.loads(json.dumps(st.summary()))
    assert s["equilibrium_class"] == "unstable focus" and s["oscillation_ok"] and s["limit_cycle_stable"]
    assert s["limit_cycle_period_s"] == pytest.approx(mk.DEFAULT_PERIOD_S, rel=1e-4)
    assert max(re for re, _ in s["eigenvalues"]) > 0
    bad = json.loads(json.dumps(st.summary(replace(mk.MatsuokaParams(), w=4.0))))
    assert not bad["oscillation_ok"] and "limit_cycle_period_s" not in bad
