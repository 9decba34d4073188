"""walk.closedloop's real-time model: the plant steps on its own clock, the controller ticks on its own, frames
go through the bus faults on simulated time. Without faults it is the lock-step walk; with them it is seeded,
the lone frames of a lossy bus keep the watchdog fed, and a late frame takes effect at the servo's next PWM frame."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bus.faults import merge_faults
from common.config import load_config
from controller.spiking.params import load_params
from controller.spiking.source import from_params
from walk.closedloop import ClosedLoop
from walk.fitness import evaluate
from walk.genome import WalkGenome

GAIT = Path(__file__).resolve().parents[1] / "controller" / "data" / "gait_2hz_free.json"
FREE = load_params(GAIT)


def loop(faults=(), timing=None, seed=0) -> ClosedLoop:
    cfg = load_config(None, {**merge_faults(list(faults)), "plant.root": "planar", "faults.seed": seed})
    return ClosedLoop(cfg, cpg=from_params(FREE, cfg), timing=timing)


def test_without_faults_the_real_time_model_walks_the_lock_step_trajectory():
    a, b = loop(timing="lockstep"), loop(timing="realtime")
    wa, wb = a.run(4.0), b.run(4.0)
    assert wa.distance_m > 0.5                      # it walked, so the comparison means something
    assert np.array_equal(wa.x_m, wb.x_m) and np.array_equal(wa.pitch_rad, wb.pitch_rad)
    assert b.plant_side.counters.steps == 4000      # every physics step ran, commands or not
    assert b.plant_side.watchdog.events == 0


def test_a_lossy_bus_is_seeded_and_its_lone_frames_keep_the_watchdog_fed():
    runs = [loop(["loss=0.1"], seed=s) for s in (0, 0, 1)]
    walks = [r.run(3.0) for r in runs]
    assert np.array_equal(walks[0].x_m, walks[1].x_m)              # the same seed: the same walk
    assert not np.array_equal(walks[0].x_m, walks[2].x_m)          # another seed: other frames lost
    for r in runs:
        cmd = r.injectors["cmd"].counters
        assert cmd.frames == 2 * 150 and 0.05 < cmd.lost / cmd.frames < 0.15
        ps = r.plant_side
        assert ps.assembler.counters["incomplete"] > 0              # commands did go missing ...
        assert ps.watchdog.events == 0                              # ... and no 60 ms gap of frames tripped it


def test_a_delay_adds_to_the_loop_latency_and_a_command_takes_effect_at_the_next_pwm_frame():
    on_time, late, later = loop(timing="realtime"), loop(["delay_ms=5"]), loop(["cmd:delay_ms=20"])
    w0, w5, w20 = on_time.run(2.0), late.run(2.0), later.run(2.0)
    lat0, lat5 = (np.median(r.core.loop_latency_ns) / 1e6 for r in (on_time, late))
    assert lat5 == pytest.approx(lat0 + 10.0)                      # 5 ms each way
    # the 50 Hz pulse generator latches at frame starts: 5 ms later still makes the same frame, 20 ms does not
    assert np.array_equal(w0.x_m, w5.x_m)
    assert not np.array_equal(w0.x_m, w20.x_m)


def test_faults_in_lock_step_or_an_unknown_timing_are_refused():
    with pytest.raises(ValueError, match="realtime"):
        loop(["loss=0.1"], timing="lockstep")
    with pytest.raises(ValueError, match="lockstep or realtime"):
        loop(timing="wallclock")


def test_a_candidate_under_faults_is_scored_on_the_mean_of_its_trials():
    g = WalkGenome(FREE)
    cfg = load_config(None, {**merge_faults(["loss=0.1"]), "plant.root": "planar"})
    r = evaluate(g, g.start, cfg, 2.0, trials=3)
    assert r["trials"] == 3 and len(r["trial_distances_m"]) == 3
    singles = [evaluate(g, g.start, cfg.model_copy(update={"faults": cfg.faults.model_copy(update={"seed": s})}),
                        2.0) for s in range(3)]
    assert [s["distance_m"] for s in singles] == r["trial_distances_m"]     # trial j is fault seed + j
    assert r["score"] == pytest.approx(np.mean([s["score"] for s in singles]))
    assert r["distance_m"] == min(s["distance_m"] for s in singles if s["fell"] == r["fell"])
    clean = evaluate(g, g.start, load_config(None, {"plant.root": "planar"}), 2.0, trials=3)
    assert "trials" not in clean                     # without faults every walk is the same: walked once


def test_walk_trials_judges_a_gait_on_fault_seeds_the_same_as_the_search_does(capsys):
    from walk.trials import main

    args = [str(GAIT), "--seconds", "3", "--fault", "loss=0.1", "--seeds", "0", "3", "--json"]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out) == first                    # seeded: the same every time
    assert [r["seed"] for r in first["runs"]] == [0, 1, 2]
    g = WalkGenome(FREE)
    cfg = load_config(None, {**merge_faults(["loss=0.1"]), "plant.root": "planar"})
    searched = evaluate(g, g.start, cfg, 3.0, trials=3)                     # the search's trials 0..2
    assert [r["distance_m"] for r in first["runs"]] == searched["trial_distances_m"]
    assert first["walked"] + first["fell"] == 3 and first["fell"] == searched["trials_fell"]


@pytest.mark.parametrize("args, needle", [
    (["--seeds", "0", "2"], "--fault"),
    (["--fault", "loss=0.1", "--seeds", "4", "2"], "--seeds"),
    (["--fault", "loss=1.5"], "loss"),
    (["--fault", "loss=0.1", "--seconds", "0"], "--seconds"),
])
def test_walk_trials_bad_input_is_one_line_exit_2(capsys, args, needle):
    from walk.trials import main

    assert main([str(GAIT), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_the_gait_evolved_under_loss_walks_60_s_on_each_fault_seed_its_search_scored():
    """controller/data/gait_2hz_lossy.json (docs/walk.md): its last search walked every candidate on fault seeds
    0-4 for 60 s at 10 % loss; the file stays up on each and walks at least 10 m, where the lock-step gait falls."""
    from walk.trials import summary, walk_seeds

    cfg = load_config(None, {**merge_faults(["loss=0.1"]), "plant.root": "planar"})
    lossy = load_params(GAIT.with_name("gait_2hz_lossy.json"))
    assert lossy.stages[-1]["faults"] == ["loss=0.1"] and lossy.stages[-1]["seconds"] == 60.0
    walks = walk_seeds(lossy, cfg, 60.0, range(5))
    assert all(not w["fell"] and w["distance_m"] >= 10.0 for w in walks), walks
    assert summary(walk_seeds(FREE, cfg, 60.0, range(5)))["walked"] == 0
