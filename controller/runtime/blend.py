"""The live swap of one network for another without a jump in the servo commands.

`BlendedSource` is the controller's angle source while a network may be swapped: the phase mark is the
left hip angle rising through the middle of its last cycle's range (`RisingCrossing`). An offered
network waits at its own mark; on the tick the running network passes its mark both are at the same
phase, and from the next tick both are stepped and the joint angles cross-faded, (1 - w) old + w new,
w a raised cosine over blend_s; then the new network runs alone (tests/test_reconfig.py checks that no
per-command change across the swap exceeds what either network does alone).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

BLEND_S = 0.3               # cross-fade length (tests/test_reconfig.py)


class RisingCrossing:
    """True on the tick a joint angle rises through the middle of its last cycle's range (the phase mark).

    The middle and a hysteresis of a quarter of the range come from the previous cycle (min and max
    between two marks); the first `learn_ticks` only learn them, and a cycle without a mark for
    2 * learn_ticks (the range came from a start-up transient) is learnt again. The same rule on both networks
    marks the same phase of their cycles, whatever their periods and profile shifts.
    """

    def __init__(self, joint: int, learn_ticks: int):
        self.joint = joint
        self.learn_ticks = max(1, learn_ticks)
        self.n = 0
        self.mid = self.hyst = None
        self.lo = math.inf
        self.hi = -math.inf
        self.armed = False
        self._since = 0

    def update(self, angles) -> bool:
        a = float(angles[self.joint])
        self.n += 1
        self._since += 1
        self.lo, self.hi = min(self.lo, a), max(self.hi, a)
        if self.mid is None or self._since >= 2 * self.learn_ticks:
            if self._since >= self.learn_ticks:
                self._new_cycle()
            return False
        if a < self.mid - self.hyst:
            self.armed = True
        elif self.armed and a >= self.mid:
            self._new_cycle()
            return True
        return False

    def _new_cycle(self) -> None:
        self.mid, self.hyst = 0.5 * (self.lo + self.hi), 0.25 * (self.hi - self.lo)
        self.lo, self.hi, self.armed, self._since = math.inf, -math.inf, False, 0


def mark_joint(joint_names) -> int:
    """The joint whose phase is matched: the left hip when there is one."""
    names = list(joint_names)
    return names.index("left_hip") if "left_hip" in names else 0



class BlendedSource:
    """The controller's angle source: one network, or two cross-faded while a new one is swapped in."""

    def __init__(self, stepper, period_s: float, blend_s: float = BLEND_S):
        self.current = stepper
        self.joint_names = list(stepper.joint_names)
        self.blend_s = blend_s
        self.dt_s = stepper.tick_s     # one controller tick
        self._mark = RisingCrossing(mark_joint(self.joint_names), int(round(period_s / self.dt_s)))
        self._offer = None        # (stepper, period_s, tag) waiting for the phase-matched tick
        self._next = None         # (stepper, period_s, tag) being faded in
        self._k = 0
        self._n = max(1, int(round(blend_s / self.dt_s)))
        self.ticks = 0
        self.swaps: list[dict] = []   # {tag, offered_tick, blend_start_tick, done_tick}
        self.on_swapped: Callable[[object], None] | None = None
        self._offered_tick = 0

    @property
    def busy(self) -> bool:
        return self._offer is not None or self._next is not None

    def offer(self, stepper, period_s: float, tag=None) -> None:
        """Swap `stepper` in (it must sit just after its phase mark); replaces an earlier offer."""
        if list(stepper.joint_names) != self.joint_names:
            raise ValueError(f"new network drives joints {stepper.joint_names}, not {self.joint_names}")
        self._offer = (stepper, period_s, tag)
        self._offered_tick = self.ticks

    def step(self, sensors=None) -> np.ndarray:
        self.ticks += 1
        old = self.current.step(sensors)
        mark = self._mark.update(old)
        if self._next is not None:
            new_st, period_s, tag = self._next
            new = new_st.step(sensors)
            self._k += 1
            w = 0.5 - 0.5 * math.cos(math.pi * self._k / self._n)
            out = (1.0 - w) * old + w * new
            if self._k >= self._n:
                self.current = new_st
                self._mark = RisingCrossing(self._mark.joint, int(round(period_s / self.dt_s)))
                self._next = None
                self.swaps[-1]["done_tick"] = self.ticks
                if self.on_swapped is not None:
                    self.on_swapped(tag)
            return out
        if mark and self._offer is not None:
            self._next, self._offer, self._k = self._offer, None, 0
            self.swaps.append({"tag": self._next[2], "offered_tick": self._offered_tick,
                               "blend_start_tick": self.ticks + 1, "done_tick": None})
        return old
