"""walk.closedloop's real-time model: the plant steps on its own clock, the controller ticks on its own, frames
go through the bus faults on simulated time. Without faults it is the lock-step walk; with them it is seeded,
the lone frames of a lossy bus keep the watchdog fed, and a late frame takes effect at the servo's next PWM frame."""
from __future__ import annotations

import copy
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


def loop(faults=(), timing=None, seed=0, params=FREE) -> ClosedLoop:
    cfg = load_config(None, {**merge_faults(list(faults)), "plant.root": "planar", "faults.seed": seed})
    return ClosedLoop(cfg, cpg=from_params(params, cfg), timing=timing)


def test_without_faults_the_real_time_model_walks_the_lock_step_trajectory():
    a, b = loop(timing="lockstep"), loop(timing="realtime")
    wa, wb = a.run(4.0), b.run(4.0)
    assert wa.distance_m > 0.5                      # it walked, so the comparison means something
    assert np.array_equal(wa.x_m, wb.x_m) and np.array_equal(wa.pitch_rad, wb.pitch_rad)
    assert b.plant_side.counters.steps == 4000      # every physics step ran, commands or not
    assert b.plant_side.watchdog.events == 0


def _step_by_step(lp: ClosedLoop, seconds: float) -> list:
    """The oracle: the real-time model as its definition reads, physics step by physics step, every tick one
    core.tick() run just before the first physics step at or after its time (with the feedback that arrived
    by then), each frame through its path's injector. ClosedLoop runs ticks in spans between arrivals."""
    import heapq

    from bus.raw import RawFrame

    core, ps = lp.core, lp.plant_side
    pdt, tick = int(round(ps.physics_dt_s * 1e9)), lp.config.controller.tick_period_ns
    to_plant, to_ctrl, order, states = [], [], [0], []
    next_tick = -(core.ticks_per_command - 1) * tick

    def carry(heap, inj, frames, t):
        for raw in frames:
            d = inj.decide(raw) if inj.applies(raw) else 0
            if d is not None:
                order[0] += 1
                heapq.heappush(heap, (t + d, order[0], RawFrame(raw.can_id, raw.data, t + d)))

    for step in range(int(round(seconds / ps.physics_dt_s))):
        t = step * pdt
        while next_tick <= t:
            while to_ctrl and to_ctrl[0][0] <= next_tick:
                core.on_raw(heapq.heappop(to_ctrl)[2])
            lp._now_ns = next_tick
            core.tick()
            carry(to_plant, lp.injectors["cmd"], lp._to_plant.take(), next_tick)
            next_tick += tick
        due = []
        while to_plant and to_plant[0][0] < t + pdt:
            due.append(heapq.heappop(to_plant)[2])
        ps.step_realtime(due)
        carry(to_ctrl, lp.injectors["fb"], lp._to_ctrl.take(), t + pdt)
        if (step + 1) % ps.steps_per_command == 0:
            states.append((ps.state.x_m, ps.state.torso_pitch_rad, ps.state.torso_height_m))
    return states


@pytest.mark.parametrize("faults,seed", [(["loss=0.1"], 0), (["cmd:delay_ms=19.5", "cmd:jitter_ms=1"], 1),
                                         (["delay_ms=5", "jitter_ms=2"], 2), (["burst=50ms@1s"], 0)])
def test_the_ticks_in_spans_are_the_model_step_by_step(faults, seed):
    # reflexes and a touchdown pathway that matter, so a tick that took its feedback late would walk otherwise
    params = copy.deepcopy(FREE)
    params.feedback = {**params.feedback, "reflexes": {**params.feedback["reflexes"], "pitch_kp": 0.6,
                                                       "pitch_kd": 0.03},
                       "inputs": [dict(i, current=200.0, hold_s=0.005) for i in params.feedback["inputs"]]}
    fast, ref = loop(faults, seed=seed, params=params), loop(faults, seed=seed, params=params)
    w = fast.run(3.0)
    states = _step_by_step(ref, 3.0)
    assert np.array_equal(w.x_m, [s[0] for s in states]) and np.array_equal(w.pitch_rad, [s[1] for s in states])
    # the same commands out and the same frames lost or delayed on both paths (the oracle also ran the ticks
    # between the last command and the last physics step, which send nothing)
    assert fast.core.counters.commands == ref.core.counters.commands == 150
    for path in ("cmd", "fb"):
        assert fast.injectors[path].counters == ref.injectors[path].counters, path
    assert fast.injectors["cmd"].counters != type(fast.injectors["cmd"].counters)()   # the faults did act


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


def test_the_gait_evolved_under_loss_walks_60_s_on_fault_seeds_no_search_scored():
    """controller/data/gait_2hz_lossy.json (docs/walk.md): its searches scored candidates on fault seeds 0-7; on
    seeds 10-19 at 10 % loss it walks 60 s in 9 of 10 (at least 10 m each), the lock-step gait in none."""
    from walk.trials import summary, walk_seeds

    cfg = load_config(None, {**merge_faults(["loss=0.1"]), "plant.root": "planar"})
    lossy = load_params(GAIT.with_name("gait_2hz_lossy.json"))
    assert lossy.stages[-1]["faults"] == ["loss=0.1"] and lossy.stages[-1]["trials"] == 8
    walks = walk_seeds(lossy, cfg, 60.0, range(10, 20))
    assert sum(not w["fell"] and w["distance_m"] >= 10.0 for w in walks) >= 8, walks
    assert summary(walk_seeds(FREE, cfg, 60.0, range(10, 20)))["walked"] == 0


def test_with_each_command_sent_twice_the_lossy_gait_walks_60_s_on_every_unseen_seed():
    """controller.command_repeat 2 at 10 % loss: a command is lost only when both copies of a group are (about
    2 % of commands, not 19 %), and gait_2hz_lossy.json walks 60 s on fault seeds 10-19, where it fell on
    one or two with single commands (the test above). The same walk's plant counts the copies as repeats."""
    from walk.trials import walk_seeds

    cfg = load_config(None, {**merge_faults(["loss=0.1"]), "plant.root": "planar"})
    twice = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"command_repeat": 2})})
    lossy = load_params(GAIT.with_name("gait_2hz_lossy.json"))
    walks = walk_seeds(lossy, twice, 60.0, range(10, 20))
    assert all(not w["fell"] and w["distance_m"] >= 10.0 for w in walks), walks
    once, two = (ClosedLoop(c.model_copy(update={"faults": c.faults.model_copy(update={"seed": 3})}),
                            cpg=from_params(lossy, c)) for c in (cfg, twice))
    once.run(10.0)
    two.run(10.0)
    n = two.core.counters.commands
    assert two.injectors["cmd"].counters.frames == 2 * once.injectors["cmd"].counters.frames == 2 * 2 * n
    inc1, inc2 = (r.plant_side.assembler.counters["incomplete"] for r in (once, two))
    assert inc1 > 0.12 * n and inc2 < 0.05 * n, (inc1, inc2, n)
    assert two.plant_side.assembler.counters["repeat"] > 0.6 * 2 * n     # a copy after its command was whole


LOSSY_TWICE = (["loss=0.1"], 2)
SLIPS = (["cmd:delay_ms=19.5", "cmd:jitter_ms=1"], 1)      # commands across a servo frame start: some slip one


@pytest.mark.parametrize("name, bus", [("gait_1p5hz_lossy", LOSSY_TWICE), ("gait_1hz_free", LOSSY_TWICE),
                                       ("gait_1p5hz_lossy", SLIPS), ("gait_2hz_lossy", SLIPS)],
                         ids=["1p5hz-lossy-twice", "1hz-lossy-twice", "1p5hz-slips", "2hz-slips"])
def test_the_gaits_that_take_a_held_command_walk_a_lossy_bus_and_slipped_frames(name, bus):
    """With two copies of every command at 10 % loss, or with commands arriving 19.5 ms late with 1 ms of
    jitter (some slip a servo frame), these gaits walk 60 s on fault seeds 10-19 (docs/feedback.md has them
    on 100 unseen seeds); the 2 Hz lock-step gait falls on the slips."""
    from walk.trials import walk_seeds

    faults, copies = bus
    cfg = load_config(None, {**merge_faults(faults), "plant.root": "planar", "controller.command_repeat": copies})
    walks = walk_seeds(load_params(GAIT.with_name(f"{name}.json")), cfg, 60.0, range(10, 20))
    assert all(not w["fell"] and w["distance_m"] >= 10.0 for w in walks), walks
    if bus is SLIPS:
        assert all(w["fell"] for w in walk_seeds(FREE, cfg, 60.0, range(10, 13)))
