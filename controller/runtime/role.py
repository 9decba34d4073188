"""The controller role: the CPG the config names (controller.cpgs), the tick core, live re-configuration
and the real-time or lock-step loop, on the bus (bus.role.BusRole, run by common.lifecycle.run_role).

    ControllerRole(config, seconds=None, spin_us=200, record=None, blend_s=None, reconfig=True, sched_fifo=False)

Start-up, in this order: the CPG is built (an IFA network's numba kernel is loaded on a throwaway copy
first, so it never lands on a deadline; seed B trains its CMACs), the transport opens and the clock is
announced, the re-configuration worker starts and warms up, the GAIT_SET answer publisher is declared;
then READY. The report (docs/controller.md lists its keys) holds the loop's own timing figures, the
core's counters, loop latency, the decoder's and the transport's counters and the CPG's own report.
"""
from __future__ import annotations

import logging
import time
from dataclasses import asdict

from bus.codec import encode
from bus.frames import ProcessState
from bus.ids import Function, make_id
from bus.role import BusRole
from common.clock import NS_PER_S, now_ns
from common.config import Config
from common.errors import UsageError
from common.stats import Recorder, summary_us
from controller.cpgs import CPGS, Cpg
from controller.runtime.core import ControllerCore
from controller.runtime.instrumentation import try_sched_fifo
from controller.runtime.realtime import SPIN_US_DEFAULT

log = logging.getLogger(__name__)


def build_cpg(config: Config) -> Cpg:
    """The CPG source config.controller.cpg names, through its registry entry."""
    CPGS.preflight(config.controller.cpg, config)
    return CPGS.load(config.controller.cpg)(config)


def assemble_source(cpg: Cpg, tick_s: float, blend_s: float | None = None):
    """(the angle source the tick loop steps, the BlendedSource of a live swap or None): the CPG's source,
    cross-faded on a live swap when blend_s is given, then its reflexes and start-up ramp
    (controller.feedback) when it has them."""
    source = blended = cpg.source
    if blend_s is not None:
        from controller.runtime.blend import BlendedSource

        source = blended = BlendedSource(source, cpg.period_s or 1.0, blend_s)
    else:
        blended = None
    reflexes, startup = cpg.reflexes, cpg.startup
    if (reflexes is not None and reflexes.active) or (startup is not None and (startup.ramp_s or startup.preroll_s)):
        from controller.feedback import FeedbackSource, Reflexes, Startup

        source = FeedbackSource(source, reflexes or Reflexes(), startup or Startup(), tick_s)
    return source, blended


class ControllerRole(BusRole):
    name = "controller"

    def __init__(self, config: Config, *, seconds: float | None = None, spin_us: float = SPIN_US_DEFAULT,
                 record: str | None = None, blend_s: float | None = None, reconfig: bool = True,
                 sched_fifo: bool = False, cpg: Cpg | None = None):
        super().__init__(config, record=record)
        self.seconds = seconds
        self.spin_us = spin_us
        self.blend_s = blend_s
        self.want_reconfig = reconfig
        self.want_fifo = sched_fifo or config.controller.sched_fifo
        self.mode = config.mode
        self.cpg = cpg
        self.source = None
        self.core: ControllerCore | None = None
        self.reconf = None
        self.loop_impl = None
        self.sched = {"requested": False, "taken": False}
        self.t_start_ns = self.t_end_ns = 0
        self._cpu_s = 0.0

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        if self.cpg is None:
            self.cpg = build_cpg(self.config)
        live = self.want_reconfig and self.cpg.params is not None
        from controller.runtime.blend import BLEND_S

        self.source, blended = assemble_source(self.cpg, self.config.controller.tick_period_s,
                                               (BLEND_S if self.blend_s is None else self.blend_s) if live else None)
        super().start()
        c = self.config.controller
        try:
            self.core = ControllerCore(self.source, self.cpg.servo_map, self.cpg.servos, self.config.robot_id,
                                       c.ticks_per_command, self.transport.send, c.tick_period_ns,
                                       feedback_timeout_s=c.feedback_timeout_s,
                                       command_repeat=c.command_repeat if self.mode == "realtime" else 1)
        except (ValueError, KeyError) as e:   # a joint mapped to a servo the config lacks
            raise UsageError(str(e).splitlines()[0]) from None
        if live:
            from controller.runtime.reconfigurator import Reconfigurator

            self.reconf = Reconfigurator(self.cpg.params, blended, self.config.robot_id,
                                         lambda f: self.transport.send(encode(f)), start=False)
            self.reconf.start(cancel=lambda: bool(self.stop))
            self.core.on_gait_set = self.reconf.on_gait_set
            # declare the answers' publisher now: its first send on a tick would declare it there
            self.transport.wait_matched([make_id(Function.GAIT_SET, self.config.robot_id)], 0.0)
        if self.mode == "lockstep":
            from controller.runtime.lockstep import LockstepLoop

            self.loop_impl = LockstepLoop(self.core, self.transport, c, reconf=self.reconf, seconds=self.seconds)
        else:
            from controller.runtime.realtime import RealtimeLoop

            self.loop_impl = RealtimeLoop(self.core, self.transport, c, reconf=self.reconf, seconds=self.seconds,
                                          spin_us=self.spin_us)
        if self.want_fifo:
            self.sched = try_sched_fifo()
            log.info("SCHED_FIFO %s", f"taken, priority {self.sched['priority']}" if self.sched["taken"]
                     else f"not taken: {self.sched.get('error')}")
        ins = getattr(self.loop_impl, "instruments", None)
        if ins is not None:
            ins.gc_start()      # a full collection and a freeze now, not after READY

    def loop(self, stop) -> None:
        ins = getattr(self.loop_impl, "instruments", None)
        self.t_start_ns = now_ns()
        cpu0 = time.process_time()
        try:
            self.loop_impl.run(stop)
        finally:
            self.t_end_ns = now_ns()
            self._cpu_s = time.process_time() - cpu0
            if ins is not None:
                ins.gc_stop()

    def teardown(self) -> None:
        if self.core is not None:
            self.core.state = ProcessState.STOPPING
            self.core.send_status()     # the supervisor sees the controller stop, not just go silent

    def close(self) -> None:
        try:
            if self.reconf is not None:
                self.reconf.close()
        finally:
            super().close()

    # -- report -------------------------------------------------------------------------------------
    def report(self) -> dict:
        core, c = self.core, self.config.controller
        if core is None:
            return {"mode": self.mode}
        loop = Recorder(len(core.loop_latency_ns) + 1)
        loop.record_many_ns(core.loop_latency_ns)
        ins = getattr(self.loop_impl, "instruments", None)
        watch = getattr(self.loop_impl, "watch", None)
        return {
            "mode": self.mode, "duration_s": (self.t_end_ns - self.t_start_ns) / NS_PER_S,
            "cpu_s": round(self._cpu_s, 3), "tick_hz": c.tick_hz, "command_hz": c.command_hz,
            "spin_us": self.spin_us, "command_repeat": core.command_repeat, **asdict(core.counters),
            **self.loop_impl.report(),
            "missed_stalls_dropped": core.stalls_dropped,
            "gc": ins.gc_report() if ins is not None else None,
            "loop_latency_us": summary_us(loop), **core.sensing.report(),
            "faults": self.transport.faults_report(),
            "loop_lost": watch.lost if watch else 0, "loop_resumed": watch.resumed if watch else 0,
            "last_feedback_seq": None if core.last_feedback is None else core.last_feedback.seq,
            "decoder": dict(core.decoder.counters), "assembler": dict(core.assembler.counters),
            "transport": self.transport.counters.as_dict(), "sched_fifo": self.sched,
            "reconfig": None if self.reconf is None else {"worker_ready": self.reconf.worker_ready,
                                                          **self.reconf.report()},
            "cpg": self.cpg.report(),
        }

    def summary(self, report: dict) -> str:
        return (f"stopped: {report.get('ticks', 0)} ticks, {report.get('commands', 0)} commands, "
                f"{report.get('missed_ticks', 0)} missed, {report.get('feedback', 0)} feedback")
