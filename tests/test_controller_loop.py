"""Controller tick logic without sockets: command rate, seq, clamping, timing frames, feedback and GAIT_SET input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus.codec import decode, encode, encode_feedback
from bus.frames import (
    SEQ_MOD,
    CommandAssembler,
    ControllerStatusFrame,
    GaitSetFrame,
    GaitSetState,
    ServoCommandFrame,
    TickTimingFrame,
)
from common.config import ControllerConfig, ServoCalibration, load_config
from controller.runtime.core import ControllerCore, ServoMapper, status_every_ticks
from controller.spiking.params import ServoMap, bundled_params_path, load_params
from controller.spiking.stepper import NetworkStepper

CFG = load_config()
PARAMS = load_params(bundled_params_path())


class ScriptedSource:
    """Joint angles given tick by tick (for the mapping edge cases; the real network is used elsewhere)."""

    def __init__(self, joint_names, rows):
        self.joint_names = list(joint_names)
        self.rows = [np.asarray(r, dtype=float) for r in rows]
        self.k = 0

    def step(self, sensors=None):
        r = self.rows[min(self.k, len(self.rows) - 1)]
        self.k += 1
        return r


class Clock:
    def __init__(self, t_ns=1_000_000_000):
        self.t_ns = t_ns

    def __call__(self):
        return self.t_ns


def make_core(source=None, tpc=20, servo_map=None, servos=CFG.servos, clock=None, on_gait_set=None, repeat=1):
    sent = []
    core = ControllerCore(source or NetworkStepper(PARAMS), servo_map or PARAMS.servo_map, servos, 1, tpc,
                          sent.append, 1_000_000, clock_ns=clock or Clock(), on_gait_set=on_gait_set,
                          command_repeat=repeat)
    return core, sent


def commands_of(sent):
    asm = CommandAssembler(4)
    out = []
    for raw in sent:
        f = decode(raw, limits=CFG.servos)
        if isinstance(f, ServoCommandFrame):
            c = asm.add(f)
            if c is not None:
                out.append(c)
    return out, asm


def test_one_command_per_period_on_its_last_tick_with_seq_plus_one():
    core, sent = make_core(tpc=20)
    ticks_with_command = [k for k in range(1, 401) if core.tick() is not None]
    assert ticks_with_command == list(range(20, 401, 20))
    cmds, asm = commands_of(sent)
    assert [c.seq for c in cmds] == list(range(20))
    assert asm.counters["incomplete"] == 0 and len(sent) == 2 * 20   # two group frames per 4-servo command
    assert core.counters.commands == 20 and core.counters.ticks == 400


def test_a_repeated_command_goes_out_as_whole_copies_that_the_plant_counts_as_repeats():
    core, sent = make_core(tpc=10, repeat=3)
    for _ in range(50):
        core.tick()
    assert len(sent) == 5 * 3 * 2                     # 5 commands, 3 copies of 2 group frames
    frames = [decode(r) for r in sent]
    for k in range(5):                                # copy by copy: groups 0, 1, 0, 1, 0, 1 of one seq and stamp
        copy = frames[6 * k: 6 * k + 6]
        assert [f.group for f in copy] == [0, 1] * 3 and {(f.seq, f.stamp_us, f.pulse_us) for f in copy[::2]} \
            == {(copy[0].seq, copy[0].stamp_us, copy[0].pulse_us)}
    cmds, asm = commands_of(sent)
    assert [c.seq for c in cmds] == list(range(5)) and core.counters.commands == 5
    assert asm.counters["repeat"] == 5 * 2 * 2 and asm.counters["stale"] == 0
    while core.tick() is None:
        pass
    n = len(sent)
    core.resend()                                     # a resend (lock step) goes out as often
    assert len(sent) - n == 3 * 2


@pytest.mark.parametrize("bad", [0, 5, 1.5, "2"])
def test_a_command_repeat_outside_1_to_4_is_refused(bad):
    with pytest.raises(ValueError, match="command_repeat"):
        make_core(repeat=bad)


def test_pulses_follow_the_network_through_the_calibration():
    core, sent = make_core(tpc=10)
    ref = NetworkStepper(PARAMS)
    expect = []
    for k in range(1, 301):
        core.tick()
        a = ref.step()
        if k % 10 == 0:
            deg = dict(zip(ref.joint_names, np.degrees(a)))
            expect.append([round(1500 + 10 * deg[s.name]) for s in CFG.servos])
    cmds, _ = commands_of(sent)
    got = [list(c.pulse_us) for c in cmds]
    assert np.max(np.abs(np.array(got) - np.clip(expect, 700, 2300))) <= 1   # rounding only
    assert len({tuple(g) for g in got}) > 10  # the network moves the joints


def test_seq_wraps_on_the_wire_and_stamps_come_from_the_clock():
    clock = Clock()
    core, sent = make_core(tpc=1, clock=clock)
    core.seq = SEQ_MOD - 2
    for _ in range(3):
        clock.t_ns += 1_000_000
        core.tick()
    frames = [decode(r) for r in sent]
    assert [f.seq for f in frames[::2]] == [SEQ_MOD - 1, 0, 1]
    assert frames[-1].stamp_us == (clock.t_ns // 1000) % (1 << 24)
    assert core.sent_ns[1] == clock.t_ns


def test_angles_beyond_the_servo_range_are_clamped_and_nan_centres():
    servos = (ServoCalibration(name="left_hip", min_us=1000, max_us=2000),
              ServoCalibration(name="right_hip", sign=-1),
              ServoCalibration(name="left_knee"), ServoCalibration(name="right_knee"))
    names = ["left_hip", "left_knee", "right_hip", "right_knee"]
    rows = [[math.radians(300), 0.1, math.radians(300), float("nan")], [-10.0, 0.0, -10.0, 0.0]]
    core, sent = make_core(ScriptedSource(names, rows), tpc=1, servos=servos)
    core.tick()
    core.tick()
    cmds, _ = commands_of(sent)
    assert cmds[0].pulse_us == (2000, 700, round(1500 + 10 * math.degrees(0.1)), 1500)
    assert cmds[1].pulse_us == (1000, 2300, 1500, 1500)
    assert all(cmds[0].enabled)


def test_servo_map_gain_offset_and_undriven_servo_held_at_centre():
    names = ["left_hip", "left_knee", "right_hip", "right_knee"]
    servos = tuple(CFG.servos) + (ServoCalibration(name="left_ankle", centre_us=1400, min_us=1000, max_us=2000),)
    smap = {**PARAMS.servo_map, "left_hip": ServoMap("left_hip", gain=-2.0, offset_deg=5.0)}
    m = ServoMapper(names, smap, servos)
    deg = m.angles_deg(np.radians([10.0, 20.0, 30.0, 40.0]))
    assert deg.tolist() == pytest.approx([-15.0, 30.0, 20.0, 40.0, 0.0])
    assert m.pulses_us(deg).tolist() == [1350.0, 1800.0, 1700.0, 1900.0, 1400.0]
    with pytest.raises(ValueError, match="'left_knee'.*'knee_x'"):
        ServoMapper(names, {**PARAMS.servo_map, "left_knee": ServoMap("knee_x")}, CFG.servos)


_ANGLE = st.one_of(st.floats(-10.0, 10.0), st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -0.0, math.radians(0.05), math.radians(-0.05)]))


@settings(max_examples=300, deadline=None)
@given(rad=st.lists(_ANGLE, min_size=4, max_size=4), gain=st.one_of(st.floats(-3.0, 3.0), st.just(0.0)),
       offset=st.one_of(st.floats(-20.0, 20.0), st.integers(-80, 80).map(lambda k: k / 4)),   # k/4: half-us pulses
       centre=st.floats(0.0, 1.0), us_per_deg=st.one_of(st.floats(1.0, 20.0), st.just(2.0)), sign=st.sampled_from([-1, 1]),
       lo=st.floats(500.0, 1400.0), span=st.floats(50.0, 1500.0), drop=st.sampled_from([None, "right_knee"]),
       ankle=st.booleans())
def test_the_compiled_command_is_the_mapper_and_pulses_bit_for_bit(rad, gain, offset, centre, us_per_deg, sign, lo,
                                                                   span, drop, ankle):
    """ServoMapper.command (the controller's per-command path) against angles_deg then pulses_us: identical
    floats, NaN and infinities included, for gains, offsets, either sign, an undriven servo and a swapped map."""
    names = ["left_hip", "left_knee", "right_hip", "right_knee"]
    hi = min(lo + span, 2500.0)
    cal = dict(centre_us=float(math.floor(lo + centre * (hi - lo - 1)) + 1), us_per_deg=us_per_deg, sign=sign, min_us=lo, max_us=hi)
    servos = tuple(ServoCalibration(name=n, **cal) for n in names)
    if ankle:
        servos += (ServoCalibration(name="left_ankle", centre_us=1400, min_us=1000, max_us=2000),)
    smap = {**PARAMS.servo_map, "left_hip": ServoMap("right_hip", gain=gain, offset_deg=offset),
            "right_hip": ServoMap("left_hip")}
    if drop:
        del smap[drop]
    m = ServoMapper(names, smap, servos)
    a = np.array(rad)
    deg, pulses = m.command(a)
    with np.errstate(invalid="ignore", over="ignore"):
        want_deg = m.angles_deg(a)
        want_pulses = m.pulses_us(want_deg)
    np.testing.assert_array_equal(deg, want_deg)
    assert pulses.tobytes() == want_pulses.tobytes()
    assert np.all((pulses >= m._cal.min_us) & (pulses <= m._cal.max_us))


def test_resend_repeats_seq_and_pulses_with_a_new_stamp():
    clock = Clock()
    core, sent = make_core(tpc=5, clock=clock)
    while core.tick() is None:
        pass
    first = [decode(r) for r in sent]
    clock.t_ns += 1_000_000_000
    assert core.resend() == 0
    again = [decode(r) for r in sent[len(first):]]
    assert [(f.seq, f.pulse_us) for f in again] == [(f.seq, f.pulse_us) for f in first]
    assert again[0].stamp_us != first[0].stamp_us and core.counters.resends == 1


def test_lateness_gives_timing_frames_missed_ticks_and_status():
    core, sent = make_core()
    lat_us = [0, 5, 1200, 3, 20000, 7, 8, 999]   # period 1000 us: 1200 and 20000 are missed
    for us in lat_us:
        core.record_lateness(us * 1000)
    frames = [decode(r) for r in sent]
    assert all(isinstance(f, TickTimingFrame) for f in frames) and [f.seq for f in frames] == [0, 1]
    assert [list(f.lateness_us) for f in frames] == [[0, 5, 1200, 3], [16383, 7, 8, 999]]
    st = core.status_frame()
    assert isinstance(st, ControllerStatusFrame)
    assert (st.missed_ticks, st.lateness_max_us) == (2, 20000)
    core.record_lateness(40_000)
    core.count_missed(5)
    st2 = decode(encode(core.status_frame()))
    assert (st2.missed_ticks, st2.lateness_max_us) == (2 + 5, 40)   # the max restarts at each status
    assert status_every_ticks(1000.0) == 100 and ControllerConfig(tick_hz=1000.0, command_hz=50.0).ticks_per_command == 20
    with pytest.raises(ValueError):
        ControllerConfig(tick_hz=1000.0, command_hz=300.0)


def test_feedback_is_assembled_and_gives_loop_latency():
    clock = Clock()
    core, sent = make_core(tpc=1, clock=clock)
    core.tick()                          # command seq 0 at t
    t0 = clock.t_ns
    for raw in encode_feedback(1, [0.1, 0.2, 0.3, 0.4], True, False, seq=0, stamp_us=0):
        core.on_raw(type(raw)(raw.can_id, raw.data, t0 + 2_500_000))
    fb = core.last_feedback
    assert fb is not None and fb.seq == 0 and fb.contact_left
    assert fb.angle_deg == pytest.approx((5.7, 11.5, 17.2, 22.9))
    assert core.loop_latency_ns == [2_500_000]
    assert core.feedback_answers(0) and not core.feedback_answers(1)
    core.seq = SEQ_MOD + 3               # running seq beyond the wrap
    assert not core.feedback_answers(core.seq)


def test_gait_set_requests_reach_the_handler_answers_and_bad_frames_do_not():
    got = []
    core, _ = make_core(on_gait_set=got.append)
    core.on_raw(encode(GaitSetFrame(1, 2.0, 45.0, 9, 0)))
    core.on_raw(encode(GaitSetFrame(1, 2.0, 45.0, 9, 0, GaitSetState.SWAPPED)))   # an answer: not a request
    core.on_raw(encode(GaitSetFrame(2, 2.0, 45.0, 10, 0)))                        # another robot's
    bad = encode(GaitSetFrame(1, 2.0, 45.0, 11, 0))
    core.on_raw(type(bad)(bad.can_id, bad.data[:7]))
    assert [f.request_id for f in got] == [9]
    assert core.decoder.counters["foreign_robot"] == 1 and core.decoder.counters["length"] == 1


def test_a_failing_transport_does_not_stop_the_ticks():
    def broken(raw):
        raise OSError("bus down")

    core = ControllerCore(NetworkStepper(PARAMS), PARAMS.servo_map, CFG.servos, 1, 2, broken, 1_000_000)
    for _ in range(10):
        core.tick()
    assert core.counters.commands == 5 and core.counters.send_errors == 10


def test_catch_up_keeps_the_network_on_wall_time_without_sending():
    core, sent = make_core(tpc=20)
    ref = NetworkStepper(PARAMS)
    for _ in range(10):
        core.tick()
    core.catch_up(35)           # a stall: ticks 11..45 are stepped, the command slot at tick 20 and 40 skipped
    core.tick()
    while core.tick() is None:  # next command on tick 60
        pass
    for _ in range(60):
        a = ref.step()
    cmds, _ = commands_of(sent)
    assert core.counters.ticks == 60 and core.counters.caught_up == 35
    assert core.counters.commands_skipped == 2 and [c.seq for c in cmds] == [0]   # seq has no gap
    deg = dict(zip(ref.joint_names, np.degrees(a)))
    assert list(cmds[0].pulse_us) == [min(max(round(1500 + 10 * deg[s.name]), 700), 2300) for s in CFG.servos]


class FakeTime:
    """Stands in for common.clock's clock and `time` module: each clock read advances 1 us (so the spin
    ends); sleep(s) advances s plus the next scripted overshoot (a preemption during the sleep)."""

    def __init__(self, t_ns=1_000_000_000):
        self.t_ns = t_ns
        self.overshoot_ns: list[int] = []

    def now_ns(self):
        self.t_ns += 1_000
        return self.t_ns

    def sleep(self, s):
        self.t_ns += int(s * 1e9) + (self.overshoot_ns.pop(0) if self.overshoot_ns else 0)


def test_wakeups_are_told_from_catch_up_ticks_with_a_fake_clock(monkeypatch):
    import common.clock
    from common.clock import Deadlines
    from controller.runtime.instrumentation import WakeupStats

    ft = FakeTime()
    monkeypatch.setattr(common.clock, "now_ns", ft.now_ns)
    monkeypatch.setattr(common.clock, "time", ft)
    dl = Deadlines(1e-3, spin_s=200e-6)
    wake = WakeupStats()
    late = [wake.wait(dl) for _ in range(5)]                # on time: sleep, spin, wake at the deadline
    ft.overshoot_ns.append(3_500_000)                       # preempted 3.5 ms in the 6th sleep
    late.append(wake.wait(dl))
    late += [wake.wait(dl) for _ in range(5)]               # 3 deadlines past at that wake-up, then on time
    ft.t_ns += 2_500_000                                    # a tick's work overran: the next wait begins late,
    late += [wake.wait(dl) for _ in range(3)]               # a late wake-up (cyclictest's too), then 1 caught up
    r = wake.report()
    assert wake.caught_up == r["ticks_caught_up"] == 3 + 1
    assert r["wakeup_lateness_us"]["count"] == len(late) - 4 == wake.lateness.count
    assert r["wakeups_late_1ms"] == 2 and r["deadlines_dropped"] == 0
    big = late[5]
    assert 3_000_000 < big < 3_500_000 and r["wakeup_lateness_us"]["max"] == big / 1000
    assert late[6] > 1_000_000 and late[8] < 1_000_000      # caught-up ticks: late, yet not wake-ups
    assert 1_000_000 < late[11] < 2_000_000                  # the overrun's wake-up
    assert r["wakeup_lateness_us"]["p50"] <= 5                # the on-time wake-ups
    s = r["wakeup_lateness_us"]
    assert 0 <= s["p50"] <= s["p90"] <= s["p99"] <= s["p99.9"] <= s["max"]
    wake.add_caught_up(40, dropped=7)                       # a long stall (controller.runtime.realtime.RealtimeLoop._catch_up)
    assert wake.report()["ticks_caught_up"] == 44 and wake.report()["deadlines_dropped"] == 7


def test_a_wakeup_is_late_above_1000_whole_us_as_cyclictest_bins_it():
    from controller.runtime.instrumentation import WakeupStats

    wake = WakeupStats()
    assert wake.record(0, 1_000_999) and wake.late == 0                  # bin 1000 us: not later than 1 ms
    assert wake.record(2_000_000, 1_001_000) and wake.late == 1           # woke at 3.001 ms
    assert not wake.record(3_000_000, 5_000) and wake.caught_up == 1      # due before that wake-up
    assert wake.record(3_001_000, 4_000) and wake.caught_up == 1          # due at it: cyclictest samples it
    assert WakeupStats().report()["wakeup_lateness_us"]["p99"] is None   # no wake-ups: no figure (JSON-safe)


def test_missed_ticks_are_kept_as_timed_runs_that_sum_to_the_count():
    core, _ = make_core()
    ms = 1_000_000
    for late in [0, 0, 3 * ms, 2 * ms, int(1.1 * ms), 0, 0, 5 * ms, 0]:   # deadlines 0..8: misses at 2-4 and 7
        core.record_lateness(late)
    core.count_missed(4)                                                  # deadlines 9..12 skipped: a new run (8 was on time)
    core.record_lateness(2 * ms)                                          # deadline 13: contiguous with the dropped run
    assert core.stalls == [[2, 3, 3000], [7, 1, 5000], [9, 5, 2000]]
    assert sum(n for _, n, _ in core.stalls) == core.counters.missed_ticks == 9
    assert core.stalls_report() == [[0.002, 3, 3000], [0.007, 1, 5000], [0.009, 5, 2000]]   # s after the first deadline
    core.count_missed(0)
    assert core.deadlines == 14 and core.counters.missed_ticks == 9


def test_the_timed_runs_are_bounded_and_the_rest_counted(monkeypatch):
    import controller.runtime.core as loop

    monkeypatch.setattr(loop, "MAX_STALLS", 3)
    core, _ = make_core()
    for _ in range(6):                # six separate misses, an on-time tick between each
        core.record_lateness(2_000_000)
        core.record_lateness(0)
    core.record_lateness(2_000_000)   # contiguous with nothing kept: counted, not timed
    assert [s[0] for s in core.stalls] == [0, 2, 4]
    assert core.stalls_dropped == 4 and core.counters.missed_ticks == 7
