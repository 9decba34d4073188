"""Modified Matsuoka oscillator: vector field, Jacobian, integrator accuracy, backends, time scale, variants."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller.matsuoka import oscillator as mk
from controller.matsuoka import stability as st
from controller.matsuoka.stability import find_limit_cycle, section_crossings


def test_default_period_is_the_gait_cycle():
    lc = find_limit_cycle(mk.MatsuokaParams())
    assert lc.period_s == pytest.approx(mk.DEFAULT_PERIOD_S, rel=1e-4)


def test_period_scales_linearly_with_time_scale():
    p1 = find_limit_cycle(mk.MatsuokaParams(time_scale=1.0)).period_s
    p3 = find_limit_cycle(mk.MatsuokaParams(time_scale=3.0)).period_s
    assert p1 == pytest.approx(mk.BASE_PERIOD_S, rel=1e-6)
    assert p3 / p1 == pytest.approx(3.0, rel=1e-6)


@pytest.mark.parametrize("output", mk.OUTPUTS)
def test_jacobian_matches_finite_differences(output):
    p = mk.MatsuokaParams(output=output, u0=mk.ABLATION_U0[output])
    rng = np.random.default_rng(3)
    for x in rng.uniform(-2.5, 2.5, size=(5, 4)):
        if output == "relu":  # keep away from the kink at u = 0
            x[[0, 2]] = np.where(np.abs(x[[0, 2]]) < 0.1, 0.5, x[[0, 2]])
        if output == "rectified_sin":  # and from sin u = 0
            x[[0, 2]] = np.where(np.abs(np.sin(x[[0, 2]])) < 0.1, 1.0, x[[0, 2]])
        eps = 1e-6
        fd = np.empty((4, 4))
        for j in range(4):
            dx = np.zeros(4)
            dx[j] = eps
            fd[:, j] = (mk.derivatives(x + dx, p) - mk.derivatives(x - dx, p)) / (2 * eps)
        np.testing.assert_allclose(mk.jacobian(x, p), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("output", mk.OUTPUTS)
def test_numba_and_numpy_backends_agree_with_coupling(output):
    p = mk.MatsuokaParams(output=output, u0=mk.ABLATION_U0[output])
    rng = np.random.default_rng(1)
    x0 = rng.uniform(-1, 1, size=(3, 4))
    coupling = rng.uniform(-0.3, 0.3, size=(3, 3))
    a = mk.network_rk4(p, x0, coupling, 2e-3, 500, record_every=7, backend="numba")
    b = mk.network_rk4(p, x0, coupling, 2e-3, 500, record_every=7, backend="numpy")
    assert a.shape == (1 + 500 // 7, 3, 4)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert np.max(np.abs(a[-1] - x0)) > 0.1  # it moved


def test_rk4_is_fourth_order():
    p = mk.MatsuokaParams()
    x0 = np.array([0.3, 0.0, -0.2, 0.1])
    ref = mk.advance(p, x0, 2.0, 1e-4)
    err = [np.max(np.abs(mk.advance(p, x0, 2.0, dt) - ref)) for dt in (8e-3, 4e-3)]
    assert 10.0 < err[0] / err[1] < 22.0     # 2^4 = 16 for a fourth-order method
    assert err[1] < 1e-5


def test_period_agrees_with_adaptive_scipy_integrator():
    p = mk.MatsuokaParams()
    x0 = np.array([0.5, 0.0, -0.5, 0.0])
    sol = solve_ivp(lambda t, x: mk.derivatives(x, p), (0.0, 30.0), x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    dense_output=True)
    t = np.linspace(14.0, 30.0, 160001)
    x = sol.sol(t).T
    period_ref = float(np.mean(np.diff(section_crossings(t, x))))
    assert find_limit_cycle(p, x0=x0).period_s == pytest.approx(period_ref, rel=1e-5)


def test_output_rate_is_the_time_derivative_of_output():
    p = mk.MatsuokaParams()
    dt = 1e-4
    t, x = mk.simulate(p, np.array([0.4, 0.1, -0.3, 0.0]), 3.0, dt)
    y = mk.output(x, p)
    fd = (y[2:] - y[:-2]) / (2 * dt)
    np.testing.assert_allclose(mk.output_rate(x[1:-1], p), fd, atol=1e-5 * np.max(np.abs(fd)))


def test_simulate_batches_independent_oscillators():
    p = mk.MatsuokaParams()
    x0 = mk.random_states(4, seed=2)
    _, xb = mk.simulate(p, x0, 1.0)
    for i in range(4):
        _, xi = mk.simulate(p, x0[i], 1.0)
        np.testing.assert_allclose(xb[:, i], xi, atol=1e-13)


@pytest.mark.parametrize("output", ["rectified_sin", "relu"])
def test_ablation_variants_run_at_the_gait_period(output):
    p = st.default_params(output)
    lc = find_limit_cycle(p)
    assert lc.period_s == pytest.approx(mk.DEFAULT_PERIOD_S, rel=1e-3)
    assert lc.stable and lc.amplitude > 0.1
    _, x = mk.simulate(p, lc.x_section, lc.period_s)
    y = mk.output(x, p)
    yf = mk.output_fn(output)[0](x[:, 0])
    assert np.min(yf) >= 0.0          # rectified: one-sided neuron outputs
    assert np.max(y) > 0 > np.min(y)  # the joint output alternates


def test_sine_output_is_bounded_and_reaches_the_caps():
    p = mk.MatsuokaParams()
    lc = find_limit_cycle(p)
    assert lc.y_max <= 2.0 and lc.y_min >= -2.0
    assert lc.amplitude > 1.9    # |u| passes pi/2: the sine caps (SEED-NOTES 4.2)


def test_relu_without_tonic_input_decays_to_rest():
    p = replace(st.default_params("relu"), u0=0.0)
    x = mk.advance(p, mk.random_states(3, seed=0), 20.0)
    assert np.max(np.abs(x)) < 1e-3
    with pytest.raises(ValueError, match="not differentiable"):
        find_limit_cycle(p)


@pytest.mark.parametrize("field, value, match", [
    ("tau_s", -0.1, "tau_s"), ("tau_prime_s", 0.0, "tau_prime_s"), ("w", float("nan"), "w:"),
    ("output", "tanh", "output"), ("beta", -1.0, "beta"), ("time_scale", 0.0, "time_scale")])
def test_bad_parameters_name_the_field(field, value, match):
    with pytest.raises(mk.MatsuokaParamsError, match=match):
        mk.MatsuokaParams(**{field: value})


def test_every_choice_has_a_reason():
    ch = mk.MatsuokaParams().choices()
    assert set(ch) == {"tau_s", "tau_prime_s", "beta", "w", "u0", "time_scale", "output"}
    assert all(len(c["reason"]) > 20 for c in ch.values())
    assert ch["w"]["value"] == 1.6 and ch["output"]["value"] == "sin"


def test_bad_simulation_input_is_rejected():
    p = mk.MatsuokaParams()
    with pytest.raises(ValueError, match="x0"):
        mk.simulate(p, np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="dt_s"):
        mk.simulate(p, np.zeros(4), 1.0, dt_s=0.0)
    with pytest.raises(ValueError, match="backend"):
        mk.network_rk4(p, np.zeros((1, 4)), None, 1e-3, 1, backend="cuda")
