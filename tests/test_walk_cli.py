"""`redbot-hil evolve --stage walk` end to end: real Ray workers, the report's keys, resume through the CLI,
the confirmation through `redbot-hil run`, and the bad input that must be one line and exit 2."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.integration

EVOLVE = [sys.executable, "-m", "redbot_hil", "evolve", "--stage", "walk"]
SMALL = ["--population", "4", "--seconds", "2", "--workers", "2"]


def evolve(tmp_path, *args, timeout=600):
    p = subprocess.run([*EVOLVE, *SMALL, *args, "--json"], capture_output=True, text=True, cwd=tmp_path,
                       timeout=timeout)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_report_keys_and_a_resumed_run_equal_to_an_uninterrupted_one(tmp_path):
    whole = evolve(tmp_path, "--generations", "2", "--out", "whole.json")
    assert whole["engine"] == "ray" and whole["workers"] == 2
    assert whole["evaluations"] >= 4 * 2 and whole["evaluations_per_s"] > 0
    assert set(whole["best"]) >= {"distance_m", "fell", "fitness"}
    assert [g["generation"] for g in whole["generations"]] == [0, 1, 2]
    assert all({"best", "median", "wall_s"} <= set(g) for g in whole["generations"])
    assert whole["confirmed"] is None and (tmp_path / "whole.json.ckpt").exists()
    # the same target stopped after generation 1, then resumed to generation 2
    part = evolve(tmp_path, "--generations", "1", "--out", "one.json", "--checkpoint", "one.ckpt")
    assert [g["best"] for g in part["generations"]] == [g["best"] for g in whole["generations"][:2]]
    resumed = evolve(tmp_path, "--generations", "2", "--out", "resumed.json", "--checkpoint", "one.ckpt",
                     "--resume", "one.ckpt")
    assert [g["best"] for g in resumed["generations"]] == [g["best"] for g in whole["generations"]]
    assert resumed["best"] == whole["best"]
    assert (tmp_path / "resumed.json").read_text() == (tmp_path / "whole.json").read_text()
    made = json.loads((tmp_path / "whole.json").read_text())["stages"][-1]   # the file says how it was made
    assert made["name"] == "walk" and made["generations"] == 3 and made["seed"] == 0
    assert made["distance_m"] == whole["best"]["distance_m"] and made["root"] == "planar"


def test_confirm_runs_the_best_through_the_hil_run(tmp_path):
    rep = evolve(tmp_path, "--generations", "1", "--root", "boom", "--seconds", "3", "--out", "w.json", "--confirm")
    c = rep["confirmed"]
    assert c["ok"], c
    assert c["command"].startswith("redbot-hil run --params")
    assert c["distance_m"] is not None and c["fell"] is False
    assert c["in_process_distance_m"] == rep["best"]["distance_m"]
    assert c["loop_latency_us"]["count"] > 0


@pytest.mark.parametrize("args, needles", [
    (["--ray-address", "127.0.0.1:1"], ["--ray-address", "cannot reach"]),
    (["--population", "1"], ["--population", "2.."]),
    (["--generations", "0"], ["--generations"]),
    (["--ray-address", "nohost"], ["--ray-address", "HOST:PORT"]),
    (["--trials", "2"], ["--trials", "--fault"]),
    (["--fresh-faults"], ["--fresh-faults", "--fault"]),
    (["--fault", "loss=2"], ["--fault", "loss"]),
    (["--fault", "cmd:loss=0.1", "--trials", "0"], ["--trials"]),
    (["--command-repeat", "2"], ["--command-repeat", "--fault"]),
    (["--fault", "loss=0.1", "--command-repeat", "5"], ["--command-repeat", "1..4"]),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, needles):
    p = subprocess.run([*EVOLVE, *args, "--out", "x.json"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert all(n in lines[0] for n in needles), lines[0]


def test_a_checkpoint_of_another_target_or_no_checkpoint_at_all_is_refused(tmp_path):
    evolve(tmp_path, "--generations", "1", "--out", "a.json")
    for args, needle in ((["--seed", "7", "--resume", "a.json.ckpt"], "another target (differs in seed)"),
                         (["--resume", "a.json"], "not a walk checkpoint")):
        p = subprocess.run([*EVOLVE, *SMALL, "--generations", "1", "--out", "b.json", *args], capture_output=True,
                           text=True, cwd=tmp_path, timeout=120)
        assert p.returncode == 2 and needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_a_search_under_faults_records_them_and_its_best_walks_so_again(tmp_path):
    from common.config import load_config
    from controller.spiking.params import bundled_params_path, load_params
    from walk.trials import walk_seeds

    rep = evolve(tmp_path, "--generations", "1", "--seconds", "3", "--fault", "loss=0.1", "--trials", "2",
                 "--out", "f.json")
    assert rep["faults"] == ["loss=0.1"] and rep["trials"] == 2
    made = json.loads((tmp_path / "f.json").read_text())["stages"][-1]
    assert made["faults"] == ["loss=0.1"] and made["trials"] == 2
    # its achieved block is measured on its own genes, not copied from the base network
    from controller.spiking.stages import refigured
    written = load_params(tmp_path / "f.json")
    assert written.achieved == refigured(written)
    base = load_params(bundled_params_path())
    if not np.array_equal(written.genes, base.genes):
        assert written.achieved["mse_hip_deg2"] != base.achieved["mse_hip_deg2"]
    # the written file, walked on the search's fault seeds (0, 1): its worst walk is the reported one
    cfg = load_config(None, {"faults.cmd.loss": 0.1, "faults.fb.loss": 0.1, "plant.root": "planar"})
    walks = walk_seeds(load_params(tmp_path / "f.json"), cfg, 3.0, range(2))
    worst = min(walks, key=lambda w: (not w["fell"], w["distance_m"]))
    assert rep["best"]["distance_m"] == pytest.approx(worst["distance_m"], abs=1e-4)
    assert rep["best"]["fell"] == worst["fell"]
    # the same checkpoint without the faults is another target
    p = subprocess.run([*EVOLVE, *SMALL, "--generations", "1", "--seconds", "3", "--out", "g.json",
                        "--resume", "f.json.ckpt"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == 2 and "faults" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_a_search_with_repeated_commands_scores_and_records_them(tmp_path):
    from common.config import load_config
    from controller.spiking.params import load_params
    from walk.trials import walk_seeds

    args = ("--generations", "1", "--seconds", "3", "--fault", "loss=0.1", "--trials", "2")
    rep = evolve(tmp_path, *args, "--command-repeat", "2", "--out", "r.json")
    assert rep["command_repeat"] == 2
    made = json.loads((tmp_path / "r.json").read_text())["stages"][-1]
    assert made["command_repeat"] == 2 and made["faults"] == ["loss=0.1"]
    # its best walk is the one the written file walks with two copies of every command (not with one)
    cfg = load_config(None, {"faults.cmd.loss": 0.1, "faults.fb.loss": 0.1, "plant.root": "planar",
                             "controller.command_repeat": 2})
    walks = walk_seeds(load_params(tmp_path / "r.json"), cfg, 3.0, range(2))
    worst = min(walks, key=lambda w: (not w["fell"], w["distance_m"]))
    assert rep["best"]["distance_m"] == pytest.approx(worst["distance_m"], abs=1e-4)
    p = subprocess.run([*EVOLVE, *SMALL, *args, "--out", "s.json", "--resume", "r.json.ckpt"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == 2 and "command_repeat" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
