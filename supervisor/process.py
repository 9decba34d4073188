"""The supervisor role: every frame of the robot in, timestamped by the transport, into LoopMetrics.

    SupervisorRole(config, seconds=None, baseline=False, baseline_priority=None, plot_dir=None, record=None)
        a bus role (bus.role.BusRole): run by common.lifecycle.run_role
        .loop(stop)                receive until stop is set (SIGTERM) or `seconds` of wall time passed;
                                   STATUS_SUPERVISOR once a second; then what is queued, bounded
        .report() -> dict          stop the baseline, build the report, write the plots
    apply_latency_validity(report, validity)   null (with a reason) every latency figure whose
                                   sender's clock is not the supervisor's (bus.hosts.latency_validity)

Clocks (bus/hosts.py): the transport's clock watcher (Zenoh: every role announces its clock) or None
(CAN: no announcements, the figures are "assumed: CAN, single host"). A one-way or loop figure
whose sender runs on another clock (host or time namespace) is null in the report, its reason in
`latency_na`; `latency_valid` says per figure, `latency_clock` in words.

Stop: after stop is set, the frames already queued are taken for at most DRAIN_MAX_S and
DRAIN_MAX_FRAMES, so a stream that keeps coming (faster than this loop on a loaded host) cannot keep
the supervisor from ending after SIGTERM.

Arrival times are the transport's (`RawFrame.timestamp_ns`, common.clock.now_ns in the receive
callback), so a slow loop here does not inflate the latencies. The baseline (cyclictest) starts
with the first TICK_TIMING frame, so it covers the controller's ticking window, not start-up. The supervisor decodes without
servo limits: a frame with an out-of-range pulse is still seen (the plant is the one that refuses it).
"""
from __future__ import annotations

import time

from bus.codec import Decoder, encode
from bus.frames import ProcessState, SupervisorStatusFrame, TickTimingFrame
from bus.role import BusRole
from bus.transport import TransportError
from common.clock import NS_PER_S, now_ns
from supervisor.metrics import LoopMetrics

STATUS_PERIOD_S = 1.0
_U32 = 1 << 32
DRAIN_MAX_S = 0.5           # after stop: take what is queued for at most this long ...
DRAIN_MAX_FRAMES = 8192     # ... and at most this many frames (the Zenoh receive queue holds 4096)
# report key -> the latency_validity() figures it needs; who stamps each figure
LATENCY_FIGURES = {"command_latency_us": ("command_latency",), "feedback_latency_us": ("feedback_latency",),
                   "latency_us": ("command_latency", "feedback_latency"), "loop_latency_us": ("loop_latency",)}
_STAMPED_BY = {"command_latency": "controller", "feedback_latency": "plant", "loop_latency": "controller"}
_WHY = {"different-clock": "runs on another clock (host or time namespace) than the supervisor",
        "unknown": "did not announce its clock (bus.hosts), so its stamps are not known to be comparable"}


def apply_latency_validity(report: dict, validity: dict) -> dict:
    """Set latency_clock, latency_clocks, latency_valid and latency_na; null the figures not valid."""
    report["latency_clock"] = validity["latency_clock"]
    report["latency_clocks"] = {"controller": validity["controller"], "plant": validity["plant"]}
    report["latency_valid"], report["latency_na"] = {}, {}
    for key, needs in LATENCY_FIGURES.items():
        senders = dict.fromkeys(_STAMPED_BY[n] for n in needs if not validity["valid"][n])
        report["latency_valid"][key] = not senders
        if senders:
            report[key] = None
            report["latency_na"][key] = "; ".join(f"{r} {_WHY.get(validity[r], validity[r])}" for r in senders)
    return report


class SupervisorRole(BusRole):
    name = "supervisor"

    def __init__(self, config, *, seconds: float | None = None, baseline: bool = False,
                 baseline_priority: int | None = None, plot_dir: str | None = None, record: str | None = None):
        super().__init__(config, record=record)
        self.seconds = seconds
        self.plot_dir = plot_dir
        self.baseline = None
        if baseline or config.supervisor.baseline:
            from supervisor.baseline import Cyclictest

            self.baseline = Cyclictest(interval_us=round(config.controller.tick_period_s * 1e6),
                                       priority=baseline_priority)
        self.clocks = None
        self.decoder = Decoder(robot_id=config.robot_id)
        self.metrics = LoopMetrics(config.controller, config.supervisor)
        self.window_ns = (0, 0)

    def setup(self) -> None:
        self.clocks = self.transport.watch_clocks()   # None on CAN: "assumed: CAN, single host"

    def _status(self) -> None:
        m = self.metrics
        try:
            self.transport.send(encode(SupervisorStatusFrame(
                self.config.robot_id, ProcessState.RUNNING, min(sum(m.rejected_by_kind.values()), 4095),
                min(m.frames_lost(), 65535), m.frames_received % _U32)))
        except (TransportError, ValueError):
            pass

    def loop(self, stop) -> None:
        seconds = self.seconds
        start = now_ns()
        base = self.baseline
        if base is not None:
            base.prepare()
        end = None if seconds is None else start + int(seconds * NS_PER_S)
        next_status = start
        recv, decode, feed, rejected = self.transport.recv, self.decoder.decode, self.metrics.feed, self.metrics.rejected
        while not stop.is_set():
            raw = recv(0.05)
            if raw is not None:
                f = decode(raw)
                if f is None:
                    rejected(self.decoder.last_error.kind)
                else:
                    feed(f)
                    if base is not None and base.proc is None and isinstance(f, TickTimingFrame):
                        base.start()   # the window: from the controller's first ticks to the end
            t = now_ns()
            if t >= next_status:
                self._status()
                next_status = t + int(STATUS_PERIOD_S * NS_PER_S)
            if end is not None and t >= end:
                break
        # what is already queued arrived inside the window: take it, bounded (frames may keep coming)
        drain_end = now_ns() + int(DRAIN_MAX_S * NS_PER_S)
        for i in range(DRAIN_MAX_FRAMES):
            if i % 64 == 63 and now_ns() >= drain_end:
                break
            raw = recv(0)
            if raw is None:
                break
            f = decode(raw)
            feed(f) if f is not None else rejected(self.decoder.last_error.kind)
        self.window_ns = (start, now_ns())

    def latency_validity(self) -> dict:
        from bus import hosts

        if self.clocks is None:
            return hosts.assumed_single_host(self.transport.kind)
        return hosts.latency_validity(hosts.clock_id(), self.clocks.clocks())

    def summary(self, report: dict) -> str:
        return (f"stopped: {report.get('frames_received', 0)} frames, {report.get('frames_lost', 0)} lost, "
                f"{report.get('window_s', 0):.1f} s")

    def report(self) -> dict:
        from supervisor import report as rep

        baseline = self.baseline.stop() if self.baseline is not None else None
        r = self.metrics.report()
        cfg = self.config
        r["window_s"] = (self.window_ns[1] - self.window_ns[0]) / NS_PER_S
        r["config"] = {"mode": cfg.mode, "transport": cfg.transport.kind, "tick_hz": cfg.controller.tick_hz,
                       "command_hz": cfg.controller.command_hz, "robot_id": cfg.robot_id,
                       "fall_height_m": cfg.supervisor.fall_height_m,
                       "fall_pitch_deg": cfg.supervisor.fall_pitch_deg, "plant_root": cfg.plant.root}
        r["transport"] = self.transport.counters.as_dict()
        r["supervisor_cpu_s"] = time.process_time()   # what watching the loop cost this host
        apply_latency_validity(r, self.latency_validity())
        if baseline is not None:
            r["baseline"] = baseline
            p99 = r["tick_lateness_us"].get("p99")
            if baseline.get("available") and p99 is not None and baseline.get("p99_us"):
                r["tick_lateness_p99_vs_cyclictest"] = p99 / baseline["p99_us"]
        if self.plot_dir:
            r["plots"] = rep.write_plots(self.metrics, self.plot_dir, baseline, valid=r["latency_valid"])
        return r
