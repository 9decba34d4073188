"""Faults injected on the bus by the sender (bus/faults.py): seeded loss, delay and bursts per path."""
from __future__ import annotations

import time

import pytest

from bus.codec import encode, encode_command, encode_feedback
from bus.faults import FaultInjector, merge_faults, parse_fault
from bus.frames import ControllerStatusFrame, ProcessState
from bus.transports import open_transport
from common.config import PathFaults, load_config
from common.errors import UsageError


def _commands(n):
    return [f for k in range(n) for f in encode_command(1, [1500.0] * 4, True, k)]


def test_the_same_seed_loses_the_same_frames_and_another_seed_others():
    frames = _commands(500)
    f = PathFaults(loss=0.2)
    inj_a, inj_b, inj_c = (FaultInjector("cmd", f, seed, 0.02) for seed in (7, 7, 8))
    a, b, c = ([inj.decide(x) for x in frames] for inj in (inj_a, inj_b, inj_c))
    assert a == b and a != c
    lost = sum(x is None for x in a)
    assert 0.15 * len(frames) < lost < 0.25 * len(frames)
    assert inj_b.counters.lost == lost and inj_b.counters.frames == len(frames)


def test_a_burst_loses_every_frame_of_its_window_of_loop_time():
    inj = FaultInjector("cmd", PathFaults(bursts=((1.0, 0.05),)), 0, 0.02)   # commands 50, 51 and 52
    kept = {k for k in range(100) if None not in [inj.decide(f) for f in encode_command(1, [1500.0] * 4, True, k)]}
    assert set(range(100)) - kept == {50, 51, 52}
    assert inj.counters.burst_lost == 3 * 2


def test_only_the_path_topic_is_touched_and_delay_plus_jitter_stays_in_range():
    inj = FaultInjector("fb", PathFaults(delay_ms=5.0, jitter_ms=2.0), 0, 0.02)
    assert not any(inj.applies(f) for f in _commands(3))
    assert not inj.applies(encode(ControllerStatusFrame(1, ProcessState.RUNNING, 0, 0, 0)))
    fb = encode_feedback(1, [0.1] * 4, True, False, 3)
    assert all(inj.applies(f) for f in fb)
    delays = [inj.decide(f) for f in fb * 100]
    assert all(5_000_000 <= d <= 7_000_000 for d in delays) and len(set(delays)) > 10


@pytest.mark.parametrize("spec, overrides", [
    ("loss=0.1", {"faults.cmd.loss": 0.1, "faults.fb.loss": 0.1}),
    ("cmd:delay_ms=5", {"faults.cmd.delay_ms": 5.0}),
    ("fb:jitter_ms=2", {"faults.fb.jitter_ms": 2.0}),
    ("burst=50ms@10s", {"faults.cmd.bursts": [[10.0, 0.05]], "faults.fb.bursts": [[10.0, 0.05]]}),
])
def test_fault_specs_become_config_overrides(spec, overrides):
    assert parse_fault(spec) == overrides
    load_config(overrides=overrides)   # and the config takes them


@pytest.mark.parametrize("spec", ["loss=1.5", "loss=-0.1", "loss=nan", "delay_ms=-1", "noise=3", "burst=50ms",
                                  "burst=x@10s", "cmd:loss", "delay_ms=inf"])
def test_a_bad_fault_spec_is_one_usage_error_naming_what_is_allowed(spec):
    with pytest.raises(UsageError, match="--fault"):
        parse_fault(spec)


def test_bursts_of_one_path_add_up():
    assert merge_faults(["cmd:burst=50ms@1s", "cmd:burst=0.1s@3s"]) == {"faults.cmd.bursts": [[1.0, 0.05], [3.0, 0.1]]}


def test_a_transport_loses_and_delays_what_it_sends_and_says_so():
    cfg = load_config(overrides={"transport.kind": "can", "transport.can.interface": "virtual",
                                 "transport.can.channel": "faults-test", "faults.cmd.loss": 0.5,
                                 "faults.cmd.delay_ms": 20.0, "faults.seed": 3})
    tx, rx = open_transport(cfg, "controller"), open_transport(cfg, "plant")
    try:
        tx.inject(cfg.faults, cfg.controller.command_period_s)
        frames = _commands(100)
        t0 = time.monotonic()
        for f in frames:
            tx.send(f)
        got = []
        while (f := rx.recv(0.5)) is not None:
            got.append((time.monotonic() - t0, f))
        rep = tx.faults_report()
        assert len(got) == len(frames) - rep["cmd"]["lost"] == rep["cmd"]["delayed"]
        assert got[0][0] >= 0.019                  # nothing arrives before its delay
    finally:
        tx.close()
        rx.close()
