"""Property tests (hypothesis) of the codec: exact round trips, total decoding, assemblers under loss and reordering."""
from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from bus import codec
from bus.codec import Decoder, FrameError, decode, encode
from bus.frames import (
    SEQ_MOD,
    STAMP_MOD,
    BodyStateFrame,
    BridgeStatusFrame,
    CommandAssembler,
    ControllerStatusFrame,
    EStopFrame,
    FeedbackAssembler,
    FeedbackFrame,
    GaitSetFrame,
    GaitSetState,
    PlantStatusFrame,
    ProcessState,
    ServoCommandFrame,
    SupervisorStatusFrame,
    TickTimingFrame,
    WatchdogState,
    command_frames,
    feedback_frames,
    seq_diff,
)
from bus.raw import RawFrame

robot_ids = st.integers(1, 15)
seqs = st.integers(0, SEQ_MOD - 1)
stamps = st.integers(0, STAMP_MOD - 1)
flags = st.booleans()
pulses = st.integers(0, 4095)
angles = st.integers(-1800, 1800).map(lambda r: r * 0.1)        # on the 0.1 deg grid, as decode gives
pitches = st.integers(-18000, 18000).map(lambda r: r * 0.01)
states = st.sampled_from(list(ProcessState))
u12, u16, u32 = st.integers(0, 4095), st.integers(0, 65535), st.integers(0, 2**32 - 1)

FRAME_STRATEGIES = {
    EStopFrame: st.builds(EStopFrame, robot_ids, flags, st.integers(0, 127), st.integers(0, 255), seqs, stamps),
    ServoCommandFrame: st.builds(ServoCommandFrame, robot_ids, st.integers(0, 2), st.tuples(pulses, pulses),
                                 st.tuples(flags, flags), seqs, stamps),
    FeedbackFrame: st.builds(FeedbackFrame, robot_ids, st.integers(0, 2), st.tuples(angles, angles), flags, flags,
                             seqs, stamps),
    BodyStateFrame: st.builds(BodyStateFrame, robot_ids, u12, pitches, st.integers(-(1 << 19), (1 << 19) - 1),
                              flags, flags, seqs),
    ControllerStatusFrame: st.builds(ControllerStatusFrame, robot_ids, states, u12, u16, u32),
    PlantStatusFrame: st.builds(PlantStatusFrame, robot_ids, states, st.sampled_from(list(WatchdogState)), u12, u12,
                                u32),
    SupervisorStatusFrame: st.builds(SupervisorStatusFrame, robot_ids, states, u12, u16, u32),
    BridgeStatusFrame: st.builds(BridgeStatusFrame, robot_ids, states, u12, u16, u32),
    TickTimingFrame: st.builds(TickTimingFrame, robot_ids, st.tuples(*[st.integers(0, 16383)] * 4),
                               st.integers(0, 255)),
    GaitSetFrame: st.builds(GaitSetFrame, robot_ids, u16.map(lambda r: r * 0.001),
                            st.integers(0, 3600).map(lambda r: r * 0.1), st.integers(0, 255), stamps,
                            st.sampled_from(list(GaitSetState))),
}
any_frame = st.one_of(*FRAME_STRATEGIES.values())


@settings(max_examples=400)
@given(any_frame)
def test_every_valid_frame_round_trips_exactly(frame):
    raw = encode(frame)
    assert len(raw.data) == 8 and 0 <= raw.can_id <= 0x7FF
    back = decode(raw)
    assert back == frame and type(back) is type(frame)
    assert encode(back) == raw


@settings(max_examples=400)
@given(st.integers(0, 0x7FF), st.binary(min_size=0, max_size=8))
def test_any_bytes_decode_or_raise_frame_error(can_id, data):
    raw = RawFrame(can_id, data)
    try:
        frame = decode(raw)
    except FrameError:
        return
    assert encode(frame).can_id == can_id  # a decoded frame is a valid frame again


@settings(max_examples=300)
@given(st.integers(-5, 0x900), st.binary(min_size=0, max_size=12), st.none() | robot_ids)
def test_decoder_never_raises_and_counts_everything(can_id, data, robot_id):
    dec = Decoder(robot_id=robot_id, limits=[(700.0, 2300.0)] * 4)
    dec.decode(RawFrame(can_id, data))
    assert sum(dec.counters.values()) == 1


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=2, max_size=2), robot_ids, st.integers(0, 2))
def test_encode_of_arbitrary_floats_is_a_frame_or_a_frame_error(vals, robot, group):
    try:
        raw = encode(FeedbackFrame(robot, group, tuple(vals), False, False, 0, 0))
    except FrameError:
        return
    assert decode(raw).angle_deg == tuple(round(v / 0.1) * 0.1 for v in vals)


# ---- assemblers ---------------------------------------------------------------------------------

def _vectors(n_vec: int, n_servos: int, seq0: int, rnd: random.Random):
    out = []
    for k in range(n_vec):
        p = [rnd.randrange(700, 2301) for _ in range(n_servos)]
        e = [rnd.random() < 0.8 for _ in range(n_servos)]
        out.append((p, e, command_frames(1, p, e, seq0 + k, stamp_us=(seq0 + k) * 1000)))
    return out


@settings(max_examples=150)
@given(st.integers(0, 2**32), st.sampled_from([1, 2, 4, 5, 6]), st.integers(SEQ_MOD - 30, SEQ_MOD + 30),
       st.floats(0.0, 0.3), st.integers(0, 4))
def test_command_assembler_under_loss_and_reordering(seed, n_servos, seq0, loss, jitter):
    rnd = random.Random(seed)
    vecs = _vectors(40, n_servos, seq0, rnd)
    sent = {(seq0 + k) % SEQ_MOD: (p, e) for k, (p, e, _) in enumerate(vecs)}
    arrivals, delivered = [], {}
    for k, (_, _, frs) in enumerate(vecs):
        for i, f in enumerate(frs):
            if rnd.random() < loss:
                continue
            arrivals.append((k * len(frs) + i + rnd.uniform(0, jitter * len(frs)), f))
            delivered.setdefault(f.seq, set()).add(f.group)
    arrivals.sort(key=lambda a: a[0])
    asm = CommandAssembler(n_servos)
    got = [v for _, f in arrivals if (v := asm.add(f)) is not None]
    for v in got:  # emitted vectors are exact, complete and in order
        p, e = sent[v.seq]
        assert list(v.pulse_us) == p and list(v.enabled) == e
        assert delivered[v.seq] == set(range(len(vecs[0][2])))
    assert all(seq_diff(b.seq, a.seq) > 0 for a, b in zip(got, got[1:]))
    assert asm.counters["complete"] == len(got)
    assert asm.counters["duplicate"] == 0 and asm.counters["resync"] == 0
    asm.flush()
    assert asm.counters["complete"] + asm.counters["incomplete"] <= len(delivered)
    if jitter == 0 and loss == 0:
        assert len(got) == len(vecs)


@settings(max_examples=100)
@given(st.integers(0, 2**32), st.sampled_from([2, 4, 6]))
def test_command_assembler_in_vector_shuffle_loses_nothing(seed, n_servos):
    rnd = random.Random(seed)
    asm = CommandAssembler(n_servos)
    vecs = _vectors(30, n_servos, SEQ_MOD - 10, rnd)
    got = []
    for _, _, frs in vecs:
        frs = list(frs)
        rnd.shuffle(frs)
        got += [v for f in frs if (v := asm.add(f)) is not None]
    assert [list(v.pulse_us) for v in got] == [p for p, _, _ in vecs]
    assert asm.counters == {"complete": 30, "incomplete": 0, "stale": 0, "duplicate": 0, "extra": 0, "resync": 0,
                            "repeat": 0}


@settings(max_examples=100)
@given(st.integers(0, 2**32))
def test_feedback_assembler_duplicates_are_counted_not_emitted_twice(seed):
    rnd = random.Random(seed)
    asm = FeedbackAssembler(4)
    got = []
    for s in range(20):
        frs = feedback_frames(1, [rnd.uniform(-1, 1) for _ in range(4)], True, False, s, s)
        stream = frs + [rnd.choice(frs)]  # one frame repeated (e.g. a bridge loop)
        rnd.shuffle(stream)
        got += [v for f in stream if (v := asm.add(f)) is not None]
    assert [v.seq for v in got] == list(range(20))
    assert asm.counters["stale"] + asm.counters["duplicate"] + asm.counters["repeat"] == 20


def test_strategies_cover_every_encoder():
    assert set(FRAME_STRATEGIES) == set(codec._ENCODERS)


@settings(max_examples=150)
@given(st.integers(0, SEQ_MOD - 1), st.integers(0, SEQ_MOD - 1), st.sampled_from([2, 4, 6]))
def test_command_assembler_follows_a_restarted_sender(first, restart, n_servos):
    asm = CommandAssembler(n_servos)
    for s in range(first, first + 10):
        for f in command_frames(1, [1500] * n_servos, True, s, 0):
            asm.add(f)
    last = (first + 9) % SEQ_MOD
    behind = -seq_diff(restart, last)
    vecs = _vectors(10, n_servos, restart, random.Random(first ^ restart))
    got = [(v.seq, list(v.pulse_us)) for _, _, frs in vecs for f in frs if (v := asm.add(f)) is not None]
    expect = [((restart + k) % SEQ_MOD, p) for k, (p, _, _) in enumerate(vecs)]
    if behind < 0 or behind > asm.reorder_window:  # newer, or far behind = a restart: nothing lost
        assert got == expect
    else:  # within the reorder window: late frames until the stream passes the old seq
        assert got == [e for e in expect if seq_diff(e[0], last) > 0]
