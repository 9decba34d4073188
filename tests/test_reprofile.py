"""controller.spiking.reprofile: the staged GA's profile stages run again on an evolved network keep its
oscillator (genes, frequency, phase) and fit its pools to the new profile at both steps; the walk stage starts
from such a network with --profile."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from controller.spiking.gaitdata import load_profile
from controller.spiking.params import bundled_params_path, load_params
from controller.spiking.reprofile import reprofiled
from controller.spiking.stages import STAGE_LIMITS

ROOT = Path(__file__).resolve().parents[1]
PLAN_1P5HZ = ROOT / "controller" / "data" / "planned_gait_1p5hz.csv"
POOLS = ("hip_m", "knee_m", "w.w_hip_m", "w.w_knee_m", "gain.", "offset.")   # what the profile stages evolve


@pytest.fixture(scope="module")
def pair():
    base = load_params(bundled_params_path())
    return base, reprofiled(base, load_profile(str(PLAN_1P5HZ)), seed=0)


def test_the_oscillator_stays_and_the_pools_move(pair):
    base, new = pair
    names = base.network.gene_names
    kept = [k for k, n in enumerate(names) if not n.startswith(POOLS)]     # the half-centre, the knee neurons
    moved = [k for k, n in enumerate(names) if n.startswith(POOLS)]
    assert {"osc.a", "knee.a", "w.w_osc", "w.w_knee"} <= {names[k] for k in kept} and moved
    assert all(new.genes[k] == base.genes[k] for k in kept)
    assert any(new.genes[k] != base.genes[k] for k in moved)
    b, n = base.achieved, new.achieved
    for key in ("frequency_hz_at_reference_dt", "phase_deg_at_reference_dt"):   # the rhythm is the oscillator's
        assert n[key] == pytest.approx(b[key], rel=2e-3), key


def test_the_pools_fit_the_new_profile_at_both_steps(pair):
    base, new = pair
    limit = STAGE_LIMITS["profile_hip"][1]
    a = new.achieved
    for key in ("mse_hip_deg2", "mse_knee_deg2", "mse_hip_deg2_at_reference_dt", "mse_knee_deg2_at_reference_dt"):
        assert a[key] < limit, (key, a[key])
    assert a["accepted"] is True
    t = new.target
    assert t["profile"] == str(PLAN_1P5HZ) and len(t["profile_hip_deg"]) == len(t["profile_knee_deg"]) == 67
    assert t["frequency_hz"] == base.target["frequency_hz"] and t["phase_deg"] == base.target["phase_deg"]
    # the file says how it was made: its base, the profile and the seed
    last = new.stages[-1]
    sha = hashlib.sha256(json.dumps(base.to_dict(), sort_keys=True).encode()).hexdigest()
    assert last["name"] == "reprofile" and last["base_sha256"] == sha and last["seed"] == 0
    assert [s["name"] for s in new.stages[-3:-1]] == ["profile_knee", "profile_hip"]


def test_the_same_seed_gives_the_same_network(pair):
    base, new = pair
    again = reprofiled(base, load_profile(str(PLAN_1P5HZ)), seed=0)
    assert again.to_dict() == new.to_dict()


@pytest.mark.parametrize("args, needle", [(["--profile", "nothere.csv"], "nothere.csv"),
                                          (["--profile", str(PLAN_1P5HZ), "--out", "/proc/x/y.json"], "/proc/x")])
def test_the_command_line_refuses_in_one_line(tmp_path, args, needle):
    out = ["--out", str(tmp_path / "x.json")] if "--out" not in args else []
    p = subprocess.run([sys.executable, "-m", "controller.spiking.reprofile", str(bundled_params_path()), *args, *out],
                       capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 2 and needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.integration
def test_the_walk_stage_starts_from_the_bundled_network_fitted_to_the_profile(tmp_path, pair):
    """No --params: the bundled network, its pools fitted to --profile, then walked; the same network again on
    --resume (a checkpoint is refused for another base), so the search goes on."""
    from controller.spiking.params import params_sha256

    _, new = pair

    def evolve(*args):
        p = subprocess.run([sys.executable, "-m", "redbot_hil", "evolve", "--stage", "walk", "--profile",
                            str(PLAN_1P5HZ), "--population", "2", "--seconds", "1", "--workers", "1",
                            "--out", str(tmp_path / "w.json"), "--checkpoint", str(tmp_path / "w.ckpt"), *args,
                            "--json"], capture_output=True, text=True, cwd=tmp_path, timeout=600)
        assert p.returncode == 0, p.stderr[-3000:]
        return json.loads(p.stdout.strip().splitlines()[-1])

    evolve("--generations", "1")
    made = json.loads((tmp_path / "w.json").read_text())
    assert [s["name"] for s in made["stages"][-2:]] == ["reprofile", "walk"]
    assert made["stages"][-1]["base_sha256"] == params_sha256(new)      # it walked the re-fitted network
    resumed = evolve("--generations", "2", "--resume", str(tmp_path / "w.ckpt"))
    assert [g["generation"] for g in resumed["generations"]] == [0, 1, 2]


def test_the_bundled_from_human_gait_is_the_bundled_network_re_fitted_then_walked(pair):
    """controller/data/gait_1p5hz_from_human.json was made from the bundled network by `evolve --stage walk
    --profile controller/data/planned_gait_1p5hz.csv` (docs/walk.md): its reprofile stage names the bundled file,
    and its walk stage the network reprofiled() makes of it (made again here)."""
    from controller.spiking.params import params_sha256

    base, _ = pair
    made = json.loads((ROOT / "controller" / "data" / "gait_1p5hz_from_human.json").read_text())
    reprofile, walk = made["stages"][-2:]
    assert reprofile["name"] == "reprofile" and reprofile["base_sha256"] == params_sha256(base)
    plan = dataclasses.replace(load_profile(str(ROOT / reprofile["profile"])), source=reprofile["profile"])
    again = reprofiled(base, plan, seed=reprofile["seed"])
    assert walk["name"] == "walk" and walk["base_sha256"] == params_sha256(again)
    assert walk["root"] == "planar" and walk["seconds"] == 60 and walk["fell"] is False


def test_a_live_set_change_re_evolves_the_from_human_gait_with_its_profile_and_reflexes():
    from controller.runtime.worker import evolve_stepper

    params = load_params(ROOT / "controller" / "data" / "gait_1p5hz_from_human.json")
    d = evolve_stepper(params, 1.0, 45.0, seed=0).params_dict
    assert d["feedback"] == params.feedback
    assert [s["name"] for s in d["stages"]][-2:] == ["profile_knee", "profile_hip"]
    assert abs(1.0 - d["achieved"]["frequency_hz"]) < 0.02
