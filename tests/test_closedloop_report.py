"""supervisor.closedloop.summarize: the run report's closed-loop keys from the roles' reports (pure, no processes)."""
from __future__ import annotations

from supervisor.closedloop import STREAMS, summarize


def _report(cmd_lost_seqs, fb_lost_seqs, streams, fb_missing_extra=0, command_repeat=None):
    rep = {
        "streams": streams,
        "command_latency_us": {"p50": 300.0, "p99": 900.0, "max": 1500.0},
        "feedback_latency_us": {"p50": 5300.0, "p99": 6000.0, "max": 7000.0},
        "roles": {
            "controller": {"report": {"faults": {"cmd": {"frames": 100, "lost": sum(map(len, cmd_lost_seqs.values())),
                                                         "burst_lost": 0, "lost_seqs": cmd_lost_seqs}},
                                      "feedback_age_us": {"p50": 700.0}, "fallbacks": {"count": 1}}},
            "plant": {"report": {"faults": {"fb": {"frames": 150, "lost": sum(map(len, fb_lost_seqs.values())),
                                                   "burst_lost": 0, "lost_seqs": fb_lost_seqs}},
                                 "world": {"root": "planar", "slope_deg": 2.0, "friction": 0.8,
                                           "pushes_planned": [[3.0, 0.5], [6.0, -0.4]],
                                           "pushes_applied": [[3.0, 0.5], [6.0, -0.4]]}}},
        },
    }
    if command_repeat is not None:
        rep["roles"]["controller"]["report"]["command_repeat"] = command_repeat
    return rep


def stream(first, last, missing, received=None):
    return {"first_seq": first, "last_seq": last, "missing": missing,
            "received": received if received is not None else last - first + 1 - missing}


def test_paths_cover_the_streams_the_supervisor_keeps():
    assert set(STREAMS["cmd"]) >= {"SERVO_CMD_0", "SERVO_CMD_1"}
    assert set(STREAMS["fb"]) >= {"FEEDBACK_0", "FEEDBACK_1", "BODY_STATE"}


def test_loss_is_exact_only_when_every_gap_is_explained():
    cmd = {"SERVO_CMD_0": [5, 9, 40], "SERVO_CMD_1": [9]}     # 40 lies beyond what the supervisor saw
    streams = {"SERVO_CMD_0": stream(0, 30, 2), "SERVO_CMD_1": stream(0, 30, 1),
               "FEEDBACK_0": stream(0, 30, 2), "FEEDBACK_1": stream(0, 30, 2), "BODY_STATE": stream(0, 30, 3)}
    fb = {"BODY_STATE": [12]}
    rep = _report(cmd, fb, streams)
    out = summarize(rep, {"cmd": {"loss": 0.1}, "fb": {"loss": 0.05}}, fell_at_s=None)["faults"]
    assert out["cmd"]["injected"]["lost"] == 4
    assert out["cmd"]["observed"]["lost"] == 3 and out["cmd"]["observed"]["lost_expected"] == 3
    assert out["cmd"]["observed"]["loss_exact"] is True
    # feedback: seqs 5 and 9 were never complete commands (2 per stream), BODY_STATE lost 12 as well
    assert out["fb"]["observed"]["lost_expected"] == 2 + 2 + 3
    assert out["fb"]["observed"]["loss_exact"] is True
    streams["FEEDBACK_1"] = stream(0, 30, 3)      # a gap nothing injected: not exact
    out = summarize(_report(cmd, fb, streams), {"cmd": {"loss": 0.1}, "fb": {"loss": 0.05}}, None)["faults"]
    assert out["fb"]["observed"]["loss_exact"] is False


def test_with_repeated_commands_a_frame_is_lost_only_when_every_copy_is():
    cmd = {"SERVO_CMD_0": [5, 5, 9], "SERVO_CMD_1": [9, 12]}   # seq 5's group 0: both copies lost; the rest once
    streams = {"SERVO_CMD_0": stream(0, 30, 1), "SERVO_CMD_1": stream(0, 30, 0),
               "FEEDBACK_0": stream(0, 30, 1), "FEEDBACK_1": stream(0, 30, 1), "BODY_STATE": stream(0, 30, 1)}
    faults = {"cmd": {"loss": 0.1}, "fb": {"loss": 0.05}}
    out = summarize(_report(cmd, {}, streams, command_repeat=2), faults, None)["faults"]
    assert out["cmd"]["injected"]["lost"] == 5 and out["cmd"]["injected"]["copies"] == 2
    assert out["cmd"]["observed"]["lost_expected"] == 1 and out["cmd"]["observed"]["loss_exact"] is True
    assert out["fb"]["observed"]["lost_expected"] == 3 and out["fb"]["observed"]["loss_exact"] is True  # seq 5
    once = summarize(_report(cmd, {}, streams), faults, None)["faults"]     # read as single copies: not exact
    assert once["cmd"]["observed"]["lost_expected"] == 4 and once["cmd"]["observed"]["loss_exact"] is False


def test_a_path_without_faults_is_left_out_and_latency_is_in_ms():
    streams = {"SERVO_CMD_0": stream(0, 10, 0), "FEEDBACK_0": stream(0, 10, 0)}
    out = summarize(_report({}, {}, streams), {"fb": {"delay_ms": 5.0}}, None)["faults"]
    assert list(out) == ["fb"]
    assert out["fb"]["observed"]["one_way_latency_ms"]["p50"] == 5.3
    assert out["fb"]["injected"]["delay_ms"] == 5.0


def test_pushes_survived_until_the_fall():
    rep = _report({}, {}, {})
    s = summarize(rep, {}, fell_at_s=7.5)
    assert [(p["time_s"], p["survived"]) for p in s["pushes"]] == [(3.0, True), (6.0, False)]
    s = summarize(rep, {}, fell_at_s=2.0)          # down before both
    assert [p["survived"] for p in s["pushes"]] == [None, None]
    s = summarize(rep, {}, fell_at_s=None)
    assert all(p["survived"] and p["applied"] for p in s["pushes"])
    assert (s["root"], s["slope_deg"], s["friction"]) == ("planar", 2.0, 0.8)
    assert s["feedback_age_us"] == {"p50": 700.0} and s["fallbacks"] == {"count": 1}
