"""The controller's lock-step loop: one command period of ticks, one command, then wait for the plant.

Step ticks_per_command ticks, send command k, wait (wall clock) for the plant's whole answer to k (its feedback
and BODY_STATE: ControllerCore.answered; a plant that has sent no BODY_STATE by BODY_GRACE_S after its first
feedback is taken to send none), resending k after each controller.lockstep_resend_s without it (counted);
no deadlines and no TICK_TIMING. `seconds` is plant time (commands x command period), so a run is
deterministic and as fast as the bus allows.
"""
from __future__ import annotations

from common.clock import NS_PER_S, now_ns
from controller.runtime.core import ControllerCore

STATUS_PERIOD_S = 0.1       # STATUS_CONTROLLER at 10 Hz of wall time
BODY_GRACE_S = 0.1          # BODY_STATE follows its feedback at once; none this long after: the plant sends none


class LockstepLoop:
    def __init__(self, core: ControllerCore, transport, timing, *, reconf=None, seconds: float | None = None):
        self.core, self.transport, self.reconf = core, transport, reconf
        self.n_commands = None if seconds is None else int(round(seconds * NS_PER_S / timing.command_period_ns))
        self.resend_ns = int(timing.lockstep_resend_s * NS_PER_S)
        self.bodies: bool | None = None     # does the plant send BODY_STATE? (None: not known yet)
        self._fb_at_ns: int | None = None   # when this command's feedback was seen complete

    def _answered(self, seq: int) -> bool:
        core = self.core
        if not core.feedback_answers(seq):
            return False
        if self._fb_at_ns is None:
            self._fb_at_ns = now_ns()
        if core.sensing.body is not None:
            self.bodies = True
        if self.bodies is False:
            return True
        if core.answered(seq):
            return True
        if self.bodies is None and now_ns() - self._fb_at_ns >= BODY_GRACE_S * NS_PER_S:
            self.bodies = False     # feedback only (a plant of another make): go on without the body
            return True
        return False

    def run(self, stop) -> None:
        core, reconf, tr = self.core, self.reconf, self.transport
        status_ns = int(STATUS_PERIOD_S * NS_PER_S)
        next_status = now_ns()
        timeout_ns = self.resend_ns
        while not stop:
            seq = core.tick_command()
            sent = now_ns()
            self._fb_at_ns = None
            while not self._answered(seq) and not stop:
                raw = tr.recv(0.01 if core.feedback_answers(seq) else 0.05)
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
            if self.n_commands is not None and core.counters.commands >= self.n_commands:
                break

    def report(self) -> dict:
        return dict.fromkeys(("tick_lateness_us", "wakeup_lateness_us", "wakeups_late_1ms", "ticks_caught_up",
                              "deadlines_dropped", "tick0_ns", "missed_stalls"))
