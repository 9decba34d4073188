"""Spikes -> LPF -> angle -> pulse width: exact filter, clamping, and the one-tick stepper."""
from __future__ import annotations

import math

import numpy as np
import pytest

from common.config import ServoCalibration
from controller.spiking import ifa
from controller.spiking.network import Network, load_topology
from controller.spiking.params import NetworkParams
from controller.spiking.stepper import LowPass, NetworkStepper, lpf_sample


def test_lpf_has_unit_area_and_settles_at_the_rate():
    spikes = np.arange(0, 2.0, 0.01)        # 100 Hz
    y = lpf_sample(spikes, np.array([1.995]), tau_s=0.05)
    assert y[0] == pytest.approx(100.0, rel=0.06)
    one = lpf_sample(np.array([0.1]), np.array([0.05, 0.1, 0.15]), tau_s=0.05)
    assert one[0] == 0.0 and one[1] == pytest.approx(20.0) and one[2] == pytest.approx(20.0 * math.exp(-1))


def test_stepped_lpf_equals_the_exact_samples():
    rng = np.random.default_rng(1)
    spikes = np.sort(rng.uniform(0, 1, 40))
    dt = 1e-3
    lp = LowPass(0.05)
    stepped = []
    for k in range(1, 1001):
        t_end = k * dt
        stepped.append(lp.step(dt, t_end, spikes[(spikes > t_end - dt) & (spikes <= t_end)]))
    exact = lpf_sample(spikes, dt * np.arange(1, 1001), 0.05)
    np.testing.assert_allclose(stepped, exact, rtol=1e-9, atol=1e-9)


def test_pulse_width_follows_the_calibration_and_is_always_clamped():
    cal = ServoCalibration(name="left_knee", centre_us=1500, us_per_deg=10, sign=-1, min_us=1000, max_us=2000)
    assert cal.pulse_us(10.0) == 1400.0
    np.testing.assert_array_equal(cal.pulse_us([-1000.0, 1000.0, np.inf, -np.inf]), [2000.0, 1000.0, 1000.0, 2000.0])
    assert cal.pulse_us(float("nan")) == 1500.0  # no command -> centre, never out of range


def test_network_stepper_reproduces_simulate_spikes_and_angles():
    net = Network(load_topology("redbot"))
    g = net.default_genes.copy()
    for k in range(1, 5):  # drive the hip pool from the hip neuron so the joint moves
        g[net.gene(f"w.w_hip_m{k}_own_hip")] = 10.0 * k
        g[net.gene(f"gain.g_hip_m{k}")] = 0.1
    params = NetworkParams(topology=net.topology, genes=g, t_reset_s=0.5)
    stepper = NetworkStepper(params, dt_s=1e-3)
    n_ticks = 1500
    got: dict[int, list[float]] = {}
    angles = []
    for _ in range(n_ticks):
        angles.append(stepper.step())
        for i, t in stepper.spikes:
            got.setdefault(i, []).append(t)
    pop, names = net.population(g[None], 0.5)
    sp = ifa.simulate(pop, n_ticks * 1e-3)
    assert sp.counts.sum() > 100
    for i in range(len(names)):
        np.testing.assert_allclose(got.get(i, []), sp.train(0, i), atol=1e-9)
    ts = 1e-3 * np.arange(1, n_ticks + 1)
    ref = net.joint_angles(g, sp, 0, names, ts)
    k = stepper.joint_names.index("left_hip")
    np.testing.assert_allclose(np.degrees(np.array(angles)[:, k]), ref["left_hip"], atol=1e-6)
    assert np.ptp(ref["left_hip"]) > 1.0

