"""The controller process: the tick loop of controller.runtime.core on the bus, in real time or lock step (notes/LOOP.md).

Real time: `common.clock.Deadlines(1 / tick_hz)`; every tick: record the lateness (TICK_TIMING every
4 ticks), step the network (a command on the last tick of each command period), drain received
frames with recv(0) (never blocks a tick), poll the re-configuration worker; STATUS_CONTROLLER at
10 Hz. A stall of more than STALL_PERIODS periods skips the deadlines already past (each counted
missed, with its lateness in TICK_TIMING) instead of running a burst of late ticks and commands, but
steps the network through them without I/O (up to MAX_CATCH_UP_S): measured on this loaded host, skipping without the catch-up lost
~15 % of the network's time and the plant walked at 1.85 Hz with 2.0 Hz params. The plant may disappear and come back (kill -9
and restart): the loop keeps ticking and sending, and the report counts the feedback gaps.

Lock step: step ticks_per_command ticks, send command k, wait (wall clock) for the feedback
answering k, resending k after each 1 s without it (counted); no deadlines, no TICK_TIMING.
`--seconds` is then plant time (commands x command period).

Wake-up: `Deadlines` sleeps until `spin_us` before the deadline, then busy-waits. Measured on
this host (2 cores shared with other jobs, load ~3-5, 1 kHz, controller alone, 8 s per run, two
runs each; `bench/bench_reconfig.py --spin`):

    spin_us   lateness p50 / p90 (us)   p99 (us)      missed ticks / 8 s   CPU (core fraction)
    0         92-93 / 147-148           2364-4101     583-809              0.16
    50        54 / 99-114               3122-3717     626-886              0.19
    200       0 / 0                     2340-2995     424-725              0.24-0.26

So the spin removes time.sleep's overshoot (p50 92 us -> 0, p90 147 us -> 0) for ~8 % of a core;
the tail (p99, misses) is preemption by other processes, which no spin fixes (SCHED_FIFO or an
idle machine does). Default 200 us. The tail is the host's: a bare Python 1 kHz loop on
Deadlines, SCHED_FIFO priority 50, alone, stalls 9-11 times > 10 ms in 5 s here (max 81 ms; CPU
pressure "some" 25-35 %), so SCHED_FIFO, which this container grants, only halves the missed ticks
with the plant running (1514 -> 928 in 10 s); the GIL switch interval (5 ms vs 0.2 ms) changed
nothing measurable.

SCHED_FIFO (controller.sched_fifo or --sched-fifo): requested with os.sched_setscheduler; the
report says whether it took (it needs CAP_SYS_NICE / an rtprio limit). gc.freeze() after start-up
keeps the long-lived objects out of the cyclic collector's passes.

stdout: `READY controller` once the transport is open and the network loaded, then (at exit) one
JSON line with the run's figures (`report()`): `tick_lateness_us` over every tick (catch-up ticks
included, as TICK_TIMING), and cyclictest's like-for-like measure (controller.runtime.core.WakeupStats):
`wakeup_lateness_us` {count, p50, p90, p99, p99.9, max} over wake-ups only, `wakeups_late_1ms`,
`ticks_caught_up` (due before the previous wake-up, run without sleeping: the periods cyclictest
skips; wake-ups + ticks_caught_up == ticks) and `deadlines_dropped` (never run, beyond
MAX_CATCH_UP_S); None in lock step. When ticks were missed: `missed_stalls` [[start s after the first
deadline, missed ticks, max lateness us], ...] (controller.runtime.core ControllerCore.stalls; `tick0_ns` is that
first deadline on common.clock, so a bench can place them beside a request's time); `slow_work` [[s, tick,
drain, poll, status us], ...] for the ticks whose own work took more than half a period (a miss with no
slow tick before it was a late wake-up: preemption or the GIL, not our work); `gc` {collections per
generation during the loop, slow: [[s, generation, us]] for passes > 200 us}. Bad input: one line on
stderr, exit code 2.
Clock: announced on a Zenoh transport (bus/hosts.py) so the supervisor knows which latencies compare;
its own loop latency here is always valid. Exit: a Zenoh session still closing 3 s after the report
does not hold the process (bus.cli._exit_if_sessions_hang).
"""
from __future__ import annotations

import gc
import json
import os
import signal
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from common.clock import NS_PER_S, Deadlines, now_ns
from bus.codec import encode
from controller.runtime.core import ControllerCore, WakeupStats, status_every_ticks, ticks_per_command

# Wake-up spin before each deadline (measured, module docstring): p50 lateness 92 us -> 0 for ~8 % of a core.
SPIN_US_DEFAULT = 200.0
STALL_PERIODS = 10          # later than this: skip the missed deadlines instead of running them late
MAX_CATCH_UP_S = 1.0        # ... but step the network through at most this much of them (no I/O)
LOCKSTEP_TIMEOUT_S = 1.0    # resend a command whose feedback has not come in this long
FIFO_PRIORITY = 50
MAX_DRAIN = 256             # frames taken per tick at most (the rest wait for the next tick)
LOOP_LOST_PERIODS = 10      # no feedback for this many command periods: the loop counts as lost
MAX_SLOW = 500              # slow ticks kept in the report


class Stop:
    """Set by SIGTERM/SIGINT; the loops check it every tick."""

    def __init__(self):
        self.event = threading.Event()

    def install(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: self.event.set())

    def __bool__(self) -> bool:
        return self.event.is_set()


def try_sched_fifo(priority: int = FIFO_PRIORITY) -> dict:
    """Ask for SCHED_FIFO; {'requested': True, 'taken': bool, 'priority'|'error': ...}."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as e:
        return {"requested": True, "taken": False, "error": getattr(e, "strerror", None) or str(e)}
    taken = os.sched_getscheduler(0) == os.SCHED_FIFO
    return {"requested": True, "taken": taken, "priority": priority}


class LatencyHistogram:
    """Exact 1 us histogram up to max_us (larger values in the last bin, the max kept exactly)."""

    def __init__(self, max_us: int = 100_000):
        self.counts = np.zeros(max_us + 1, dtype=np.int64)
        self.n = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        us = ns // 1000
        self.counts[0 if us < 0 else min(us, self.counts.size - 1)] += 1
        self.n += 1
        if ns > self.max_ns:
            self.max_ns = ns

    def summary(self) -> dict:
        if self.n == 0:
            return {"n": 0}
        cum = np.cumsum(self.counts)
        q = {f"p{p:g}": int(np.searchsorted(cum, p / 100.0 * self.n)) for p in (50, 90, 99, 99.9)}
        return {"n": self.n, **q, "max": self.max_ns // 1000}


class ControllerProcess:
    """Owns the transport, the core, the re-configuration and the loop; run() returns the exit code."""

    def __init__(self, cfg, params, *, seconds: float | None = None, spin_us: float = SPIN_US_DEFAULT,
                 record: str | None = None, blend_s: float | None = None, reconfig: bool = True, out=None,
                 source=None, servo_map: dict | None = None, servos=None):
        """params: the IFA network; or source (e.g. controller.matsuoka.source.MatsuokaSource) with its servo_map
        and servos (default cfg.servos), then params is unused and there is no live re-configuration."""
        from bus.transport import open_transport
        from controller.runtime.reconfig import BLEND_S, BlendedSource, Reconfigurator, period_of
        from controller.spiking.stepper import NetworkStepper

        self.cfg = cfg
        self.out = out or sys.stdout
        self.seconds = seconds
        self.spin_us = spin_us
        self.mode = cfg.mode
        c = cfg.controller
        self.tick_hz, self.command_hz = c.tick_hz, c.command_hz
        self.tpc = ticks_per_command(c.tick_hz, c.command_hz)
        self.period_s = 1.0 / c.tick_hz
        if source is None:
            # Warm-up on a throwaway copy: the first step loads/compiles the numba kernel (~0.25 s),
            # which must not land on the first real-time deadline.
            NetworkStepper(params, dt_s=self.period_s).step()
            stepper = NetworkStepper(params, dt_s=self.period_s)
            self.source = BlendedSource(stepper, period_of(params), BLEND_S if blend_s is None else blend_s)
            servo_map = params.servo_map
        else:
            self.source, reconfig = source, False
        self.recorder = None
        if record:
            from bus.recording import Recorder

            self.recorder = Recorder(record)
        self.transport = open_transport(cfg, "controller", record_to=self.recorder)
        from bus import hosts

        self.clock_token = hosts.announce_on(self.transport, cfg.robot_id, "controller")  # None on CAN
        self.core = ControllerCore(self.source, servo_map, cfg.servos if servos is None else servos, cfg.robot_id,
                                   self.tpc,
                                   self.transport.send, self.period_s)
        self.stop = Stop()
        self.stop.install()         # from here SIGTERM/SIGINT end the process cleanly (also during start-up)
        self.reconf = Reconfigurator(params, self.source, cfg.robot_id, lambda f: self.transport.send(encode(f)),
                                     start=False) if reconfig else None
        if self.reconf is not None:
            self.reconf.start(cancel=lambda: bool(self.stop))
            self.core.on_gait_set = self.reconf.on_gait_set
            from bus.ids import Function, make_id

            # declare the answers' publisher now: its first send on a tick would declare it there
            self.transport.wait_matched([make_id(Function.GAIT_SET, cfg.robot_id)], 0.0)
        self.lateness = LatencyHistogram()
        self.wakeups = WakeupStats()    # cyclictest's measure: one lateness per wake-up, catch-up ticks apart
        self.sched = {"requested": False, "taken": False}
        self.loop_lost = 0          # times the feedback stopped for LOOP_LOST_PERIODS command periods
        self.loop_resumed = 0       # times it came back after that
        self._lost = False
        self._lost_at_ns = 0
        self.t_start_ns = 0
        self.t_end_ns = 0
        self.tick0_ns = None        # first deadline (common.clock ns) of the real-time loop
        self.slow_work: list[list] = []   # ticks whose own work took > half a period: [t s, tick, drain, poll, status us]
        self.gc_slow: list[list] = []     # collections > 200 us: [t s, generation, us]

    # -- the loops ------------------------------------------------------------------------------
    def _drain(self) -> None:
        recv, on_raw = self.transport.recv, self.core.on_raw
        for _ in range(MAX_DRAIN):
            raw = recv(0)
            if raw is None:
                return
            on_raw(raw)

    def _watch_loop(self, t_ns: int) -> None:
        fb_ns = self.core.last_feedback_ns
        if self._lost:
            if fb_ns > self._lost_at_ns:
                self._lost = False
                self.loop_resumed += 1
        elif fb_ns and t_ns - fb_ns > LOOP_LOST_PERIODS * NS_PER_S / self.command_hz:
            self._lost = True
            self._lost_at_ns = t_ns
            self.loop_lost += 1

    def _catch_up(self, dl: Deadlines, max_ticks: int) -> None:
        """After a stall: the deadlines already past are stepped at once without I/O (up to max_ticks,
        the rest only counted), each with its lateness, so TICK_TIMING still covers every tick."""
        first = dl.deadline_ns
        lost = dl.skip_missed()
        n = min(lost, max_ticks)
        t = now_ns()
        core, hist, period = self.core, self.lateness, dl.period_ns
        for j in range(n):
            late = t - (first + j * period)
            core.record_lateness(late)
            hist.add(late)
        core.catch_up(n)
        core.count_missed(lost - n)
        self.wakeups.add_caught_up(n, lost - n)

    def run_realtime(self) -> None:
        core, reconf = self.core, self.reconf
        dl = Deadlines(self.period_s, spin_s=self.spin_us * 1e-6)
        self.tick0_ns = dl.start_ns
        stall_ns = STALL_PERIODS * dl.period_ns
        max_catch_up = int(MAX_CATCH_UP_S / self.period_s)
        status_every = status_every_ticks(self.tick_hz)
        next_status = status_every
        end_ns = None if self.seconds is None else dl.start_ns + int(self.seconds * NS_PER_S)
        hist, wait = self.lateness, self.wakeups.wait
        slow_ns, slow = dl.period_ns // 2, self.slow_work
        while not self.stop:
            late = wait(dl)
            core.record_lateness(late)
            hist.add(late)
            t1 = now_ns()
            core.tick()
            if late > stall_ns:
                self._catch_up(dl, max_catch_up)
            t2 = now_ns()
            self._drain()
            t3 = now_ns()
            if reconf is not None:
                reconf.poll()
            t4 = t5 = now_ns()
            stop = False
            if core.counters.ticks >= next_status:
                next_status = core.counters.ticks + status_every
                core.send_status()
                t5 = now_ns()
                self._watch_loop(t5)
                stop = end_ns is not None and t5 >= end_ns
            elif end_ns is not None and core.counters.ticks % 64 == 0:
                stop = now_ns() >= end_ns
            if t5 - t1 > slow_ns and len(slow) < MAX_SLOW:
                slow.append([round((t1 - dl.start_ns) / NS_PER_S, 4), (t2 - t1) // 1000, (t3 - t2) // 1000,
                             (t4 - t3) // 1000, (t5 - t4) // 1000])
            if stop:
                break

    def run_lockstep(self) -> None:
        core, reconf, tr = self.core, self.reconf, self.transport
        n_commands = None if self.seconds is None else int(round(self.seconds * self.command_hz))
        status_ns = int(NS_PER_S / 10)
        next_status = now_ns()
        timeout_ns = int(LOCKSTEP_TIMEOUT_S * NS_PER_S)
        while not self.stop:
            seq = None
            while seq is None:
                seq = core.tick()
            sent = now_ns()
            while not core.feedback_answers(seq) and not self.stop:
                raw = tr.recv(0.05)
                if raw is not None:
                    core.on_raw(raw)
                    continue
                if now_ns() - sent >= timeout_ns:
                    core.resend()
                    sent = now_ns()
            if reconf is not None:
                reconf.poll()
            t = now_ns()
            if t >= next_status:
                core.send_status()
                next_status = t + status_ns
            if n_commands is not None and core.counters.commands >= n_commands:
                break

    def run(self, sched_fifo: bool = False) -> int:
        if sched_fifo:
            self.sched = try_sched_fifo()
            print(f"controller: SCHED_FIFO {'taken, priority ' + str(FIFO_PRIORITY) if self.sched['taken'] else 'not taken: ' + str(self.sched.get('error'))}",
                  file=sys.stderr, flush=True)
        gc.collect()
        gc.freeze()
        self._gc0 = [g["collections"] for g in gc.get_stats()]
        gc.callbacks.append(self._gc_timer)
        print("READY controller", file=self.out, flush=True)
        self.t_start_ns = now_ns()
        self._cpu0 = time.process_time()
        try:
            if self.mode == "lockstep":
                self.run_lockstep()
            else:
                self.run_realtime()
        finally:
            self.t_end_ns = now_ns()
            self._cpu_s = time.process_time() - self._cpu0
            self.close()
        print(json.dumps(self.report()), file=self.out, flush=True)
        from bus.cli import _exit_if_sessions_hang   # a session still closing does not hold the exit

        _exit_if_sessions_hang(0)
        return 0

    def _gc_timer(self, phase: str, info: dict) -> None:
        """gc.callbacks hook: keep the collections that took > 200 us (time since the first deadline, generation, us)."""
        if phase == "start":
            self._gc_t = now_ns()
        elif len(self.gc_slow) < MAX_SLOW and (d := now_ns() - getattr(self, "_gc_t", 0)) > 200_000:
            t0 = self.tick0_ns or self.t_start_ns
            self.gc_slow.append([round((self._gc_t - t0) / NS_PER_S, 4), info.get("generation"), d // 1000])

    def close(self) -> None:
        from bus.frames import ProcessState

        self.core.state = ProcessState.STOPPING
        self.core.send_status()     # the supervisor sees the controller stop, not just go silent
        if self.reconf is not None:
            self.reconf.close()
        self.transport.close()
        if self.recorder is not None:
            self.recorder.close()

    def report(self) -> dict:
        c = self.core.counters
        lat_loop = self.core.loop_latency_ns
        loop = {}
        if lat_loop:
            a = np.asarray(lat_loop) / 1000.0
            loop = {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
                    "max": float(a.max())}
        return {
            "role": "controller", "mode": self.mode, "duration_s": (self.t_end_ns - self.t_start_ns) / NS_PER_S,
            "cpu_s": round(getattr(self, "_cpu_s", 0.0), 3),
            "tick_hz": self.tick_hz, "command_hz": self.command_hz, "spin_us": self.spin_us, **asdict(c),
            "tick_lateness_us": self.lateness.summary() if self.mode == "realtime" else None,
            **(self.wakeups.report() if self.mode == "realtime" else
               dict.fromkeys(("wakeup_lateness_us", "wakeups_late_1ms", "ticks_caught_up", "deadlines_dropped"))),
            "tick0_ns": self.tick0_ns,
            "missed_stalls": self.core.stalls_report() if self.mode == "realtime" else None,
            "missed_stalls_dropped": self.core.stalls_dropped,
            "slow_work": self.slow_work,
            "gc": {"collections": [g["collections"] - g0 for g, g0 in zip(gc.get_stats(), getattr(self, "_gc0", (0, 0, 0)))],
                   "slow": self.gc_slow},
            "loop_latency_us": loop, "loop_lost": self.loop_lost, "loop_resumed": self.loop_resumed,
            "last_feedback_seq": None if self.core.last_feedback is None else self.core.last_feedback.seq,
            "decoder": dict(self.core.decoder.counters), "assembler": dict(self.core.assembler.counters),
            "transport": self.transport.counters.as_dict(), "sched_fifo": self.sched,
            "reconfig": None if self.reconf is None else {"worker_ready": self.reconf.worker_ready,
                                                          **self.reconf.report()},
            "cpg": self.source.report() if hasattr(self.source, "report") else {"cpg": "ifa"},
        }


def resolve_params_path(cfg, cli_path: str | None) -> Path:
    from controller.spiking.params import bundled_params_path

    if cli_path:
        return Path(cli_path)
    if cfg.controller.params:
        return Path(cfg.controller.params)
    return bundled_params_path()
