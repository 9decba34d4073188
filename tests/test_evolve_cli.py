"""`redbot-hil evolve`: JSON output, parameter file, figures, and one-line errors with exit code 2."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from controller.spiking.gaitdata import GaitDataError, human_profile, load_gait_csv, parse_gait_csv
from controller.spiking.params import load_params
from redbot_hil.cli import main


def run(args, capsys):
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_result_and_parameter_file(tmp_path, capsys):
    out_file = tmp_path / "p.json"
    rc, out, err = run(["evolve", "--freq", "2.0", "--phase", "60", "--seed", "1", "--out", str(out_file), "--json"],
                       capsys)
    assert rc == 0, err
    assert len(out.splitlines()) == 1          # --json: one line
    d = json.loads(out)
    assert [s["name"] for s in d["stages"]] == ["frequency", "gait"]
    for s in d["stages"]:
        assert set(s) >= {"name", "generations", "fitness", "wall_s"}
    assert abs(d["phase_deg"] - 60.0) < 1.0 and abs(d["frequency_paper_hz"] - 2.0) < 0.04
    assert abs(d["frequency_hz"] - 2.0) < 0.1   # onset-to-onset: the seed's fitness does not pin it (docs)
    assert "mse_hip_deg2" not in d
    # every figure at the 0.1 ms reference step too, and the GA accepted the network at both
    for key in ("frequency_hz_at_reference_dt", "phase_deg_at_reference_dt", "angle_phase_deg", "max_rate_hz",
                "reference_dt_s", "duty", "duty_at_reference_dt"):
        assert d[key] is not None and d[key] > 0, key
    assert abs(d["phase_deg_at_reference_dt"] - 60.0) < 1.0 and d["accepted"] is True
    assert d["reference_dt_s"] == 1e-4 and d["max_rate_hz"] <= 500.0
    assert len(out.strip().splitlines()) == 1
    p = load_params(out_file)
    assert p.target["frequency_hz"] == 2.0 and p.achieved["phase_deg"] == pytest.approx(d["phase_deg"])
    assert p.t_reset_s == pytest.approx(0.25)


@pytest.mark.integration   # the whole pipeline with both profile stages (tests/test_stages.py has the stages alone)
def test_user_profile_csv_and_mse_fields(tmp_path, capsys):
    hp = human_profile()
    csv = tmp_path / "mine.csv"
    lines = ["gait_cycle_percent,hip_flexion_deg,knee_flexion_deg"]
    lines += [f"{p:g},{h:.4f},{k:.4f}" for p, h, k in zip(hp.percent, hp.hip_deg, hp.knee_deg)]
    csv.write_text("\n".join(lines) + "\n")
    rc, out, err = run(["evolve", "--freq", "1.5", "--phase", "45", "--profile", str(csv), "--out",
                        str(tmp_path / "p.json"), "--json"], capsys)
    assert rc == 0, err
    d = json.loads(out)
    assert d["mse_hip_deg2"] < 7.5 and d["mse_knee_deg2"] < 7.5
    assert d["mse_hip_deg2_at_reference_dt"] < 7.5 and d["mse_knee_deg2_at_reference_dt"] < 7.5
    assert [s["name"] for s in d["stages"]][2:] == ["profile_knee", "profile_hip"]


@pytest.mark.parametrize("args, words", [
    (["--freq", "4.0", "--phase", "45"], "0.5..3.5 Hz"),
    (["--freq", "0.2", "--phase", "45"], "0.5..3.5 Hz"),
    (["--freq", "1.0", "--phase", "-10"], "1..175 deg"),
    (["--freq", "1.0", "--phase", "45", "--profile", "/nonexistent/gait.csv"], "no such file"),
    (["--freq", "1.0", "--phase", "45", "--topology", "nonesuch"], "unknown topology"),
    (["--freq", "1.0", "--phase", "45", "--topology", "lewis12"], "cannot be staged"),
    (["--freq", "1.0", "--phase", "45", "--dt-ms", "5"], "0.05..1 ms"),
])
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, capsys, args, words):
    rc, out, err = run(["evolve", *args, "--out", str(tmp_path / "p.json")], capsys)
    assert rc == 2
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.json").exists()


@pytest.mark.integration   # a whole evolve (its ten generations without the reset)
def test_no_adaptation_reset_runs_claim_a11(tmp_path, capsys):
    out_file = tmp_path / "p.json"
    rc, out, err = run(["evolve", "--freq", "2.0", "--phase", "45", "--no-adaptation-reset", "--out", str(out_file),
                        "--json"], capsys)
    assert rc == 0, err
    d = json.loads(out)
    assert d["adaptation_reset"] is False
    assert load_params(out_file).t_reset_s >= 1000.0


def test_a_parameter_file_that_cannot_be_re_simulated_exits_2_in_one_line(tmp_path, capsys):
    p = tmp_path / "p.json"
    d = json.loads((Path(__file__).parent / "data" / "evolved" / "1p75hz_45deg_s2.json").read_text())
    d["topology_sha256"] = "0" * 64
    p.write_text(json.dumps(d))
    rc, _, err = run(["controller", "--params", str(p), "--seconds", "0.1"], capsys)
    assert rc == 2 and "topology_sha256" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("text, words", [
    ("", "empty"),
    ("gait_cycle_percent,hip_flexion_deg\n0,1\n", "knee_flexion_deg"),
    ("gait_cycle_percent,hip_flexion_deg,knee_flexion_deg\n0,1,2\n50,x,3\n100,1,2\n", "line 3"),
    ("gait_cycle_percent,hip_flexion_deg,knee_flexion_deg\n0,1,2\n", "at least 3"),
    ("gait_cycle_percent,hip_flexion_deg,knee_flexion_deg\n0,1,2\n60,1,2\n50,1,2\n", "ascending"),
    ("gait_cycle_percent,hip_flexion_deg,knee_flexion_deg\n0,1,2\n50,nan,2\n100,1,2\n", "not finite"),
])
def test_malformed_gait_csv_names_the_problem(tmp_path, text, words, capsys):
    f = tmp_path / "g.csv"
    f.write_text(text)
    with pytest.raises(GaitDataError, match=words):
        load_gait_csv(f)
    rc, _, err = run(["evolve", "--freq", "1", "--phase", "45", "--profile", str(f), "--out", str(tmp_path / "o.json")],
                     capsys)
    assert rc == 2 and words in err


def test_human_profile_resamples_to_67_periodic_points():
    hip, knee = human_profile().resample(67)
    assert hip.shape == knee.shape == (67,)
    assert hip[0] == pytest.approx(36.2345)           # 0 % of the cycle is kept exactly
    assert knee.max() == pytest.approx(67.6, abs=1.5)  # swing peak survives the resampling
    p = parse_gait_csv("gait_cycle_percent,hip_flexion_deg,knee_flexion_deg\n0,0,0\n50,10,20\n100,0,0\n", "t")
    h, k = p.resample(4)
    assert h.tolist() == [0.0, 5.0, 10.0, 5.0] and k.tolist() == [0.0, 10.0, 20.0, 10.0]


@pytest.mark.integration   # the whole pipeline and its figure sweeps, end to end
def test_plot_writes_the_four_figures(tmp_path, capsys):
    rc, out, err = run(["evolve", "--freq", "1.5", "--phase", "45", "--profile", "human", "--out",
                        str(tmp_path / "p.json"), "--plot", str(tmp_path / "figs"), "--json"], capsys)
    assert rc == 0, err
    plots = json.loads(out)["plots"]
    for key in ("fig3", "fig5", "fig6", "fig7b"):
        with open(plots[key], "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    sweeps = json.loads((tmp_path / "figs" / "sweeps.json").read_text())
    assert len(sweeps["frequency_sweep"]) == 13 and len(sweeps["phase_sweep_1hz"]) == 6


@pytest.mark.integration
def test_console_script_runs_as_a_separate_process(tmp_path):
    r = subprocess.run([sys.executable, "-m", "redbot_hil", "evolve", "--freq", "9", "--phase", "45"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "0.5..3.5 Hz" in r.stderr and "Traceback" not in r.stderr


def test_a_network_that_cannot_oscillate_is_reported_with_exit_1(tmp_path, capsys):
    from controller.spiking.network import load_topology

    d = load_topology("redbot").to_dict()
    # a tonic "jammer" neuron (not evolved) inhibits both hip neurons so hard that neither can ever fire
    d["groups"]["jam"] = {"a": 500.0, "b": 1.0, "ginc": 0.0, "d": -1.0, "tau": 1.0, "v_thresh": 1.0}
    d["neurons"]["jammer"] = {"group": "jam", "v0": 0.0}
    d["weights"]["w_jam"] = -1e6
    d["edges"] += [["jammer", "cpg1", "w_jam"], ["jammer", "cpg2", "w_jam"]]
    topo = tmp_path / "jammed.json"
    topo.write_text(json.dumps(d))
    rc, out, err = run(["evolve", "--freq", "2", "--phase", "45", "--topology", str(topo), "--out",
                        str(tmp_path / "p.json")], capsys)
    assert rc == 1 and "no network of the population oscillates" in err
    assert not (tmp_path / "p.json").exists()
