"""Process faults in the closed loop (real processes over real Zenoh): kill -9 the plant and restart it,
kill -9 the controller. The figures asserted are the acceptance criteria: the loop's resume on common.clock
(CLOCK_MONOTONIC, shared by this test and every role on the host), the safe state in plant time (the
plant's trajectory dump, cross-checked with the STATUS_PLANT frame the supervisor got; the wall-clock
figure is printed, it also holds the plant's lag behind the wall clock). Other waits are generous sleeps."""
from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from redbot_hil.run import Loop, RunOptions, prepare

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"


@pytest.fixture
def loop(tmp_path):
    # the plant dumps its trajectory at exit: per answered command the plant time it was applied at,
    # and the plant time of each watchdog trip
    lp = Loop(prepare(RunOptions(seconds=60, extra={"plant": ["--trajectory", str(tmp_path / "plant.npz")]})))
    lp.trajectory = tmp_path / "plant.npz"
    yield lp
    lp.close()
    for pid in lp.pids():
        if not gone(pid):
            os.kill(pid, signal.SIGKILL)
    lp.plan.cleanup()


def test_plant_killed_and_restarted_the_loop_resumes_within_1_s(loop):
    loop.start_all()
    time.sleep(3.0)
    killed_pid = loop.procs["plant"].pid
    loop.kill("plant")                                  # kill -9
    assert gone(killed_pid)
    time.sleep(1.5)
    seen_ns = loop.start("plant")                       # when this process read the restart's READY
    time.sleep(3.0)
    loop.close()
    r = loop.report()

    # the controller kept ticking through the outage: one process, never restarted, no timing gap
    assert r["roles"]["controller"]["exit_codes"] == [0]
    assert r["streams"]["TICK_TIMING"]["restarts"] == 0
    ctrl = r["roles"]["controller"]["report"]
    assert ctrl["loop_lost"] >= 1 and ctrl["loop_resumed"] >= 1     # it saw the feedback stop and come back
    assert not [o for o in r["outages"] if o["stream"] == "TICK_TIMING" and o["gap_ms"] > 1000]
    assert r["plant_restarts"] == 1

    # the loop resumed: the first feedback after the new plant's READY came within 1 s of it. READY's
    # instant is the plant's own (its report, common.clock): on a loaded host this process may read the
    # line after the supervisor already has the first feedback
    ready_ns = r["roles"]["plant"]["report"]["ready_ns"]
    assert ready_ns <= seen_ns
    resumed = [o for o in r["outages"] if o["stream"] == "FEEDBACK_0" and o["to_ns"] > ready_ns]
    assert resumed, r["outages"]
    resume_s = (resumed[0]["to_ns"] - ready_ns) / 1e9
    print(f"loop resumed {resume_s * 1e3:.1f} ms after the restarted plant's READY "
          f"(this process read the line {(seen_ns - ready_ns) / 1e6:.1f} ms after it was printed)")
    assert 0 < resume_s <= 1.0
    assert r["streams"]["FEEDBACK_0"]["received"] > 0 and r["distance_m"] is not None
    assert all(gone(pid) for pid in loop.pids())


def test_controller_killed_the_plant_is_safe_within_3_command_periods(loop):
    loop.start_all()
    time.sleep(3.0)
    loop.kill("controller")                             # kill -9
    time.sleep(1.5)
    loop.close()
    r = loop.report()
    period_ms = 1000.0 / r["config"]["command_hz"]
    trips = r["watchdog_trips"]
    assert trips, "the supervisor never saw the plant report its safe state"
    last = trips[-1]
    # in plant time (the simulated robot's time): from the last valid frame the plant got to the trip, at most
    # three command periods plus the one physics step the watchdog is checked in. That frame is the last
    # applied command, or (the controller killed between a command's two frames) that next command's lone
    # first frame, one period later: a lone frame is a sign of life, so a lossy bus does not trip the watchdog
    traj = np.load(loop.trajectory)
    step_ms = loop.plan.config.plant.physics_dt_s * 1e3
    trip_s = float(traj["watchdog_trip_s"][-1])
    last_frame_s = float(traj["watchdog_last_frame_s"][-1])
    applied = traj["applied_s"][traj["applied_s"] <= trip_s]
    safe_after_ms = (trip_s - last_frame_s) * 1e3
    lone_after_ms = (last_frame_s - float(applied[-1])) * 1e3
    # the TRIPPED status the supervisor got is that trip (plant time in ms on the wire)
    assert last["sim_time_ms"] == pytest.approx(trip_s * 1e3, abs=1.0)
    print(f"plant safe {safe_after_ms:.1f} ms of plant time after the last frame it got, {lone_after_ms:.1f} ms "
          f"after the last command applied (3 periods = {3 * period_ms:.0f} ms); seen by the supervisor "
          f"{last['after_last_command_ms']:.1f} ms of wall time after the last command (includes the plant "
          f"running behind the wall clock on this host)")
    assert safe_after_ms <= 3 * period_ms + step_ms + 1e-6
    assert 0.0 <= lone_after_ms <= period_ms + step_ms + 1e-6
    assert r["watchdog_events"] >= 1
    assert r["roles"]["plant"]["exit_codes"] == [0]
    assert all(gone(pid) for pid in loop.pids())
