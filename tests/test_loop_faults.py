"""Process faults in the closed loop (real processes over real Zenoh): kill -9 the plant and restart it,
kill -9 the controller. The figures asserted are the acceptance criteria, measured on bus.clock
(CLOCK_MONOTONIC, shared by this test and every role on the host); all other waits are generous sleeps."""
from __future__ import annotations

import os
import signal
import time

import pytest

from redbot_hil.run import Loop, RunOptions, prepare


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"


@pytest.fixture
def loop():
    lp = Loop(prepare(RunOptions(seconds=60)))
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
    ready_ns = loop.start("plant")                      # the restart's READY on bus.clock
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

    # the loop resumed: the first feedback after the new plant's READY came within 1 s of it
    resumed = [o for o in r["outages"] if o["stream"] == "FEEDBACK_0" and o["to_ns"] > ready_ns]
    assert resumed, r["outages"]
    resume_s = (resumed[0]["to_ns"] - ready_ns) / 1e9
    print(f"loop resumed {resume_s * 1e3:.1f} ms after the restarted plant's READY")
    assert 0 < resume_s <= 1.0
    assert r["streams"]["FEEDBACK_0"]["received"] > 0 and r["distance_m"] is not None
    assert all(gone(pid) for pid in loop.pids())


def test_controller_killed_the_plant_is_safe_within_3_command_periods(loop):
    loop.start_all()
    time.sleep(3.0)
    loop.kill("controller")
    time.sleep(1.5)
    loop.close()
    r = loop.report()
    period_ms = 1000.0 / r["config"]["command_hz"]
    trips = r["watchdog_trips"]
    assert trips, "the plant never reported its safe state"
    last = trips[-1]
    # timed from the last command the supervisor saw to the arrival of the plant's TRIPPED status:
    # three command periods plus one physics step (the watchdog is checked once per 1 ms step)
    # plus the status frame's way over the bus
    print(f"plant safe {last['after_last_command_ms']:.1f} ms after the last command "
          f"(3 periods = {3 * period_ms:.0f} ms)")
    assert last["after_last_command_ms"] <= 3 * period_ms + 1.0 + 2.0
    assert r["watchdog_events"] >= 1
    assert r["roles"]["plant"]["exit_codes"] == [0]
    assert all(gone(pid) for pid in loop.pids())
