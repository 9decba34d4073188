"""The controller's view of the plant: complete feedback vectors and body states into `Sensors` for the
CPG source, with their age, and the open-loop fallback when feedback stops.

    SensorTracker(servo_names, tick_s, command_s, timeout_s)
        .on_feedback(fb), .on_body(frame), .tick() -> Sensors | None, .record_age(now_ns) (the wall-clock
        age of the feedback at a command), .report()

Ages and the pitch rate are counted in loop time (ticks since arrival; command seqs between body states),
never read from the wall clock, so a lock-step run gets the same sensors every time. A body state older
than the one held (seq) is counted and ignored, as the feedback assembler does with stale feedback; a
malformed frame never gets here (the decoder refuses and counts it).
"""
from __future__ import annotations

from bus.frames import SEQ_MOD, BodyStateFrame, Feedback
from common.stats import Recorder, summary_us
from controller.cpgs import Sensors


def _newer(a: int, b: int) -> int:
    """Seq a minus seq b on the 14-bit wrap (positive: a is newer)."""
    return (a - b + SEQ_MOD // 2) % SEQ_MOD - SEQ_MOD // 2


class SensorTracker:
    def __init__(self, servo_names, tick_s: float, command_s: float, timeout_s: float):
        self.servo_names = tuple(servo_names)
        self.tick_s = tick_s
        self.command_s = command_s
        self.timeout_ticks = max(1, int(round(timeout_s / tick_s)))
        self.feedback: Feedback | None = None
        self.body: BodyStateFrame | None = None
        self.pitch_rate = 0.0
        self.speed = 0.0
        self.ticks_since = 0
        self.body_stale = 0
        self.ticks = 0
        self.open_loop = True          # no feedback yet, or it stopped
        self.fallbacks: list[list] = []   # [start s, length s] of each open-loop period after feedback came
        self._fallback_start = 0
        self.ages = Recorder(1 << 12)  # wall-clock age of the feedback at each command (age_ns)
        self._sensors: Sensors | None = None   # of the feedback held, rebuilt when a new one comes

    def on_feedback(self, fb: Feedback) -> None:
        self.feedback = fb
        self.ticks_since = 0
        self._sensors = None

    def on_body(self, f: BodyStateFrame) -> None:
        b = self.body
        if b is not None:
            d = _newer(f.seq, b.seq)
            if d <= 0:
                self.body_stale += 1
                return
            dt = d * self.command_s
            self.pitch_rate = (f.pitch_deg - b.pitch_deg) * 0.017453292519943295 / dt
            self.speed = (f.x_mm - b.x_mm) / 1000.0 / dt
        self.body = f
        self._sensors = None

    def tick(self) -> Sensors | None:
        """The sensors for this tick, or None (open loop)."""
        self.ticks += 1
        fb = self.feedback
        fresh = fb is not None and self.ticks_since < self.timeout_ticks
        self.ticks_since += 1
        if not fresh:
            if not self.open_loop and fb is not None:
                self.open_loop = True
                self._fallback_start = self.ticks
            return None
        if self.open_loop and self._fallback_start:
            self.fallbacks.append([round(self._fallback_start * self.tick_s, 4),
                                   round((self.ticks - self._fallback_start) * self.tick_s, 4)])
            self._fallback_start = 0
        self.open_loop = False
        s = self._sensors
        if s is None:
            b = self.body
            s = self._sensors = Sensors(
                self.servo_names, fb.angles_rad, fb.contact_left, fb.contact_right,
                0.0 if b is None else b.pitch_deg * 0.017453292519943295, self.pitch_rate,
                0.0 if b is None else b.height_mm / 1000.0, 0.0 if b is None else b.x_mm / 1000.0,
                self.speed, 0.0, fb.seq)
        s.age_s = (self.ticks_since - 1) * self.tick_s
        return s

    def tick_many(self, n: int) -> tuple[bool, Sensors | None]:
        """(True, the sensors of all of the next n ticks) when they are the same for all of them (the feedback
        stays fresh or stays stale throughout), with the state n tick() calls leave; else (False, None) and
        nothing changed."""
        fb = self.feedback
        first = fb is not None and self.ticks_since < self.timeout_ticks
        last = fb is not None and self.ticks_since + n - 1 < self.timeout_ticks
        if first != last:
            return False, None
        s = self.tick()
        self.ticks += n - 1
        self.ticks_since += n - 1
        if s is not None:
            s.age_s = (self.ticks_since - 1) * self.tick_s
        return True, s

    def record_age(self, now_ns: int) -> None:
        if self.feedback is not None and self.feedback.rx_ns:
            self.ages.record_ns(now_ns - self.feedback.rx_ns)

    def report(self) -> dict:
        periods = list(self.fallbacks)
        if self.open_loop and self._fallback_start:
            periods.append([round(self._fallback_start * self.tick_s, 4),
                            round((self.ticks - self._fallback_start) * self.tick_s, 4)])
        return {"feedback_age_us": summary_us(self.ages), "body_stale": self.body_stale,
                "fallbacks": {"count": len(periods), "periods": periods[:200],
                              "open_loop_s": round(sum(p[1] for p in periods), 4)}}
