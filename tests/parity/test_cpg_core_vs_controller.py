"""Parity: cpg_core.c (SpikingCPG.fmu through fmpy, FMI 2.0 and 3.0) vs the Python controller it re-implements
(controller/spiking/ifa.py via controller.spiking.stepper.NetworkStepper, controller/runtime/core.py ServoMapper, common/robot.py).

The FMU's spike counters and last-spike times (one output each per neuron) give every spike when read after each
internal step; they are compared with NetworkStepper step by step, and the pulses with the controller's ServoMapper
(the command it sends) and with common.robot.Calibrations.pulse_us (unrounded).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_fmu_cpg import Slave

from common.robot import Calibrations, ServoCalibration
from controller.runtime.core import ServoMapper
from controller.spiking.params import bundled_params_path, load_params
from controller.spiking.stepper import NetworkStepper
from fmu.cpg.build import build_cpg_fmu

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

SECONDS = 4.0


def _run_both(slave: Slave, params, seconds=SECONDS, comm_steps=1, cals=None):
    """Step the FMU (communication step = comm_steps internal steps) and NetworkStepper side by side.

    Returns (max |spike time difference| s, spikes compared, max |pulse - ServoMapper| us,
    max |pulse - unrounded pulse| us, max |angle difference| rad)."""
    st = NetworkStepper(params)
    dt = params.dt_s
    names = st.neuron_names
    counts = [f"neuron.{n}.spike_count" for n in names]
    lasts = [f"neuron.{n}.last_spike_s" for n in names]
    servos = [params.servo_map[j].servo for j in st.joint_names]
    pulses = [f"servo.{s}.pulse_us" for s in servos]
    angles = [f"joint.{j}.angle_rad" for j in st.joint_names]
    given = {c.name: c for c in (cals or ())}
    cals = [given.get(s, ServoCalibration(name=s)) for s in servos]
    mapper = ServoMapper(st.joint_names, params.servo_map, cals)
    unrounded = Calibrations(cals)
    prev = np.zeros(len(names), dtype=np.int64)
    worst_t = worst_map = worst_raw = worst_angle = 0.0
    n_spikes = 0
    n_comm = int(round(seconds / (dt * comm_steps)))
    for k in range(n_comm):
        slave.step(k * comm_steps * dt, comm_steps * dt)
        py_spikes = {}
        for _ in range(comm_steps):
            a = st.step()
            for i, ts in st.spikes:
                py_spikes.setdefault(i, []).append(ts)
        c = slave.int(counts)
        fired = {int(i): int(c[i] - prev[i]) for i in np.nonzero(c - prev)[0]}
        prev = c
        assert fired == {i: len(v) for i, v in py_spikes.items()}, f"step {k}: spikes per neuron differ"
        if comm_steps == 1 and fired:
            last = slave.real(lasts)
            for i in fired:
                worst_t = max(worst_t, abs(last[i] - py_spikes[i][-1]))
                n_spikes += 1
        fa = slave.real(angles)
        worst_angle = max(worst_angle, float(np.max(np.abs(fa - a))))
        fp = slave.real(pulses)
        worst_map = max(worst_map, float(np.max(np.abs(fp - mapper.pulses_us(mapper.angles_deg(a))))))
        worst_raw = max(worst_raw, float(np.max(np.abs(fp - unrounded.pulse_us(mapper.angles_deg(a))))))
    return worst_t, n_spikes, worst_map, worst_raw, worst_angle


@pytest.mark.parametrize("version", [2, 3])
def test_spike_times_and_pulses_match_python_controller(cpg_fmus, version):
    """cpg_core.c vs NetworkStepper + ServoMapper: the same spikes in the same steps, spike times to rounding,
    the controller's pulses exactly, over 4 s of the bundled gait."""
    params = load_params(bundled_params_path())
    s = Slave(cpg_fmus[version])
    s.start()
    worst_t, n, worst_map, worst_raw, worst_angle = _run_both(s, params)
    s.free()
    assert n > 10000, f"only {n} spikes in {SECONDS} s: the network is not oscillating"
    assert worst_t < params.dt_s          # the requirement: within one integration step
    assert worst_t < 1e-9                 # in fact: the same arithmetic, rounding only
    assert worst_map == 0.0               # the controller's command (rounded to 1 us) exactly
    assert worst_raw <= 0.5 + 1e-9        # the unrounded pulse within the 1 us resolution
    assert worst_angle < 1e-9
    assert not s.log.errors()


def test_communication_step_of_many_internal_steps(cpg_fmus):
    """cpg_core.c vs NetworkStepper + ServoMapper with a 20 ms communication step (the command period): the same
    spikes and pulses as the 1 ms internal steps of the Python controller."""
    params = load_params(bundled_params_path())
    s = Slave(cpg_fmus[2])
    s.start()
    _, _, worst_map, _, worst_angle = _run_both(s, params, seconds=2.0, comm_steps=20)
    s.free()
    assert worst_map == 0.0 and worst_angle < 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_parameters_set_by_the_importer_act_like_python_params(cpg_fmus, version):
    """cpg_core.c vs NetworkStepper + ServoMapper with changed parameters: genes, calibration and servo map set
    by the importer before initialisation give what the Python controller gives with the same changed
    parameters (and not what the unchanged run gives)."""
    base = load_params(bundled_params_path())
    net = base.network
    genes = base.genes.copy()
    genes[net.gene("osc.a")] *= 1.3
    genes[net.gene("w.w_osc")] *= 0.8
    changed = dataclasses.replace(base, genes=genes)
    s = Slave(cpg_fmus[version])
    s.start(**{"osc.a": float(genes[net.gene("osc.a")]), "w.w_osc": float(genes[net.gene("w.w_osc")])})
    worst_t, n, worst_map, _, _ = _run_both(s, changed, seconds=2.0)
    s.free()
    assert n > 1000 and worst_t < 1e-9 and worst_map == 0.0
    # calibration (sign -1 as the Boolean parameter reversed) and servo map: the controller's ServoMapper with the same
    cal = ServoCalibration(name="left_hip", centre_us=1400.0, us_per_deg=12.5, sign=-1, min_us=900.0, max_us=1450.0)
    servo_map = dict(base.servo_map)
    servo_map["right_knee"] = dataclasses.replace(servo_map["right_knee"], gain=-0.7, offset_deg=15.0)
    mapped = dataclasses.replace(base, servo_map=servo_map)
    s = Slave(cpg_fmus[version])
    s.init()
    s.set_real({"servo.left_hip.centre_us": 1400.0, "servo.left_hip.us_per_deg": 12.5, "servo.left_hip.min_us": 900.0,
                "servo.left_hip.max_us": 1450.0, "joint.right_knee.servo_gain": -0.7,
                "joint.right_knee.servo_offset_deg": 15.0})
    s.fmu.setBoolean([s.vr["servo.left_hip.reversed"]], [True])
    s.exit_init()
    _, _, worst_map, _, _ = _run_both(s, mapped, seconds=1.0, cals=[cal])
    hip = s.real(["servo.left_hip.pulse_us"])[0]
    s.free()
    assert worst_map == 0.0 and 900.0 <= hip <= 1450.0
    # the unchanged network gives other spikes, so the comparison above can fail
    s = Slave(cpg_fmus[version])
    s.start()
    with pytest.raises(AssertionError):
        _run_both(s, changed, seconds=2.0)
    s.free()


def test_another_topology_compiles_and_matches(tmp_path):
    """cpg_core.c vs NetworkStepper + ServoMapper for another topology (the shape comes from the parameter file):
    Lewis's 12-neuron topology with default genes."""
    from controller.spiking.network import Network, load_topology
    from controller.spiking.params import NetworkParams, default_servo_map

    topo = load_topology("lewis12")
    params = NetworkParams(topology=topo, genes=Network(topo).default_genes, t_reset_s=0.5, topology_ref="lewis12",
                           servo_map=default_servo_map(topo))
    s = Slave(build_cpg_fmu(params, 2, tmp_path))
    assert sum(n.startswith("neuron.") and n.endswith(".spike_count") for n in s.vr) == len(topo.neurons)
    s.start()
    worst_t, n, worst_map, _, _ = _run_both(s, params, seconds=2.0)
    s.free()
    assert n > 50 and worst_t < 1e-9 and worst_map == 0.0


@pytest.mark.parametrize("name", ["gait_2hz_free", "gait_1p5hz_from_human"])
def test_the_walk_evolved_free_gait_builds_and_matches(tmp_path, name):
    """The walk stage's files (a feedback section beside the network) in the SpikingCPG FMU: the network part,
    spike for spike and pulse for pulse. The FMU has no sensor inputs, so its reflexes, sensory inputs and
    start-up ramp stay with the controller (docs/fmu-cpg.md)."""
    from controller.spiking.params import load_params

    path = Path(__file__).resolve().parents[2] / "controller" / "data" / f"{name}.json"
    params = load_params(path)
    assert params.feedback and params.stages[-1]["name"] == "walk"
    s = Slave(build_cpg_fmu(path, 2, tmp_path))
    s.start()
    worst_t, n, worst_map, _, _ = _run_both(s, params, seconds=2.0)
    s.free()
    assert n > 50 and worst_t < 1e-9 and worst_map == 0.0
