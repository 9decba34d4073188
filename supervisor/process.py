"""The supervisor process: every frame of the robot in, timestamped by the transport, into LoopMetrics.

    SupervisorProcess(config, transport, baseline=None, plot_dir=None, report_path=None)
        .run(stop, seconds=None)   receive until stop is set (SIGTERM) or `seconds` of wall time passed;
                                   STATUS_SUPERVISOR once a second
        .finish() -> dict          stop the baseline, build the report, write JSON and plots

Arrival times are the transport's (`RawFrame.timestamp_ns`, bus.clock.now_ns in the receive
callback), so a slow loop here does not inflate the latencies. The baseline (cyclictest) starts
with the first TICK_TIMING frame, so it covers the controller's ticking window, not start-up. The supervisor decodes without
servo limits: a frame with an out-of-range pulse is still seen (the plant is the one that refuses it).
"""
from __future__ import annotations

import threading
import time

from bus.clock import NS_PER_S, now_ns
from bus.codec import Decoder, encode
from bus.frames import ProcessState, SupervisorStatusFrame, TickTimingFrame
from bus.transport import Transport, TransportError
from supervisor.metrics import LoopMetrics

STATUS_PERIOD_S = 1.0
_U32 = 1 << 32


class SupervisorProcess:
    def __init__(self, config, transport: Transport, baseline=None, plot_dir=None, report_path=None):
        self.config = config
        self.transport = transport
        self.baseline = baseline
        self.plot_dir = plot_dir
        self.report_path = report_path or config.supervisor.report
        self.decoder = Decoder(robot_id=config.robot_id)
        c = config.controller
        self.metrics = LoopMetrics(c.tick_hz, c.command_hz, config.supervisor.fall_height_m)
        self.window_ns = (0, 0)

    def _status(self) -> None:
        m = self.metrics
        try:
            self.transport.send(encode(SupervisorStatusFrame(
                self.config.robot_id, ProcessState.RUNNING, min(sum(m.rejected_by_kind.values()), 4095),
                min(m.frames_lost(), 65535), m.frames_received % _U32)))
        except (TransportError, ValueError):
            pass

    def run(self, stop: threading.Event, seconds: float | None = None) -> None:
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
        # what is already queued arrived inside the window: take it
        while (raw := recv(0)) is not None:
            f = decode(raw)
            feed(f) if f is not None else rejected(self.decoder.last_error.kind)
        self.window_ns = (start, now_ns())

    def finish(self) -> dict:
        from supervisor import report as rep

        baseline = self.baseline.stop() if self.baseline is not None else None
        r = self.metrics.report()
        cfg = self.config
        r["window_s"] = (self.window_ns[1] - self.window_ns[0]) / NS_PER_S
        r["config"] = {"mode": cfg.mode, "transport": cfg.transport.kind, "tick_hz": cfg.controller.tick_hz,
                       "command_hz": cfg.controller.command_hz, "robot_id": cfg.robot_id,
                       "fall_height_m": cfg.supervisor.fall_height_m, "plant_root": cfg.plant.root}
        r["transport"] = self.transport.counters.as_dict()
        r["supervisor_cpu_s"] = time.process_time()   # what watching the loop cost this host
        if baseline is not None:
            r["baseline"] = baseline
            p99 = r["tick_lateness_us"].get("p99")
            if baseline.get("available") and p99 is not None and baseline.get("p99_us"):
                r["tick_lateness_p99_vs_cyclictest"] = p99 / baseline["p99_us"]
        if self.plot_dir:
            r["plots"] = rep.write_plots(self.metrics, self.plot_dir, baseline)
        if self.report_path:
            rep.write_json(r, self.report_path)
        return r
