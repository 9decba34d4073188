"""Live re-configuration: request checks, the phase mark, a swap without a jump, and the worker process round trip."""
from __future__ import annotations

import math
import os
import pickle

import numpy as np
import pytest

from bus.frames import GaitSetFrame, GaitSetState
from controller.runtime.blend import BlendedSource, RisingCrossing, mark_joint
from controller.runtime.reconfigurator import Reconfigurator, check_request
from controller.runtime.worker import evolve_stepper
from controller.spiking.params import bundled_params_path, load_params, period_of
from controller.spiking.stepper import NetworkStepper

PARAMS = load_params(bundled_params_path())
TPC = 20  # ticks per command at 1 kHz / 50 Hz


@pytest.fixture(scope="module")
def evolved_2hz():
    return evolve_stepper(PARAMS, 2.0, 45.0, seed=0)


def test_a_live_re_evolution_keeps_the_files_model_and_feedback():
    import copy

    params = copy.deepcopy(PARAMS)
    params.t_ref_s = 0.0015
    params.feedback = {"reflexes": {"pitch_kp": 0.4}, "inputs": [], "startup": {"ramp_s": 1.0}}
    d = evolve_stepper(params, 2.0, 45.0, seed=0).params_dict
    assert d["t_ref_s"] == 0.0015                  # the network it evolves is the file's model
    assert d["feedback"] == params.feedback       # a walk file's reflexes survive a `set`


def test_a_live_re_evolution_fits_the_files_own_profile_when_its_csv_is_gone():
    """The profile a `set` re-fits is the cycle the file holds: a file moved away from the CSV it was made from
    (target.profile names a path that no longer loads) re-fits the same profile, gains and all."""
    import copy

    moved = copy.deepcopy(PARAMS)
    moved.target = {**PARAMS.target, "profile": "/nonexistent/profile.csv"}
    a = evolve_stepper(PARAMS, 2.0, 45.0, seed=0).params_dict
    b = evolve_stepper(moved, 2.0, 45.0, seed=0).params_dict
    assert [s["name"] for s in b["stages"]][-2:] == ["profile_knee", "profile_hip"]
    assert b["genes"] == a["genes"] and b["target"]["profile_shift_samples"] == a["target"]["profile_shift_samples"]


def test_requests_outside_the_network_range_are_named():
    assert check_request(2.0, 45.0) is None and check_request(0.5, 1.0) is None and check_request(3.5, 175.0) is None
    assert "0.5..3.5 Hz" in check_request(0.49, 45.0)
    assert "0.5..3.5 Hz" in check_request(3.51, 45.0)
    assert "1..175 deg" in check_request(2.0, 0.0)
    assert check_request(float("nan"), 45.0) is not None


def test_rising_crossing_marks_one_phase_per_cycle():
    period = 400
    mark = RisingCrossing(0, period)
    t = np.arange(4000)
    hits = [k for k in t if mark.update([math.sin(2 * math.pi * k / period) + 0.3])]
    assert len(hits) >= 8
    assert all(k % period <= 1 for k in hits)          # the upward zero crossing of the sine (+ rounding)
    assert mark_joint(["left_knee", "left_hip"]) == 1 and mark_joint(["a", "b"]) == 0


def test_evolved_network_runs_at_the_new_frequency(evolved_2hz):
    assert abs(evolved_2hz.frequency_hz - 2.0) <= 0.04
    assert evolved_2hz.params_dict["target"]["frequency_hz"] == 2.0
    st = pickle.loads(evolved_2hz.stepper_pickle)
    assert st.joint_names == NetworkStepper(PARAMS).joint_names


def commanded(source, n_ticks, offer_at=None, offer=None):
    out = []
    for k in range(n_ticks):
        if k == offer_at:
            source.offer(*offer)
        a = source.step()
        if (k + 1) % TPC == 0:
            out.append(np.degrees(a))
    return np.array(out)


def max_step(angles):
    return np.abs(np.diff(angles, axis=0)).max(axis=0)


def test_swap_has_no_step_larger_than_either_network_alone(evolved_2hz):
    """The commanded angles across the swap change per command by no more than the old or new network does."""
    def per_command_change(stepper, n_ticks=6000, skip=1000):
        """Largest change over any command period (20 ticks, every sampling phase) of one network alone."""
        a = np.degrees([stepper.step() for _ in range(n_ticks)])[skip:]
        return np.abs(a[TPC:] - a[:-TPC]).max(axis=0)

    normal = np.maximum(per_command_change(NetworkStepper(PARAMS)),
                        per_command_change(pickle.loads(evolved_2hz.stepper_pickle), skip=0))

    src = BlendedSource(NetworkStepper(PARAMS), period_of(PARAMS))
    swapped = []
    src.on_swapped = swapped.append
    seq = commanded(src, 6000, offer_at=2500,
                    offer=(pickle.loads(evolved_2hz.stepper_pickle), evolved_2hz.period_s, "req"))
    assert swapped == ["req"] and len(src.swaps) == 1
    sw = src.swaps[0]
    assert 2500 < sw["blend_start_tick"] <= 2500 + 1.1 * period_of(PARAMS) * 1000   # within one old cycle
    assert sw["done_tick"] - sw["blend_start_tick"] == 299                          # 0.3 s cross-fade
    first, last = sw["blend_start_tick"] // TPC - 2, sw["done_tick"] // TPC + 3
    across = max_step(seq[first:last])
    assert np.all(across <= normal), (across, normal)
    assert src.current is not None and not src.busy

    # control: the same swap without the cross-fade, at phases other than the mark, does jump (at some phases
    # the two networks happen to command nearly the same angles, so several are tried)
    jumps = []
    for tick in (2600, 2700, 2800):
        late = BlendedSource(NetworkStepper(PARAMS), period_of(PARAMS), blend_s=1e-3)
        late._mark.update = lambda a, late=late, tick=tick: late.ticks == tick
        naive = commanded(late, 4000, offer_at=2500,
                          offer=(pickle.loads(evolved_2hz.stepper_pickle), evolved_2hz.period_s, "y"))
        assert late.swaps[0]["blend_start_tick"] == tick + 1
        jumps.append(bool(np.any(max_step(naive[tick // TPC - 2: tick // TPC + 3]) > normal)))
    assert any(jumps)


def test_offer_of_a_network_with_other_joints_is_refused(evolved_2hz):
    src = BlendedSource(NetworkStepper(PARAMS), period_of(PARAMS))
    st = pickle.loads(evolved_2hz.stepper_pickle)
    st.joint_names = ["a", "b", "c", "d"]
    with pytest.raises(ValueError, match="joints"):
        src.offer(st, 0.5)


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="needs os.SCHED_IDLE / SCHED_BATCH (Linux) for the worker's policy")
def test_reconfigurator_worker_rejects_evolves_and_swaps():
    """A real spawn worker: a bad request is answered REJECTED and counted; a good one ACCEPTED, then SWAPPED.
    The worker runs SCHED_IDLE, is raised to SCHED_BATCH once an evolution has run ESCALATE_S, and is idle
    again for the next one (the controller's clock is shifted to get past ESCALATE_S without waiting)."""
    from common.clock import now_ns
    from controller.runtime.reconfigurator import ESCALATE_S

    shift_ns = [0]
    answers = []
    src = BlendedSource(NetworkStepper(PARAMS), period_of(PARAMS))
    rc = Reconfigurator(PARAMS, src, 1, answers.append, start=False, clock_ns=lambda: now_ns() + shift_ns[0])
    try:
        assert rc.start(wait_ready_s=120.0)
        pid = rc.worker_pid
        # below every normal task, and an unpickled stepper was stepped before any tick
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE and os.getpriority(os.PRIO_PROCESS, pid) == 19
        assert rc.worker_sched == {"policy": "idle", "nice": 19} and rc.warmed
        rc.on_gait_set(GaitSetFrame(1, 4.0, 45.0, 1, 0))
        rc.on_gait_set(GaitSetFrame(1, 1.0, 200.0, 2, 0))
        rc.on_gait_set(GaitSetFrame(1, 2.5, 45.0, 3, 0))
        assert [(a.request_id, a.state) for a in answers] == [
            (1, GaitSetState.REJECTED), (2, GaitSetState.REJECTED), (3, GaitSetState.ACCEPTED)]
        assert rc.counters.rejected == 2 and rc.counters.accepted == 1
        rc.poll()                                   # just dispatched (the evolution takes > 0.4 s): still idle
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE and rc.counters.escalated == 0
        shift_ns[0] = int(2 * ESCALATE_S * 1e9)
        rc.poll()                                   # "ran" 2 * ESCALATE_S: raised, every thread
        assert rc.counters.escalated == 1 and rc.worker_sched == {"policy": "batch", "nice": 19}
        tasks = os.listdir(f"/proc/{pid}/task")
        assert all(os.sched_getscheduler(int(t)) == os.SCHED_BATCH for t in tasks)
        for _ in range(200_000):   # tick until the swap is done (the worker takes a few seconds)
            src.step()
            rc.poll()
            if rc.counters.swapped or rc.counters.failed:
                break
            if src.ticks % 1000 == 0:
                import time
                time.sleep(0.05)   # let the worker run on a busy machine
        assert rc.counters.swapped == 1, rc.counters.events
        assert rc.counters.escalated == 1
        assert answers[-1].state == GaitSetState.SWAPPED and answers[-1].request_id == 3
        assert answers[-1].freq_hz == pytest.approx(2.5)
        assert abs(1.0 / period_of(rc.params) - 2.5) < 0.05
        rep = rc.report()
        assert rep["last_swapped_id"] == 3 and rep["swaps"][0]["tag"] == 3
        assert rep["escalated"] == 1 and rep["warmed"]
        rc.on_gait_set(GaitSetFrame(1, 2.0, 45.0, 4, 0))   # the next evolution starts idle again
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE and rc.worker_sched["policy"] == "idle"
    finally:
        pid = rc.worker_pid
        rc.close()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_a_result_is_offered_on_the_poll_after_it_arrives_and_the_next_request_starts_from_it(evolved_2hz):
    """Queue read and unpickling fall on two ticks; a waiting request is evolved from the new network.
    (Thread queues stand in for the worker's: what is tested is the controller side.)"""
    import queue

    answers = []
    src = BlendedSource(NetworkStepper(PARAMS), period_of(PARAMS))
    rc = Reconfigurator(PARAMS, src, 1, answers.append, start=False)
    rc._req_q, rc._res_q = queue.Queue(), queue.Queue()
    rc.on_gait_set(GaitSetFrame(1, 2.0, 45.0, 1, 0))
    rc.on_gait_set(GaitSetFrame(1, 2.5, 45.0, 2, 0))           # waits for the first
    assert rc._req_q.get_nowait()[0] == 1 and rc._req_q.empty()
    rc.poll()
    assert not src.busy                                          # nothing arrived yet
    rc._res_q.put(("ok", 1, evolved_2hz))
    rc.poll()                                                    # taken off the queue ...
    assert not src.busy
    tag, params_dict, freq_hz, _, _ = rc._req_q.get_nowait()     # ... and the waiting request sent, from the new network
    assert (tag, freq_hz) == (2, 2.5) and params_dict == evolved_2hz.params_dict
    rc.poll()                                                    # ... offered on the next poll
    assert src.busy and src._offer[2] == 1
    assert abs(1.0 / period_of(rc.params) - evolved_2hz.frequency_hz) < 1e-9
