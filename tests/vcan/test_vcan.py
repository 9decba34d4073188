"""Real SocketCAN (vcan0) between separate processes: natively or inside the user-mode kernel.

Correctness only: guest timing is not host timing (tests/vcan/uml.py), so nothing here is timed.
"""
from __future__ import annotations

from .roles import command_payload


def test_run_leaves_no_process_behind(vcan_run):
    assert not vcan_run.timed_out, "guest hit its hard timeout"
    assert vcan_run.leftover_pids == [], f"processes still alive after teardown: {vcan_run.leftover_pids}"


def test_thousand_frames_between_two_processes_all_arrive_in_order_exact(scenario_result):
    r = scenario_result("exchange")
    expected = [[can_id, data.hex()] for can_id, data in map(command_payload, range(r["count"]))]
    assert r["sent"] == expected
    assert len(r["received"]) == r["count"]
    assert r["received"] == expected
