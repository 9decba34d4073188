"""controller.spiking.timescale: a network on a k times longer time axis is the same network, k times slower
(spikes, joint angles and the staged GA's own figures), and the walk stage starts from it with --freq."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.spiking import ifa
from controller.spiking.params import load_params
from controller.spiking.stepper import NetworkStepper
from controller.spiking.timescale import factor_for, stretched

ROOT = Path(__file__).resolve().parents[1]
FREE_1P5HZ = ROOT / "controller" / "data" / "gait_1p5hz_free.json"
K = 1.37        # not a round factor: nothing lines up by accident


@pytest.fixture(scope="module")
def pair():
    base = load_params(FREE_1P5HZ)
    return base, stretched(base, K)


def test_the_spikes_are_the_same_on_a_k_times_longer_axis(pair):
    """Each step of the slowed network is a step of the original k times shorter in its own time: the
    same spikes, at k times the time (to rounding), over several cycles."""
    base, slow = pair
    dt = 1e-4
    a = ifa.simulate(base.population(), 3.0, dt)
    b = ifa.simulate(slow.population(), 3.0 * K, dt * K)
    assert a.counts.sum() > 100
    np.testing.assert_array_equal(a.counts, b.counts)
    for i in range(base.population().n_neurons):
        np.testing.assert_allclose(b.train(0, i), K * a.train(0, i), rtol=0, atol=1e-9)


def test_the_joint_angles_are_the_same_on_a_k_times_longer_axis(pair):
    """The low-pass filters and the motor-pool gains scale with the network: the same angles per tick."""
    base, slow = pair
    fast_s, slow_s = NetworkStepper(base, dt_s=1e-4), NetworkStepper(slow, dt_s=K * 1e-4)
    worst = 0.0
    for _ in range(20_000):
        worst = max(worst, float(np.max(np.abs(fast_s.step() - slow_s.step()))))
    assert worst < 1e-9


def test_the_files_own_figures_scale_and_its_stages_say_how_it_was_made(pair):
    """refigured() measures the slowed file with its own synapse time constant: the frequency falls by k,
    phase and profile errors stay."""
    base, slow = pair
    a, b = base.achieved, slow.achieved
    assert b["frequency_hz_at_reference_dt"] == pytest.approx(a["frequency_hz_at_reference_dt"] / K, rel=1e-3)
    assert b["phase_deg_at_reference_dt"] == pytest.approx(a["phase_deg_at_reference_dt"], abs=0.5)
    assert b["mse_knee_deg2_at_reference_dt"] == pytest.approx(a["mse_knee_deg2_at_reference_dt"], rel=0.05)
    assert slow.tau_s == pytest.approx(K * base.tau_s) and slow.t_ref_s == pytest.approx(K * base.t_ref_s)
    assert slow.target["frequency_hz"] == pytest.approx(base.target["frequency_hz"] / K)
    made = slow.stages[-1]
    assert made["name"] == "timescale" and made["factor"] == K and len(made["base_sha256"]) == 64
    assert [s["name"] for s in slow.stages[:-1]] == [s["name"] for s in base.stages]


def test_a_frequency_is_reached_by_its_measured_factor():
    base = load_params(FREE_1P5HZ)
    k = factor_for(base, 1.0)
    assert k == pytest.approx(base.achieved["frequency_hz_at_reference_dt"] / 1.0)
    slow = stretched(base, k, 1.0)
    assert slow.achieved["frequency_hz_at_reference_dt"] == pytest.approx(1.0, abs=2e-3)
    assert slow.target["frequency_hz"] == 1.0


@pytest.mark.parametrize("factor", [0.0, -1.0, float("nan"), float("inf")])
def test_a_factor_that_is_not_a_positive_number_is_refused(factor):
    with pytest.raises(ValueError, match="time factor"):
        stretched(load_params(FREE_1P5HZ), factor)


@pytest.mark.parametrize("args, needle", [(["--freq", "9"], "outside"), (["--factor", "0"], "time factor")])
def test_the_command_line_refuses_in_one_line(tmp_path, args, needle):
    p = subprocess.run([sys.executable, "-m", "controller.spiking.timescale", str(FREE_1P5HZ), *args, "--out",
                        str(tmp_path / "x.json")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2 and needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.integration
def test_the_walk_stage_starts_from_the_network_slowed_to_freq(tmp_path):
    p = subprocess.run([sys.executable, "-m", "redbot_hil", "evolve", "--stage", "walk", "--params", str(FREE_1P5HZ),
                        "--freq", "1.0", "--population", "2", "--generations", "1", "--seconds", "1",
                        "--workers", "1", "--out", str(tmp_path / "w.json"), "--json"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    made = json.loads((tmp_path / "w.json").read_text())
    assert [s["name"] for s in made["stages"][-2:]] == ["timescale", "walk"]
    assert made["achieved"]["frequency_hz_at_reference_dt"] == pytest.approx(1.0, abs=2e-3)


def test_the_bundled_1p5hz_lossy_gait_is_the_2hz_lossy_gait_slowed(tmp_path):
    """controller/data/gait_1p5hz_lossy.json is made by the command line from gait_2hz_lossy.json (docs/walk.md):
    made again here, the same file."""
    data = ROOT / "controller" / "data"
    out = tmp_path / "g.json"
    p = subprocess.run([sys.executable, "-m", "controller.spiking.timescale", str(data / "gait_2hz_lossy.json"),
                        "--freq", "1.5", "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text()) == json.loads((data / "gait_1p5hz_lossy.json").read_text())
