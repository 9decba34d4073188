"""The report a person reads (supervisor/report.py): verdict first, then the settings, then the figures; lock step
without the figures that mean nothing there; a partial report says it was interrupted; plots say where they went."""
from __future__ import annotations

import io

import numpy as np

from supervisor.report import fell_at_s, print_table, verdict, write_plots

S = 1_000_000_000


def _rt(**kw) -> dict:
    r = {"distance_m": 4.46, "fell": False, "fell_at_ns": None, "duration_s": 10.0, "ticks": 10_000,
         "missed_ticks": 0, "missed_ticks_timing": 0, "skipped_ticks": 0, "late_commands": 0,
         "deadline_misses": {"ticks": 0, "commands": 0, "total": 0}, "first_rx_ns": 5 * S,
         "tick_lateness_us": {"p50": 1.0, "p99": 20.0, "p99.9": 50.0, "max": 90.0},
         "command_jitter_us": {"p50": 80.0, "p99": 300.0, "max": 400.0},
         "latency_us": {"p50": 300.0, "p99": 900.0, "max": 1500.0},
         "loop_latency_us": {"p50": 1300.0, "p99": 2500.0, "max": 2900.0},
         "frames_sent": 10, "frames_received": 10, "frames_lost": 0, "frames_rejected": 0, "watchdog_events": 0,
         "config": {"mode": "realtime", "transport": "zenoh", "tick_hz": 1000.0, "command_hz": 50.0,
                    "robot_id": 1, "plant_root": "boom"},
         "run": {"seconds": 10.0, "mode": "realtime", "transport": "zenoh", "plant": "mujoco", "root": "boom",
                 "cpg": "ifa", "params": None, "gait": "1.5 Hz, knee lag 45 deg, human joint profile",
                 "endpoints": {"supervisor": "tcp/127.0.0.1:7001"}, "robot_id": 1, "tick_hz": 1000.0,
                 "command_hz": 50.0}}
    r.update(kw)
    return r


def _text(report: dict) -> str:
    buf = io.StringIO()
    print_table(report, file=buf)
    return buf.getvalue()


def test_the_report_opens_with_the_verdict_then_the_settings():
    lines = _text(_rt(plots=["out/latency_histogram.png", "out/tick_lateness.png"])).splitlines()
    assert lines[0] == "walked 4.46 m in 10.0 s, did not fall; real time held: no deadline missed in 10,000 ticks"
    assert lines[1].startswith("gait      1.5 Hz, knee lag 45 deg, human joint profile (cpg ifa; parameter file bundled")
    assert lines[2] == "mode      realtime (1000 Hz ticks, 50 Hz commands), 10 s"
    assert lines[3] == "transport zenoh: supervisor tcp/127.0.0.1:7001" and lines[4].startswith("plant     mujoco")
    assert lines[-2:] == ["wrote out/latency_histogram.png", "wrote out/tick_lateness.png"]


def test_missed_deadlines_are_counted_beside_cyclictest():
    r = _rt(deadline_misses={"total": 12}, missed_ticks_timing=10, skipped_ticks=2,
            baseline={"available": True, "late_over_1ms": 3, "samples": 9_990})
    assert verdict(r) == ("walked 4.46 m in 10.0 s, did not fall; 12 deadlines missed in 10,000 ticks (10 woken "
                          "> 1 period late, 2 never woken, 0 late commands); cyclictest, same window: 3 of 9990 "
                          "wake-ups > 1 ms late")


def test_a_fall_is_in_seconds_after_the_controllers_first_tick():
    r = _rt(fell=True, fell_at_ns=8 * S + 250_000_000, distance_m=0.08,
            roles={"controller": {"report": {"tick0_ns": 7 * S}}})
    assert fell_at_s(r) == 1.25
    assert verdict(r).startswith("fell at 1.25 s (walked 0.08 m in 10.0 s)")
    assert "yes, at 1.25 s" in _text(r)
    assert fell_at_s(_rt()) is None


def test_a_lock_step_fall_is_in_plant_time():
    r = _rt(fell=True, fell_at_ns=40 * S, fell_at_command=123, run={"mode": "lockstep"},
            roles={"controller": {"report": {"tick0_ns": 7 * S}}})
    assert fell_at_s(r) == 123 / 50.0            # the wall clock (33 s here) says nothing in lock step


def test_lock_step_reports_plant_and_wall_time_apart_and_no_deadline_figures():
    r = _rt(duration_s=0.66, ticks=0, config={"mode": "lockstep", "transport": "zenoh", "tick_hz": 1000.0,
                                              "command_hz": 50.0, "robot_id": 1, "plant_root": "boom"},
            roles={"plant": {"report": {"sim_time_s": 5.0}}, "controller": {"report": {"duration_s": 0.5}}})
    r["run"]["mode"] = "lockstep"
    text = _text(r)
    assert text.splitlines()[0] == ("walked 4.46 m in 5.0 s of plant time, did not fall; lock step: 0.50 s of wall "
                                    "time, 10.0x real time; no deadlines to miss")
    assert "plant time (s)" in text and "wall time (s)" in text
    for gone in ("command jitter", "tick lateness", "late commands", "ticks woken", "run time"):
        assert gone not in text, gone


def test_an_interrupted_run_says_so_first():
    r = _rt(interrupted={"after_s": 3.2, "during": "the run", "signal": "SIGINT"})
    assert _text(r).splitlines()[0] == "interrupted after 3.2 s (SIGINT): partial report"
    early = {"interrupted": {"after_s": 1.0, "during": "start-up", "signal": "SIGTERM"}, "run": r["run"]}
    assert _text(early).splitlines() == ["interrupted after 1.0 s (SIGTERM) while the roles started: partial report",
                                         "no supervisor report (it was not running yet)"]


def test_no_body_state_and_no_ticks_are_said_in_words():
    assert verdict(_rt(distance_m=None, ticks=0)) == ("no body state received: nothing says where the robot went; "
                                                      "no tick timing received (is a controller running?)")


class _Metrics:
    tick_period_ns = 1_000_000

    def latency_values_us(self):
        rng = np.random.default_rng(0)
        return {"command": rng.uniform(200, 600, 300), "feedback": rng.uniform(200, 600, 300),
                "loop": rng.uniform(1100, 1500, 150)}

    def tick_series(self):
        t = np.arange(3000, dtype=np.int64) * self.tick_period_ns
        return t, np.where(np.arange(3000) % 100 == 0, 300, 0).astype(np.int64)

    def skipped_ticks(self):
        return 0


def test_plots_label_zero_lateness_as_on_time_and_keep_tick_labels_apart(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    captured = {}
    real_savefig = matplotlib.figure.Figure.savefig

    def keep(fig, path, **kw):
        fig.canvas.draw()
        captured[str(path).rsplit("/", 1)[-1]] = fig
        return real_savefig(fig, path, **kw)

    matplotlib.figure.Figure.savefig = keep
    try:
        paths = write_plots(_Metrics(), tmp_path)
    finally:
        matplotlib.figure.Figure.savefig = real_savefig
    assert [p.rsplit("/", 1)[-1] for p in paths] == ["latency_histogram.png", "tick_lateness.png"]
    hist = captured["latency_histogram.png"].axes[0]
    boxes = [t.get_window_extent() for t in hist.get_xticklabels() if t.get_text() and t.get_visible()]
    boxes = [b for b in boxes if hist.get_window_extent().x0 - 1 <= b.x0 <= hist.get_window_extent().x1 + 1]
    assert len(boxes) >= 2 and not any(a.overlaps(b) for a, b in zip(boxes, boxes[1:])), [t.get_text() for t in hist.get_xticklabels()]
    late = captured["tick_lateness.png"].axes[0]
    assert "points at 0: ticks on time" in late.get_xlabel() and "0 deadlines skipped" in late.get_xlabel()
    assert late.get_ylim()[0] < 0          # ticks on time sit above the axis line, visible
    plt.close("all")
