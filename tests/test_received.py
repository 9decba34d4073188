"""bus.received: the Command, Feedback and BODY_STATE a receiver assembles from a vector's frames, computed without
the bytes, is the one the frames give (decoded and assembled), for any values, including the ones the frames
refuse; and the in-process loop that hands them over walks bit for bit as the one that sends the frames."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus.codec import Decoder, FrameError, encode, encode_command, encode_feedback
from bus.frames import SEQ_MOD, STAMP_MOD, BodyStateFrame, CommandAssembler, FeedbackAssembler
from bus.received import received_body, received_command, received_feedback
from common.config import load_config
from controller.spiking.params import bundled_params_path, load_params
from controller.spiking.source import from_params
from walk.closedloop import ClosedLoop

# values near the grid's half steps, the range ends and beyond them, and non-finite ones
near_edges = st.one_of(st.floats(-3.2, 3.2), st.sampled_from([math.radians(179.95), math.radians(-179.95),
                       math.radians(180.04), math.radians(0.05), math.radians(0.15), math.nan, math.inf]))
raw_pulses = st.one_of(st.floats(-10.0, 4200.0), st.integers(-5, 4100), st.just(math.nan))


def _via_frames(raws, assembler, decoder):
    """What a receiver ends with: every frame decoded (a rejected one: the vector never completes), then joined."""
    decoded = [decoder.decode(raw) for raw in raws]
    return None if None in decoded else [assembler.add(f) for f in decoded][-1]


def _outcome(f):
    try:
        return f()
    except FrameError as e:
        return type(e)


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 16), st.lists(raw_pulses, min_size=1, max_size=7), st.data(), st.integers(0, 3 * SEQ_MOD),
       st.integers(0, 2 * STAMP_MOD), st.booleans())
def test_received_command_is_what_the_frames_assemble(robot_id, pulses, data, seq, stamp, with_limits):
    enabled = data.draw(st.lists(st.booleans(), min_size=len(pulses), max_size=len(pulses)))
    limits = tuple((float(data.draw(st.integers(400, 1500))), float(data.draw(st.integers(1500, 2600))))
                   for _ in pulses) if with_limits else None
    got = _outcome(lambda: received_command(robot_id, pulses, enabled, seq, stamp, limits))
    want = _outcome(lambda: _via_frames(encode_command(robot_id, pulses, enabled, seq, stamp),
                                        CommandAssembler(len(pulses)), Decoder(robot_id=robot_id, limits=limits)))
    assert got == want


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 16), st.lists(near_edges, min_size=1, max_size=7), st.booleans(), st.booleans(),
       st.integers(0, 3 * SEQ_MOD), st.integers(0, 2 * STAMP_MOD))
def test_received_feedback_is_what_the_frames_assemble(robot_id, angles, left, right, seq, stamp):
    got = _outcome(lambda: received_feedback(robot_id, angles, left, right, seq, stamp))
    want = _outcome(lambda: _via_frames(encode_feedback(robot_id, angles, left, right, seq, stamp),
                                        FeedbackAssembler(len(angles)), Decoder(robot_id=robot_id)))
    assert got == want
    if not isinstance(got, type):     # the angles are bit for bit the decoded ones
        assert [a.hex() for a in got.angle_deg] == [a.hex() for a in want.angle_deg]


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 16), st.integers(-2, 4100), st.one_of(st.floats(-181.0, 181.0), st.just(math.nan)),
       st.integers(-(1 << 19) - 2, 1 << 19), st.booleans(), st.booleans(), st.integers(0, SEQ_MOD))
def test_received_body_is_what_the_decoder_makes(robot_id, height, pitch, x, left, right, seq):
    frame = BodyStateFrame(robot_id, height, pitch, x, left, right, seq)
    got = _outcome(lambda: received_body(frame))
    want = _outcome(lambda: Decoder().decode(encode(frame)))
    assert got == want
    if not isinstance(got, type):
        assert got.pitch_deg.hex() == want.pitch_deg.hex()


@pytest.mark.parametrize("root", ["boom", "planar"])
def test_the_loop_without_frames_walks_as_the_loop_with_them(root):
    """ClosedLoop's lock step hands values over (bus.received) unless frames=True: the same walk, bit for bit."""
    config = load_config(overrides={"plant.root": root})
    params = load_params(bundled_params_path())
    walks = [ClosedLoop(config, cpg=from_params(params, config), frames=f).run(4.0) for f in (True, False)]
    with_frames, without = walks
    for name in ("x_m", "height_m", "pitch_rad", "contacts"):
        assert np.array_equal(getattr(with_frames, name), getattr(without, name)), name
    assert with_frames.as_dict() == without.as_dict()
    assert with_frames.energy_j == without.energy_j
    assert abs(with_frames.distance_m) > 0.05          # it moved: the comparison is of a walk, not a standstill
