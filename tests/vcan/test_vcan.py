"""Real SocketCAN (vcan0) between separate processes: natively or inside the user-mode kernel.

The project's codec (bus.codec) and CAN transport (bus.transports.can) on both ends; Debian's
can-utils and cantools as the independent other side. Correctness only: guest timing is not host
timing (tests/vcan/uml.py), so nothing here is timed.
"""
from __future__ import annotations

import pytest

from bus.codec import message_name

from .roles import expected_signals, servo_limits
from .scenarios import BRIDGE_TICKS, CANDUMP_TICKS, EXCHANGE_TICKS, GOOD

pytestmark = [pytest.mark.integration,   # real processes or FMU builds: `pytest -m "not integration"` skips them
              pytest.mark.timeout(3600)]   # the first test starts the guest, which walks three gaits 60 s each


def without_stamp(signals: dict) -> dict:
    return {k: v for k, v in signals.items() if k != "stamp_us"}


def test_run_leaves_no_process_behind(vcan_run):
    assert not vcan_run.timed_out, "guest hit its hard timeout"
    assert vcan_run.leftover_pids == [], f"processes still alive after teardown: {vcan_run.leftover_pids}"


def test_thousand_command_frames_between_two_processes_arrive_all_in_order_exact(scenario_result):
    r = scenario_result("exchange")
    assert (r["tx_rc"], r["rx_rc"]) == (0, 0)
    sent = [{"can_id": f["can_id"], "signals": f["signals"]} for f in r["sent"]]
    # the sender sent what the test stream prescribes (recomputed here, not taken from it) ...
    assert [{"can_id": f["can_id"], **without_stamp(f["signals"])} for f in sent] == \
        expected_signals(EXCHANGE_TICKS, servo_limits())
    assert len(sent) == 2 * EXCHANGE_TICKS == 1000
    # ... and the receiver decoded exactly that, in order, time stamps included
    assert len(r["received"]) == len(sent)
    assert r["received"] == sent
    assert r["decoder"]["ok"] == 1000 and r["rejected"] == 0


def test_candump_captures_our_frames_and_cantools_decodes_the_same_values(scenario_result):
    r = scenario_result("candump_cantools")
    assert (r["tx_rc"], r["candump_rc"], r["cantools_rc"]) == (0, 0, 0), r["cantools_stderr"]
    sent = r["sent"]
    assert len(sent) == 2 * CANDUMP_TICKS
    assert r["candump"] == [[f["can_id"], f["data"]] for f in sent]
    assert r["cantools"] == [{"name": message_name(f["can_id"]), "signals": f["signals"]} for f in sent]
    assert r["codec"] == [{"can_id": f["can_id"], "signals": f["signals"]} for f in sent]


def test_cansend_frames_are_decoded_or_counted_and_dropped_by_our_receiver(scenario_result):
    r = scenario_result("cansend_inject")
    assert r["cansend_rcs"] == [0] * len(r["injected"])
    assert r["rx_rc"] == 0
    # the two well-formed frames (bytes from cantools and the DBC) decode to the values given
    assert [(message_name(f["can_id"]), f["signals"]) for f in r["received"]] == GOOD
    # short frame, pulse beyond the servo limit, unknown function: each counted, none crashed it
    counts = r["decoder"]
    assert (counts["ok"], counts["length"], counts["pulse_limit"], counts["unknown_id"]) == (2, 1, 1, 1)
    assert r["rejected"] == 3


def test_bridge_copies_frames_both_ways_between_vcan0_and_zenoh_unchanged_without_echo(scenario_result):
    r = scenario_result("bridge_zenoh")
    assert r["rcs"] == dict.fromkeys(("can_tx", "zenoh_rx", "can_rx", "zenoh_tx", "can_back"), 0)
    assert r["bridge_alive"], "bridge exited early:\n" + r["bridge_output"]
    raw = lambda frames: [[f["can_id"], f["data"]] for f in frames]  # noqa: E731
    decoded = lambda frames: [{"can_id": f["can_id"], "signals": f["signals"]} for f in frames]  # noqa: E731
    # CAN -> Zenoh: every frame, byte for byte, in order, once
    sent = r["can_tx"]["sent"]
    assert len(sent) == 2 * BRIDGE_TICKS
    assert raw(r["zenoh_rx"]["received"]) == raw(sent)
    assert r["zenoh_rx"]["rx_counters"]["wire_errors"] == 0
    # ... and the CAN bus meanwhile carried only the sender's frames: nothing copied back
    assert r["can_rx"]["received"] == decoded(sent)
    # Zenoh -> CAN: the publisher's frames reach a CAN receiver decoded, in order, once
    back = r["zenoh_tx"]["sent"]
    assert r["zenoh_tx"]["matched"] and len(back) == 2 * BRIDGE_TICKS
    assert r["can_back"]["received"] == decoded(back)
    assert r["bridge_rc"] is not None, "bridge did not stop on SIGINT:\n" + r["bridge_output"]


@pytest.mark.parametrize("gait", ["2hz", "1p5hz", "1hz"])
def test_the_free_planar_robot_walks_over_can_in_lock_step(scenario_result, gait):
    """`redbot-hil run --transport can --mode lockstep` with each bundled free gait: 60 s upright and >= 10 m,
    and the same walk as a lock step over Zenoh on the host (to the millimetre): the transport changes nothing."""
    import json
    import subprocess
    import sys

    from .scenarios import FREE_GAITS, REPO, WALK_S

    r = scenario_result("walk_can")[gait]
    assert r["rc"] == 0, r["stderr"]
    rep = r["report"]
    assert rep["run"]["transport"] == "can" and rep["root"] == "planar", rep["run"]
    assert rep["fell"] is False and rep["distance_m"] >= 10.0, (gait, rep["distance_m"], rep["fell_at_s"])
    host = subprocess.run([sys.executable, "-m", "redbot_hil", "run", "--params", str(FREE_GAITS[gait]), "--root",
                           "planar", "--mode", "lockstep", "--seconds", str(WALK_S), "--json"], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert host.returncode == 0, host.stderr[-2000:]
    assert json.loads(host.stdout.strip().splitlines()[-1])["distance_m"] == rep["distance_m"]
