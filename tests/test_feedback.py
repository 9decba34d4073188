"""Feedback into the controller: sensors from feedback and body state (controller/runtime/sensing.py), the
reflexes and start-up ramp (controller/feedback.py), sensory input currents (controller/spiking/inputs.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from bus.frames import BodyStateFrame, Feedback
from controller.cpgs import Sensors
from controller.feedback import GAINS, FeedbackSource, Reflexes, Startup, feedback_from_dict
from controller.runtime.sensing import SensorTracker
from controller.spiking.inputs import SensoryInputs

NAMES = ("left_hip", "right_hip", "left_knee", "right_knee")


def _fb(seq, angles=(0.0, 0.0, 0.0, 0.0), left=True, right=False):
    return Feedback(1, seq, 0, tuple(angles), left, right, rx_ns=1)


def _body(seq, pitch=15.0, x_mm=0):
    return BodyStateFrame(1, 190, pitch, x_mm, True, False, seq)


def test_sensors_age_in_loop_time_and_the_controller_falls_back_to_open_loop_when_feedback_stops():
    tr = SensorTracker(NAMES, 0.001, 0.02, timeout_s=0.01)
    assert tr.tick() is None                              # no feedback yet: open loop, not a fallback
    tr.on_feedback(_fb(0))
    tr.on_body(_body(0))
    ages = [tr.tick().age_s for _ in range(10)]
    assert ages == pytest.approx([k * 0.001 for k in range(10)])
    assert tr.tick() is None and tr.tick() is None        # 10 ticks without feedback: open loop
    tr.on_feedback(_fb(1))
    assert tr.tick() is not None
    rep = tr.report()
    assert rep["fallbacks"]["count"] == 1 and rep["fallbacks"]["periods"][0][1] == pytest.approx(0.002)


def test_pitch_rate_and_speed_come_from_body_states_in_command_periods_and_old_ones_are_ignored():
    tr = SensorTracker(NAMES, 0.001, 0.02, timeout_s=0.1)
    tr.on_feedback(_fb(5))
    tr.on_body(_body(4, pitch=10.0, x_mm=100))
    tr.on_body(_body(6, pitch=12.0, x_mm=104))            # two command periods later
    tr.on_body(_body(5, pitch=99.0))                      # older than the one held: counted, ignored
    s = tr.tick()
    assert s.torso_pitch_rad == pytest.approx(math.radians(12.0))
    assert s.torso_pitch_rate_rad_s == pytest.approx(math.radians(2.0) / 0.04)
    assert s.speed_m_s == pytest.approx(0.004 / 0.04)
    assert tr.report()["body_stale"] == 1


def _sensors(pitch_deg=15.0, q=(10.0, -10.0, 20.0, 5.0), left=True, right=False, rate=0.0, speed=0.0):
    return Sensors(NAMES, tuple(math.radians(a) for a in q), left, right, math.radians(pitch_deg), rate, 0.19,
                   0.0, speed, 0.0, 0)


def test_zero_gains_leave_the_cpg_alone_and_the_torso_servo_acts_on_the_stance_hip_only():
    cpg = np.array([20.0, 0.0, 30.0, 10.0])
    assert np.array_equal(Reflexes().apply(cpg, NAMES, _sensors(pitch_deg=40.0)), cpg)
    r = Reflexes({"pitch_kp": 0.5, "pitch_ref_deg": 15.0})
    out = r.apply(cpg, NAMES, _sensors(pitch_deg=25.0, left=True, right=False))      # left foot down
    assert out[0] == pytest.approx(20.0 - 5.0) and out[1:].tolist() == cpg[1:].tolist()
    out = r.apply(cpg, NAMES, _sensors(pitch_deg=25.0, left=False, right=True))
    assert out[1] == pytest.approx(-5.0) and out[0] == 20.0
    assert np.array_equal(r.apply(cpg, NAMES, None), cpg)   # no fresh feedback: open loop


def test_with_both_feet_down_the_leg_further_behind_is_the_stance_leg():
    r = Reflexes({"pitch_kp": 1.0})
    out = r.apply(np.zeros(4), NAMES, _sensors(pitch_deg=20.0, q=(30.0, 0.0, 0.0, 0.0), left=True, right=True))
    assert out[1] == pytest.approx(-5.0) and out[0] == 0.0     # right thigh is behind the left: right is stance


def test_gains_outside_their_bounds_or_unknown_are_refused():
    name, (_, low, high, _) = next(iter(GAINS.items()))
    with pytest.raises(ValueError, match=name):
        Reflexes({name: high + 1})
    with pytest.raises(ValueError, match="allowed"):
        Reflexes({"bogus": 1.0})
    with pytest.raises(ValueError, match="feedback"):
        feedback_from_dict({"reflexes": {"pitch_kp": -1}})


class _Const:
    joint_names = list(NAMES)

    def step(self, sensors=None):
        return np.radians([20.0, 20.0, 40.0, 40.0])


def test_the_startup_ramp_blends_from_standing_into_the_gait():
    src = FeedbackSource(_Const(), Reflexes(), Startup(ramp_s=0.1, stand_hip_deg=10.0), tick_s=0.001)
    first = np.degrees(src.step())
    for _ in range(200):
        last = np.degrees(src.step())
    assert first == pytest.approx([10.1, 10.1, 0.4, 0.4]) and last == pytest.approx([20.0, 20.0, 40.0, 40.0])


def test_a_touchdown_drives_its_neuron_for_hold_s_and_contact_while_it_lasts():
    inp = SensoryInputs([{"signal": "touchdown_left", "neuron": "B", "current": 100.0, "hold_s": 0.003},
                         {"signal": "contact_right", "neuron": "A", "current": -5.0}], ["A", "B"], 0.001)
    up = _sensors(left=True, right=True)
    down = _sensors(left=False, right=False)
    seq = [inp.currents(s).tolist() for s in (down, up, up, up, up, down)]
    assert [c[1] for c in seq] == [0.0, 100.0, 100.0, 100.0, 0.0, 0.0]
    assert [c[0] for c in seq] == [0.0, -5.0, -5.0, -5.0, -5.0, 0.0]
    assert inp.currents(None).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="signal"):
        SensoryInputs([{"signal": "smell", "neuron": "A"}], ["A"], 0.001)
