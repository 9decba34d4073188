"""A command period of ticks in one call (ControllerCore.tick_command -> step_many) is the same arithmetic as
the ticks one by one: the spiking stepper with sensory pathways, the feedback layer, the sensor tracker and
a whole lock-step walk give the same numbers bit for bit."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from common.config import load_config
from controller.cpgs import Sensors
from controller.feedback import FeedbackSource, Reflexes, Startup
from controller.runtime.sensing import SensorTracker
from controller.spiking.params import load_params
from controller.spiking.source import from_params
from controller.spiking.stepper import NetworkStepper
from walk.closedloop import ClosedLoop

FREE = "controller/data/gait_2hz_free.json"
NAMES = ("left_hip", "right_hip", "left_knee", "right_knee")


def _with_pathways(params):
    """The free gait with touchdown pathways that matter: a current into each hip neuron for 5 ms."""
    p = copy.deepcopy(params)
    p.feedback = dict(p.feedback)
    p.feedback["inputs"] = [dict(i, current=(250.0, -180.0)[k % 2], hold_s=0.005)
                            for k, i in enumerate(p.feedback["inputs"])] + [
        {"signal": "pitch_rad", "neuron": p.feedback["inputs"][0]["neuron"], "current": 40.0, "hold_s": 0.02}]
    return p


def _sensors(k: int) -> Sensors | None:
    if k % 5 == 0:
        return None
    return Sensors(NAMES, (0.1, -0.1, 0.3, 0.05), k % 3 != 1, k % 4 == 2, 0.02 * math.sin(k), 0.1 * k % 1.0,
                   0.19, 0.0, 0.2, 0.0, k)


@pytest.mark.parametrize("substeps", [1, 2])
def test_step_many_equals_step_by_step_with_sensory_pathways(substeps):
    params = _with_pathways(load_params(FREE))
    a, b = NetworkStepper(params, substeps=substeps), NetworkStepper(params, substeps=substeps)
    assert any(c for _, _, c, _ in a.inputs.paths)
    moved = 0
    for k in range(120):
        n, sensors = 1 + (7 * k) % 23, _sensors(k)
        for _ in range(n):
            want = a.step(sensors)
        got = b.step_many(n, sensors)
        assert np.array_equal(got, want), k
        assert np.array_equal(a._rate, b._rate) and np.array_equal(a._core._k.Z, b._core._k.Z), k
        assert a.inputs._since == b.inputs._since and a.t_s == b.t_s
        moved += not np.array_equal(a._core._k.Q, NetworkStepper(params, substeps=substeps)._core._k.Q)
    assert moved      # the pathways did drive the network


def test_the_feedback_layer_steps_many_as_one_by_one():
    params = load_params(FREE)
    reflexes = Reflexes({"pitch_kp": 0.8, "pitch_kd": 0.05, "swing_world": 0.5, "place_kd": 20.0})
    startup = Startup(ramp_s=0.05, stand_hip_deg=10.0, preroll_s=0.02)
    a = FeedbackSource(NetworkStepper(params), reflexes, startup, 1e-3)
    b = FeedbackSource(NetworkStepper(params), reflexes, startup, 1e-3)
    for k in range(60):
        n, sensors = 1 + (5 * k) % 17, _sensors(k)
        for _ in range(n):
            want = a.step(sensors)
        assert np.array_equal(b.step_many(n, sensors), want), k
    assert a.ticks == b.ticks


class _OneByOne:
    """A source without step_many: FeedbackSource's preroll goes tick by tick."""

    def __init__(self, inner):
        self.inner, self.joint_names = inner, inner.joint_names

    def step(self, sensors=None):
        return self.inner.step(sensors)


def test_the_preroll_in_one_call_is_the_preroll_tick_by_tick():
    params = _with_pathways(load_params(FREE))
    startup = Startup(preroll_s=0.5)
    a = FeedbackSource(_OneByOne(NetworkStepper(params)), Reflexes(), startup, 1e-3)
    b = FeedbackSource(NetworkStepper(params), Reflexes(), startup, 1e-3)
    assert a.inner.inner.t_s == b.inner.t_s == pytest.approx(0.5)
    assert np.array_equal(a.inner.inner._core._k.Z, b.inner._core._k.Z)
    for k in range(100):
        assert np.array_equal(a.step(_sensors(k)), b.step(_sensors(k))), k


def test_the_sensor_tracker_ticks_many_only_when_the_sensors_cannot_change():
    from bus.frames import Feedback

    def tracker():
        return SensorTracker(NAMES, 1e-3, 0.02, 0.03)

    fb = Feedback(robot_id=1, seq=3, stamp_us=0, angle_deg=(5.0, -5.0, 20.0, 10.0), contact_left=True,
                  contact_right=False, rx_ns=1)
    a, b = tracker(), tracker()
    assert b.tick_many(5) == (True, None)                  # no feedback yet: open loop throughout
    for _ in range(5):
        assert a.tick() is None
    for t in (a, b):
        t.on_feedback(fb)
    ok, s = b.tick_many(20)
    for _ in range(20):
        want = a.tick()
    assert ok and s.seq == want.seq and s.age_s == want.age_s
    assert b.tick_many(20) == (False, None) and b.ticks == a.ticks   # it goes stale 10 ticks in: refused
    for _ in range(20):
        a.tick()
        b.tick()
    assert b.tick_many(30) == (True, None)                # stale throughout
    for _ in range(30):
        a.tick()
    assert (a.ticks, a.ticks_since, a.open_loop, a.report()) == (b.ticks, b.ticks_since, b.open_loop, b.report())


@pytest.mark.parametrize("pathways", [False, True])
def test_a_lock_step_walk_is_the_same_whether_its_ticks_come_one_by_one_or_a_command_at_a_time(pathways):
    cfg = load_config(None, {"plant.root": "planar"})
    params = load_params(FREE)
    params = _with_pathways(params) if pathways else params
    fused = ClosedLoop(cfg, cpg=from_params(params, cfg))
    single = ClosedLoop(cfg, cpg=from_params(params, cfg))
    single.core.tick_command = lambda: _tick_loop(single.core)
    a, b = fused.run(4.0), single.run(4.0)
    assert np.array_equal(a.x_m, b.x_m) and np.array_equal(a.pitch_rad, b.pitch_rad)
    assert a.energy_j == b.energy_j and fused.core.counters.ticks == single.core.counters.ticks
    # the bundled gait walks; strong touchdown currents topple it (at about 2.3 s): both compared throughout
    assert (a.fell, a.distance_m > 1.0) == ((True, False) if pathways else (False, True))


def _tick_loop(core):
    seq = None
    while seq is None:
        seq = core.tick()
    return seq
