"""Supervisor metrics from frames and arrival times (pure: frames go through the real codec, no sockets)."""
from __future__ import annotations

import json

import pytest

from bus.codec import Decoder, encode
from bus.frames import (
    SEQ_MOD,
    BodyStateFrame,
    ControllerStatusFrame,
    FeedbackFrame,
    PlantStatusFrame,
    ProcessState,
    ServoCommandFrame,
    TickTimingFrame,
    WatchdogState,
)
from bus.raw import RawFrame
from common.config import ControllerConfig, SupervisorConfig
from supervisor.metrics import LoopMetrics, SeqStream

MS = 1_000_000
T0 = 10_000 * MS            # an arbitrary common.clock origin (10 s)
CMD_NS = 20 * MS            # 50 Hz


def arrive(frame, rx_ns: int):
    """The frame as the supervisor gets it: encoded, carried, decoded with its arrival time."""
    raw = encode(frame)
    return Decoder().decode(RawFrame(raw.can_id, raw.data, rx_ns))


def cmd(seq: int, stamp_ns: int, group: int = 0) -> ServoCommandFrame:
    return ServoCommandFrame(1, group, (1500, 1500), (True, True), seq % SEQ_MOD, (stamp_ns // 1000) % (1 << 24))


def fb(seq: int, stamp_ns: int, group: int = 0) -> FeedbackFrame:
    return FeedbackFrame(1, group, (0.0, 0.0), True, False, seq % SEQ_MOD, (stamp_ns // 1000) % (1 << 24))


def body(seq: int, x_mm: int, height_mm: int = 150, pitch_deg: float = 15.0) -> BodyStateFrame:
    return BodyStateFrame(1, height_mm, pitch_deg, x_mm, True, False, seq % SEQ_MOD)


def plant_status(watchdog: WatchdogState, events: int, sim_ms: int) -> PlantStatusFrame:
    return PlantStatusFrame(1, ProcessState.RUNNING, watchdog, events, 0, sim_ms)


def test_command_jitter_is_the_arrival_gap_minus_the_period():
    m = LoopMetrics(ControllerConfig(command_hz=50))
    offsets_us = [0, 300, -200, 0, 1500, 100]
    for k, off in enumerate(offsets_us):
        t = T0 + k * CMD_NS + off * 1000
        m.feed(arrive(cmd(k, t - 100_000), t))
    r = m.report()
    expected = sorted(abs(b - a) for a, b in zip(offsets_us, offsets_us[1:]))   # 300 500 200 1500 1400 us
    assert r["command_jitter_us"]["count"] == len(expected)
    assert r["command_jitter_us"]["max"] == pytest.approx(max(expected))
    assert r["command_jitter_us"]["p50"] == pytest.approx(expected[len(expected) // 2])
    assert r["late_commands"] == 0
    assert r["duration_s"] == pytest.approx(0.1001)      # first to last command: 5 periods + 100 us
    assert r["command_latency_us"]["p50"] == pytest.approx(100.0, abs=1.0)


def test_a_command_more_than_one_period_overdue_is_a_deadline_miss():
    m = LoopMetrics(ControllerConfig(command_hz=50))
    arrivals = [0, 20, 40, 78, 98, 150, 170]     # ms: 78 is 18 ms overdue (not a miss), 150 is 32 ms overdue
    for k, t_ms in enumerate(arrivals):
        m.feed(arrive(cmd(k, T0 + t_ms * MS), T0 + t_ms * MS))
    r = m.report()
    assert r["late_commands"] == 1
    assert r["deadline_misses"]["commands"] == 1


def test_sequence_gaps_across_the_14_bit_wrap():
    m = LoopMetrics(ControllerConfig(command_hz=50))
    seqs = [16380, 16381, 16382, 0, 2, 3]          # 16383 and 1 lost; the wrap itself is no gap
    for i, s in enumerate(seqs):
        k = i + (1 if i >= 3 else 0) + (1 if i >= 4 else 0)
        m.feed(arrive(cmd(s, T0 + k * CMD_NS), T0 + k * CMD_NS))
    st = m.report()["streams"]["SERVO_CMD_0"]
    assert st["missing"] == 2 and st["gaps"] == 2 and st["restarts"] == 0
    assert m.report()["frames_lost"] == 2
    assert m.report()["frames_sent"] == m.report()["frames_received"] + 2


def test_a_sender_restart_is_not_counted_as_loss():
    s = SeqStream(14, CMD_NS)
    for k in range(5):
        s.add(5000 + k, T0 + k * CMD_NS)
    s.add(0, T0 + 10 * CMD_NS)                     # restarted sender counts from 0
    s.add(1, T0 + 11 * CMD_NS)
    s.add(9000, T0 + 12 * CMD_NS)                  # far ahead of what 20 ms allow: a new sender too
    assert s.restarts == 2 and s.missing == 0
    s.add(9000 - 3, T0 + 13 * CMD_NS)              # a late one
    assert s.late == 1


def test_tick_timing_seq_wraps_every_256_frames_and_time_resolves_it():
    m = LoopMetrics(ControllerConfig(tick_hz=1000))
    batch_ns = 4 * MS
    for b in range(10):
        m.feed(arrive(TickTimingFrame(1, (10, 20, 30, 40), b % 256), T0 + b * batch_ns))
    # 1.5 s of lost frames (375 batches: more than the 8-bit counter's wrap), then the stream goes on
    b = 10 + 375
    m.feed(arrive(TickTimingFrame(1, (10, 20, 30, 40), b % 256), T0 + b * batch_ns))
    r = m.report()
    assert r["streams"]["TICK_TIMING"]["missing"] == 375
    assert r["ticks_unmeasured"] == 4 * 375
    assert r["outages"] and r["outages"][0]["stream"] == "TICK_TIMING"


def test_tick_lateness_and_missed_ticks_from_tick_timing():
    m = LoopMetrics(ControllerConfig(tick_hz=1000))
    lat = [(5, 7, 9, 11), (3, 1500, 2, 16383), (1000, 1001, 0, 4)]
    for b, v in enumerate(lat):
        m.feed(arrive(TickTimingFrame(1, v, b), T0 + b * 4 * MS))
    r = m.report()
    flat = sorted(x for v in lat for x in v)
    assert r["ticks"] == 12
    assert r["missed_ticks"] == 3               # 1500, 16383 and 1001 us are later than one 1000 us period
    assert r["saturated_ticks"] == 1
    assert r["tick_lateness_us"]["max"] == 16383.0
    assert r["tick_lateness_us"]["p50"] == float(flat[6])   # 'higher' method: rank 0.5 * 11 rounded up
    t, us = m.tick_series()
    assert len(t) == len(us) == 12 and list(us[:4]) == [5, 7, 9, 11]
    assert list(t[:4]) == [T0 - 3 * MS, T0 - 2 * MS, T0 - MS, T0]


def test_deadlines_skipped_after_a_stall_are_missed_ticks():
    m = LoopMetrics(ControllerConfig(tick_hz=1000))
    for b in range(5):
        m.feed(arrive(TickTimingFrame(1, (1, 2, 3, 4), b), T0 + b * 4 * MS))
    # the controller stalled and skipped 46 deadlines: the next frame (seq 5, nothing lost) comes 50 ms later
    m.feed(arrive(TickTimingFrame(1, (1, 2, 3, 4), 5), T0 + 66 * MS))
    r = m.report()
    assert r["streams"]["TICK_TIMING"]["missing"] == 0
    assert r["ticks"] == 24 and r["skipped_ticks"] == 46
    assert r["missed_ticks"] == 46 and r["missed_ticks_timing"] == 0


def test_a_stall_before_the_first_timing_frame_is_seen_through_the_controller_tick_counter():
    m = LoopMetrics(ControllerConfig(tick_hz=1000))
    for b in range(5):
        m.feed(arrive(TickTimingFrame(1, (16383, 2, 3, 4) if b == 0 else (1, 2, 3, 4), b), T0 + b * 4 * MS))
    # its status says 100 deadlines have passed; 20 ticks were timed: the first tick's stall skipped 80 - 3
    m.feed(arrive(ControllerStatusFrame(1, ProcessState.RUNNING, 80, 16383, 100), T0 + 17 * MS))
    r = m.report()
    assert r["skipped_ticks"] == 100 - 20 - 3     # at least; up to 3 ticks may wait in an unsent batch
    assert r["missed_ticks"] == 1 + 77


def test_controller_status_counts_are_reported_beside_ours():
    m = LoopMetrics(ControllerConfig(tick_hz=1000))
    m.feed(arrive(TickTimingFrame(1, (1, 2, 3, 4), 0), T0))
    m.feed(arrive(ControllerStatusFrame(1, ProcessState.RUNNING, 0, 50, 100), T0 + MS))
    m.feed(arrive(ControllerStatusFrame(1, ProcessState.RUNNING, 40, 900, 200), T0 + 100 * MS))
    r = m.report()
    assert r["missed_ticks_controller"] == 40 and r["missed_ticks_controller_saturated"] is False
    assert r["ticks_controller"] == 100 and r["controller_lateness_max_us"] == 900
    m.feed(arrive(ControllerStatusFrame(1, ProcessState.RUNNING, 4095, 900, 300), T0 + 200 * MS))
    assert m.report()["missed_ticks_controller_saturated"] is True


def test_loop_latency_matches_feedback_to_the_command_it_answers():
    m = LoopMetrics(ControllerConfig(command_hz=50))
    for k in range(4):
        t = T0 + k * CMD_NS
        m.feed(arrive(cmd(k, t), t + 200_000))
    m.feed(arrive(fb(1, T0 + CMD_NS + 900_000), T0 + CMD_NS + 1_500_000))   # answers seq 1: 1.5 ms loop
    m.feed(arrive(fb(3, T0 + 3 * CMD_NS + 900_000), T0 + 3 * CMD_NS + 2_500_000))   # 2.5 ms
    m.feed(arrive(fb(3, T0 + 3 * CMD_NS + 900_000), T0 + 3 * CMD_NS + 9_000_000))   # repeated answer: not counted
    m.feed(arrive(fb(77, T0), T0 + 4 * CMD_NS))     # answers no command seen: not counted
    # the feedback of seq 4 overtakes its command on the way to the supervisor (another link): still matched
    t4 = T0 + 4 * CMD_NS
    m.feed(arrive(fb(4, t4 + 500_000), t4 + 800_000))
    m.feed(arrive(cmd(4, t4), t4 + 900_000))
    r = m.report()
    assert r["loop_latency_us"]["count"] == 3
    assert sorted(m.latency_values_us()["loop"]) == pytest.approx([800.0, 1500.0, 2500.0], abs=1.0)
    assert r["feedback_latency_us"]["count"] == 5
    assert r["latency_us"]["count"] == 10         # one-way: every command and feedback frame


def test_distance_and_fell_from_body_state():
    m = LoopMetrics(fall=SupervisorConfig(fall_height_m=0.08))
    for k, (x, h) in enumerate([(10, 150), (200, 148), (700, 140)]):
        m.feed(arrive(body(k, x, h), T0 + k * CMD_NS))
    r = m.report()
    assert r["distance_m"] == pytest.approx(0.69) and r["fell"] is False
    assert r["min_height_m"] == pytest.approx(0.140)
    m.feed(arrive(body(3, 720, 60), T0 + 3 * CMD_NS))      # torso below 8 cm: fallen
    r = m.report()
    assert r["fell"] is True and r["fell_at_ns"] == T0 + 3 * CMD_NS


def test_a_torso_lying_on_its_face_above_the_fall_height_has_fallen():
    """Seen on the free planar robot: face down at 9.5 cm (above fall_height_m) with the torso pitched 123 deg."""
    m = LoopMetrics(fall=SupervisorConfig(fall_height_m=0.08, fall_pitch_deg=60.0))
    m.feed(arrive(body(0, 10, 190, pitch_deg=59.0), T0))
    assert m.report()["fell"] is False
    m.feed(arrive(body(1, 20, 95, pitch_deg=123.0), T0 + CMD_NS))
    r = m.report()
    assert r["fell"] is True and r["fell_at_ns"] == T0 + CMD_NS


def test_distance_and_watchdog_events_sum_over_a_plant_restart():
    m = LoopMetrics(ControllerConfig(command_hz=50))
    m.feed(arrive(plant_status(WatchdogState.OK, 2, 5000), T0))
    m.feed(arrive(body(0, 0), T0 + MS))
    m.feed(arrive(body(1, 500), T0 + 2 * MS))
    m.feed(arrive(plant_status(WatchdogState.IDLE, 0, 0), T0 + 3 * MS))      # a new plant: sim time from 0
    m.feed(arrive(body(2, 0), T0 + 4 * MS))
    m.feed(arrive(body(3, 300), T0 + 5 * MS))
    m.feed(arrive(plant_status(WatchdogState.OK, 1, 100), T0 + 6 * MS))
    r = m.report()
    assert r["plant_restarts"] == 1
    assert r["distance_m"] == pytest.approx(0.8)
    assert r["watchdog_events"] == 3


def test_watchdog_trip_is_timed_from_the_last_command_seen():
    m = LoopMetrics(ControllerConfig(command_hz=50))
    m.feed(arrive(plant_status(WatchdogState.OK, 0, 100), T0))
    for k in range(3):
        m.feed(arrive(cmd(k, T0 + k * CMD_NS), T0 + k * CMD_NS))
    last = T0 + 2 * CMD_NS
    m.feed(arrive(plant_status(WatchdogState.TRIPPED, 1, 220), last + 61 * MS))
    m.feed(arrive(cmd(0, last + 500 * MS), last + 500 * MS))                       # a restarted controller
    m.feed(arrive(plant_status(WatchdogState.OK, 1, 700), last + 501 * MS))
    m.feed(arrive(fb(0, last + 502 * MS), last + 502 * MS))
    r = m.report()
    assert r["watchdog_events"] == 1
    (trip,) = r["watchdog_trips"]
    assert trip["after_last_command_ms"] == pytest.approx(61.0)
    assert trip["first_feedback_ns"] == last + 502 * MS
    assert len(r["watchdog_resumes"]) == 1
    assert r["streams"]["SERVO_CMD_0"]["restarts"] == 1


def test_rejected_frames_are_counted_and_the_report_is_json():
    m = LoopMetrics()
    m.rejected("pulse_limit")
    m.rejected("length")
    r = m.report()
    assert r["frames_received"] == 2 and r["frames_rejected"] == 2
    assert r["tick_lateness_us"]["p99"] is None          # no samples: null, not NaN
    json.loads(json.dumps(r, allow_nan=False))


def test_cyclictest_histogram_percentiles_and_late_count():
    from supervisor.baseline import parse_histogram

    lines = ["# Histogram"] + [f"{b:06d} {c:06d}" for b, c in [(0, 0), (5, 90), (20, 7), (1000, 1), (1500, 1)]]
    lines += [f"{b:06d} 000000" for b in range(1501, 2000)]
    lines += ["# Total: 000000099", "# Min Latencies: 00005", "# Avg Latencies: 00030",
              "# Max Latencies: 25000", "# Histogram Overflows: 00001",
              "# Histogram Overflow at cycle number:", "# Thread 0: 00042"]
    b = parse_histogram("\n".join(lines))
    assert b["samples"] == 100 and b["overflows"] == 1
    assert b["p50_us"] == 5 and b["p90_us"] == 5 and b["p99_us"] == 1500
    assert b["late_over_1ms"] == 2            # the 1500 us bin and the overflow; 1000 us is not later than 1 ms
    assert b["max_us"] == 25000 and b["hist_max_us"] == 1999
    lines[-3] = "# Histogram Overflows: 00010"     # now p99 lies among the overflows: no figure, a bound
    b = parse_histogram("\n".join(lines))
    assert b["p99_us"] is None and b["p99_at_least_us"] == 2000
    with pytest.raises(ValueError):
        parse_histogram("# nothing here")


def test_without_rt_tests_the_baseline_says_so_and_gives_no_figure(monkeypatch):
    from supervisor.baseline import Cyclictest

    monkeypatch.setenv("PATH", "/nonexistent")
    c = Cyclictest()
    c.start()
    b = c.stop()
    assert b["available"] is False and b["error"].startswith("rt-tests not installed")
    assert not any(k.startswith("p") and k.endswith("_us") for k in b)
