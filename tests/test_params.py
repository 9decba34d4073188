"""Parameter file: round trip, and every bad value is an error that names its field."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from common.errors import UsageError
from controller.spiking.network import Network, load_topology
from controller.spiking.params import (
    PARAMS_VERSION,
    NetworkParams,
    ParamsError,
    load_params,
    params_from_dict,
    save_params,
    topology_hash,
)

DATA = Path(__file__).parent / "data"


@pytest.fixture
def params() -> NetworkParams:
    net = Network(load_topology("redbot"))
    return NetworkParams(topology=net.topology, genes=net.default_genes * 1.5, t_reset_s=0.33,
                         target={"frequency_hz": 1.5, "phase_deg": 45.0}, achieved={"frequency_hz": 1.49},
                         stages=[{"name": "frequency", "generations": 2, "fitness": 1e-6, "wall_s": 0.1}], seed=3)


def test_round_trip(tmp_path, params):
    path = tmp_path / "p.json"
    save_params(params, path)
    back = load_params(path)
    np.testing.assert_array_equal(back.genes, params.genes)
    assert back.t_reset_s == 0.33 and back.topology.name == "redbot" and back.seed == 3
    assert back.target == params.target and back.stages == params.stages
    assert set(back.servo_map) == {"left_hip", "right_hip", "left_knee", "right_knee"}


def test_inline_topology_round_trip(tmp_path, params):
    params.topology_ref = None
    path = tmp_path / "p.json"
    save_params(params, path)
    assert isinstance(json.loads(path.read_text())["topology"], dict)
    assert load_params(path).topology.neurons == params.topology.neurons


def corrupt(params, fn) -> dict:
    d = json.loads(json.dumps(params.to_dict()))
    fn(d)
    return d


@pytest.mark.parametrize("fn, field", [
    (lambda d: d.update(version=3), "version"),
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d["genes"].update({"osc.tau": -1.0}), "osc.tau"),
    (lambda d: d["genes"].update({"knee.ginc": -0.1}), "knee.ginc"),
    (lambda d: d["genes"].update({"w.w_osc": float("inf")}), "w.w_osc"),
    (lambda d: d["genes"].update({"osc.a": "fast"}), "osc.a"),
    (lambda d: d["genes"].pop("gain.g_hip_m1"), "gain.g_hip_m1"),
    (lambda d: d["genes"].update({"osc.zeta": 1.0}), "osc.zeta"),
    (lambda d: d.update(t_reset_s=0.0), "t_reset_s"),
    (lambda d: d.update(dt_s=1.0), "dt_s"),
    (lambda d: d.update(topology="nonesuch"), "topology"),
    (lambda d: d["servo_map"].update({"left_ankle": {"servo": "x"}}), "left_ankle"),
])
def test_bad_values_name_the_field(params, fn, field):
    with pytest.raises(ParamsError, match=field):
        params_from_dict(corrupt(params, fn))


def test_inline_topology_with_unknown_node_names_it(params):
    params.topology_ref = None
    d = corrupt(params, lambda d: d["topology"]["edges"].append(["cpg1", "ghost_neuron", "w_osc"]))
    with pytest.raises(ParamsError, match="ghost_neuron"):
        params_from_dict(d)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ParamsError, match="cannot read"):
        load_params(tmp_path / "absent.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ParamsError, match="not valid JSON"):
        load_params(bad)


def test_bundled_1p5hz_human_file_walks_at_1p5hz_with_legs_half_a_period_apart():
    from controller.spiking.params import bundled_params_path
    from controller.spiking.stepper import NetworkStepper

    p = load_params(bundled_params_path())
    assert p.target["frequency_hz"] == 1.5 and p.target["phase_deg"] == 45.0
    assert p.achieved["mse_hip_deg2"] < 7.5 and p.achieved["mse_knee_deg2"] < 7.5
    st = NetworkStepper(p, dt_s=1e-3)
    angles = np.degrees(np.array([st.step() for _ in range(4000)]))[2000:]   # after the start-up
    hip_l = angles[:, st.joint_names.index("left_hip")]
    hip_r = angles[:, st.joint_names.index("right_hip")]
    assert 25.0 < np.ptp(hip_l) < 60.0                       # human hip range is about 40 deg
    x = hip_l - hip_l.mean()
    ac = np.array([np.dot(x[:-k], x[k:]) for k in range(1, 1000)])
    period_s = (np.argmax(ac[400:]) + 401) * 1e-3             # first autocorrelation peak after 0.4 s
    assert abs(1.0 / period_s - 1.5) / 1.5 < 0.02            # claim A10: periodic at the commanded 1.5 Hz
    lag = np.argmax([np.dot(x[:-k], (hip_r - hip_r.mean())[k:]) for k in range(1, 700)]) + 1
    assert abs(lag * 1e-3 - period_s / 2) < 0.02             # right hip follows half a period later


def test_an_inline_topology_with_its_hash_is_self_contained(tmp_path, params):
    params.topology_ref = None
    path = tmp_path / "p.json"
    save_params(params, path)
    d = json.loads(path.read_text())
    assert isinstance(d["topology"], dict) and d["topology_sha256"] == topology_hash(params.topology)
    assert d["t_ref_s"] == params.t_ref_s and d["version"] == PARAMS_VERSION


@pytest.mark.parametrize("fn, words", [
    (lambda d: d.update(topology_sha256="0" * 64), "does not match"),
    (lambda d: d.pop("topology_sha256"), "topology_sha256' is missing"),
    (lambda d: d.update(topology="redbot_v1"), "does not match"),
])
def test_a_file_that_cannot_be_re_simulated_is_refused_in_one_line(params, fn, words):
    with pytest.raises(ParamsError, match=words) as e:
        params_from_dict(corrupt(params, fn))
    assert isinstance(e.value, UsageError) and "\n" not in str(e.value)


def test_an_edited_inline_topology_no_longer_matches_its_hash(params):
    params.topology_ref = None
    d = corrupt(params, lambda d: d["topology"]["groups"]["osc"].update(a=1.0))
    with pytest.raises(ParamsError, match="does not match"):
        params_from_dict(d)


def test_a_version_1_file_loads_with_one_warning_line_naming_the_figures(caplog, monkeypatch):
    # the bundled gait as it was before version 2 (tests/data): knee pools fed by the hips, no refractory period
    import controller.spiking.params as params_module

    monkeypatch.setattr(params_module, "_WARNED", set())   # whatever loaded it before in this process
    with caplog.at_level(logging.WARNING):
        p = load_params(DATA / "params_v1_gait_1p5hz_human.json")
    assert p.topology.name == "redbot_v1" and p.t_ref_s == 0.0
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "\n" not in lines[0]
    assert "version 1" in lines[0] and "mse_hip_deg2_at_reference_dt" in lines[0] and "max_rate_hz" in lines[0]


def test_a_network_at_the_step_ceiling_loads_with_a_warning_naming_max_rate_hz(tmp_path, params, caplog):
    d = corrupt(params, lambda d: d["achieved"].update(reference_dt_s=1e-4, frequency_hz_at_reference_dt=1.5,
                                                       phase_deg_at_reference_dt=45.0, max_rate_hz=1000.0))
    path = tmp_path / "ceiling.json"
    path.write_text(json.dumps(d))
    with caplog.at_level(logging.WARNING):
        load_params(path)
        load_params(path)   # once per file and process (the controller loads it for its preflight and its run)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "max_rate_hz 1000" in lines[0]
    caplog.clear()
    d["achieved"]["max_rate_hz"] = 480.0
    path = tmp_path / "fine.json"
    path.write_text(json.dumps(d))
    with caplog.at_level(logging.WARNING):
        load_params(path)
    assert not caplog.records
