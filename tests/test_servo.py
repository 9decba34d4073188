"""Hobby-servo model: calibration, rejection, PWM frame, speed limit, dead band, delay, timeout and resume."""
from __future__ import annotations

import math

import numpy as np
import pytest

from common.config import ServoCalibration
from plant.servo import ACTIVE, HOLD, LIMP, ServoArray, ServoParams

CALS = (
    ServoCalibration(name="a", centre_us=1500, us_per_deg=10, sign=1),
    ServoCalibration(name="b", centre_us=1450, us_per_deg=12.5, sign=-1, min_us=800, max_us=2100),
)
FAST = dict(speed_rad_s=1e6, delay_s=0.0, deadband_us=0.0)  # isolate one effect at a time
DT = 0.001


def run(sv: ServoArray, t0: float, t1: float, measured=None) -> tuple[np.ndarray, np.ndarray]:
    """Step the servos at 1 ms from t0 to t1 (exclusive); returns the last (set-point, powered)."""
    measured = np.zeros(sv.n) if measured is None else measured
    out = None
    for k in range(round(t0 / DT), round(t1 / DT)):
        sp, pw = sv.step(DT, k * DT, measured)
        out = (sp.copy(), pw.copy())
    return out


def test_calibration_inverse_round_trips_each_servo() -> None:
    sv = ServoArray(CALS)
    angles = np.radians([23.0, -31.0])
    pulses = sv.cal.pulse_us(np.degrees(angles))
    assert pulses == pytest.approx([1500 + 230, 1450 + 12.5 * 31])  # sign -1 flips servo b
    assert sv.cal.angle_rad(pulses) == pytest.approx(angles)


def test_pulse_sets_target_through_calibration() -> None:
    sv = ServoArray(CALS, ServoParams(**FAST))
    sv.apply(np.array([1600.0, 1575.0]), now_s=0.0)
    sp, powered = run(sv, 0.0, 0.005)
    assert np.degrees(sp) == pytest.approx([10.0, -10.0])
    assert powered.all()
    assert list(sv.status) == [ACTIVE, ACTIVE]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 699.0, 2301.0, -1500.0])
def test_bad_pulse_rejected_counted_never_applied(bad: float) -> None:
    sv = ServoArray(CALS, ServoParams(**FAST))
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.0)
    run(sv, 0.0, 0.01)
    accepted = sv.apply(np.array([bad, 1575.0]), now_s=0.01)
    assert list(accepted) == [False, True]
    assert list(sv.rejected) == [1, 0]
    sp, _ = run(sv, 0.01, 0.05)
    assert math.degrees(sp[0]) == pytest.approx(10.0)  # still the last good pulse
    assert math.degrees(sp[1]) == pytest.approx(-10.0)  # the good one in the same command is applied


def test_limits_are_per_servo_calibration() -> None:
    sv = ServoArray(CALS, ServoParams(**FAST))
    accepted = sv.apply(np.array([2200.0, 2200.0]), now_s=0.0)  # inside a's range, above b's max_us 2100
    assert list(accepted) == [True, False]
    assert list(sv.rejected) == [0, 1]


def test_disabled_servo_gets_no_pulse_and_is_not_a_rejection() -> None:
    sv = ServoArray(CALS, ServoParams(**FAST))
    accepted = sv.apply(np.array([1600.0, 1575.0]), now_s=0.0, enabled=np.array([True, False]))
    assert list(accepted) == [True, False]
    assert list(sv.rejected) == [0, 0]
    run(sv, 0.0, 0.005)
    assert list(sv.status) == [ACTIVE, LIMP]


def test_wrong_shape_is_a_clear_error() -> None:
    sv = ServoArray(CALS)
    with pytest.raises(ValueError, match="pulses_us"):
        sv.apply(np.array([1500.0]), now_s=0.0)


def test_pulse_takes_effect_at_next_pwm_frame_boundary() -> None:
    sv = ServoArray(CALS, ServoParams(pwm_hz=50.0, **FAST))
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.003)  # mid-frame: next boundary is 0.020
    sp, _ = run(sv, 0.0, 0.020)
    assert sp[0] == 0.0
    sp, _ = run(sv, 0.020, 0.021)
    assert math.degrees(sp[0]) == pytest.approx(10.0)


def test_faster_pwm_frame_latches_sooner() -> None:
    sv = ServoArray(CALS, ServoParams(pwm_hz=333.0, **FAST))
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.001)
    assert sv.next_frame_s(0.001) == pytest.approx(1 / 333.0)
    sp, _ = run(sv, 0.0, 0.004)  # steps at 0..3 ms: the boundary at 3.003 ms is not reached yet
    assert sp[0] == 0.0
    sp, _ = run(sv, 0.004, 0.005)
    assert math.degrees(sp[0]) == pytest.approx(10.0)


def test_latest_pulse_in_a_frame_wins() -> None:
    sv = ServoArray(CALS, ServoParams(**FAST))
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.001)
    sv.apply(np.array([1700.0, 1450.0]), now_s=0.002)
    sp, _ = run(sv, 0.0, 0.021)
    assert math.degrees(sp[0]) == pytest.approx(20.0)


def test_speed_limit_on_set_point() -> None:
    sv = ServoArray(CALS, ServoParams(speed_rad_s=6.0, delay_s=0.0, deadband_us=0.0, timeout_s=10.0))
    sv.apply(np.array([1500.0 + 10 * 60, 1450.0]), now_s=0.0)  # +60 deg
    sp, _ = run(sv, 0.0, 0.100)  # 100 steps of 1 ms at 6 rad/s
    assert sp[0] == pytest.approx(0.6)
    sp, _ = run(sv, 0.100, 0.300)
    assert sp[0] == pytest.approx(math.radians(60.0))  # reached, no overshoot


def test_dead_band_ignores_small_changes_only() -> None:
    sv = ServoArray(CALS, ServoParams(speed_rad_s=1e6, delay_s=0.0, deadband_us=4.0))
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.0)
    run(sv, 0.0, 0.01)
    sv.apply(np.array([1603.0, 1450.0]), now_s=0.02)  # 3 us: inside the dead band
    sp, _ = run(sv, 0.01, 0.03)
    assert math.degrees(sp[0]) == pytest.approx(10.0)
    sv.apply(np.array([1605.0, 1450.0]), now_s=0.04)  # 5 us from the pulse in effect: moves
    sp, _ = run(sv, 0.03, 0.05)
    assert math.degrees(sp[0]) == pytest.approx(10.5)


def test_transport_delay_pushes_pulse_to_a_later_frame() -> None:
    sv = ServoArray(CALS, ServoParams(speed_rad_s=1e6, deadband_us=0.0, delay_s=0.005))
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.018)  # arrives at the generator at 0.023 -> frame at 0.040
    sp, _ = run(sv, 0.0, 0.040)
    assert sp[0] == 0.0
    sp, _ = run(sv, 0.040, 0.041)
    assert math.degrees(sp[0]) == pytest.approx(10.0)


def test_before_first_pulse_servo_is_in_safe_state() -> None:
    assert list(ServoArray(CALS, ServoParams(safe_state="limp")).status) == [LIMP, LIMP]
    assert list(ServoArray(CALS, ServoParams(safe_state="hold")).status) == [HOLD, HOLD]


def _feed(sv: ServoArray, t0: float, t1: float, pulses: np.ndarray) -> None:
    for k in range(round(t0 * 50), round(t1 * 50)):
        sv.apply(pulses, now_s=k / 50)
        run(sv, k / 50, (k + 1) / 50)


def test_limp_after_timeout_then_resume_on_next_valid_pulse() -> None:
    sv = ServoArray(CALS, ServoParams(timeout_s=0.06, safe_state="limp", **FAST))
    _feed(sv, 0.0, 0.2, np.array([1600.0, 1450.0]))
    assert list(sv.status) == [ACTIVE, ACTIVE]
    # pulses stop after the frame at 0.18: still powered up to 0.18 + 0.06, limp after
    run(sv, 0.2, 0.240)
    assert list(sv.status) == [ACTIVE, ACTIVE]
    measured = np.array([0.3, -0.2])
    sp, powered = run(sv, 0.240, 0.260, measured)
    assert list(sv.status) == [LIMP, LIMP] and not powered.any()
    assert list(sv.timeouts) == [1, 1]
    assert sp == pytest.approx(measured)  # an unpowered servo's set-point follows the joint
    # a bad pulse does not revive it
    sv.apply(np.array([np.nan, 9999.0]), now_s=0.26)
    run(sv, 0.26, 0.30, measured)
    assert list(sv.status) == [LIMP, LIMP]
    # the next valid pulse does, from where the joint is (speed-limited from the measured angle)
    sv.params = ServoParams(timeout_s=0.06, safe_state="limp", speed_rad_s=6.0, delay_s=0.0, deadband_us=0.0)
    sv.apply(np.array([1600.0, 1450.0]), now_s=0.30)
    sp, powered = run(sv, 0.30, 0.301, measured)
    assert list(sv.status) == [ACTIVE, ACTIVE] and powered.all()
    assert sp[0] == pytest.approx(0.3 - 6.0 * DT)  # from 0.3 rad towards 10 deg = 0.1745 rad


def test_hold_after_timeout_keeps_last_target_powered() -> None:
    sv = ServoArray(CALS, ServoParams(timeout_s=0.06, safe_state="hold", **FAST))
    _feed(sv, 0.0, 0.2, np.array([1600.0, 1575.0]))
    sp, powered = run(sv, 0.2, 0.5, np.array([0.3, -0.2]))
    assert list(sv.status) == [HOLD, HOLD] and powered.all()
    assert np.degrees(sp) == pytest.approx([10.0, -10.0])
    assert list(sv.timeouts) == [1, 1]
    _feed(sv, 0.5, 0.54, np.array([1700.0, 1575.0]))
    assert list(sv.status) == [ACTIVE, ACTIVE]
    assert math.degrees(sv.setpoint_rad[0]) == pytest.approx(20.0)


def test_full_queue_drops_oldest_and_counts() -> None:
    sv = ServoArray(CALS, ServoParams(queue_len=2, delay_s=0.5, speed_rad_s=1e6, deadband_us=0.0, timeout_s=10.0))
    for i, p in enumerate((1510.0, 1520.0, 1530.0)):
        sv.apply(np.array([p, 1450.0]), now_s=0.001 * i)
    assert sv.queue_dropped == 1
    sp, _ = run(sv, 0.0, 0.6)
    assert math.degrees(sp[0]) == pytest.approx(3.0)


@pytest.mark.parametrize("field,value", [("pwm_hz", 400.0), ("speed_rad_s", 0.0), ("timeout_s", 0.0), ("safe_state", "off")])
def test_bad_parameter_names_the_field(field: str, value) -> None:
    with pytest.raises(ValueError, match=field):
        ServoParams(**{field: value})


def test_force_safe_limp_overrides_hold_until_next_valid_pulse() -> None:
    sv = ServoArray(CALS, ServoParams(timeout_s=0.06, safe_state="hold", **FAST))
    _feed(sv, 0.0, 0.1, np.array([1600.0, 1575.0]))
    assert list(sv.status) == [ACTIVE, ACTIVE]
    sv.force_safe(limp=True)
    measured = np.array([0.05, 0.02])
    sp, powered = run(sv, 0.1, 0.101, measured)
    assert list(sv.status) == [LIMP, LIMP] and not powered.any()
    assert sp == pytest.approx(measured)
    _feed(sv, 0.12, 0.16, np.array([1600.0, 1575.0]))
    assert list(sv.status) == [ACTIVE, ACTIVE]
    sv.force_safe(limp=False)  # watchdog: the configured safe state (hold)
    sp, powered = run(sv, 0.16, 0.161, measured)
    assert list(sv.status) == [HOLD, HOLD] and powered.all()
    assert np.degrees(sp) == pytest.approx([10.0, -10.0])


def test_enabled_mask_of_wrong_shape_is_a_clear_error() -> None:
    sv = ServoArray(CALS)
    with pytest.raises(ValueError, match="enabled"):
        sv.apply(np.array([1500.0, 1500.0]), now_s=0.0, enabled=np.array([True]))
