"""The plant's command watchdog: no valid command frame for timeout_s of plant time -> TRIPPED (safe state).

Pure state machine on plant time, so it behaves the same at any wall-clock speed:

    IDLE     no command yet (the servos are in their power-on safe state)
    OK       the last valid command frame arrived less than timeout_s ago: a complete command, or one group
             frame of a command whose other frames were lost (the sender is alive; a lossy bus must not trip
             the watchdog each time both frames of a few commands in a row are not all there)
    TRIPPED  timeout_s passed without one (checked every physics step, so it trips at last + timeout_s);
             counted in `events`; the next valid complete command re-arms it (OK), a lone frame does not

The caller applies the safe state when `check` reports a trip (Plant.force_safe), and reports `state` and
`events` in STATUS_PLANT. Trip and resume times, and the last frame before each trip, are kept for the
trajectory dump: a sender killed between the two frames of a command leaves a lone frame one period after its
last complete command, and the timeout counts from that frame.
"""
from __future__ import annotations

import math

from bus.frames import WatchdogState

_EPS_S = 1e-9  # float tolerance on plant times that are sums of physics steps


class CommandWatchdog:
    """timeout_s = watchdog_periods command periods (e.g. 3 / 50 Hz = 60 ms)."""

    def __init__(self, timeout_s: float):
        if not (timeout_s > 0 and math.isfinite(timeout_s)):
            raise ValueError(f"timeout_s = {timeout_s!r}: must be a finite time > 0")
        self.timeout_s = float(timeout_s)
        self.state = WatchdogState.IDLE
        self.events = 0
        self.last_command_s = -math.inf
        self.trips_s: list[float] = []      # plant time of each trip
        self.trip_last_frame_s: list[float] = []   # for each trip: the last valid frame (command or lone) before it
        self.resumes_s: list[float] = []    # plant time of each command that re-armed it after a trip

    def command(self, t_s: float) -> bool:
        """A valid command at plant time t_s. Returns True when it resumes from TRIPPED."""
        resumed = self.state == WatchdogState.TRIPPED
        if resumed:
            self.resumes_s.append(t_s)
        self.state = WatchdogState.OK
        self.last_command_s = t_s
        return resumed

    def feed(self, t_s: float) -> None:
        """A valid frame of a command at plant time t_s: keeps an OK watchdog OK; never re-arms a trip."""
        if self.state == WatchdogState.OK and t_s > self.last_command_s:
            self.last_command_s = t_s

    def check(self, t_s: float) -> bool:
        """Plant time is now t_s. Returns True exactly when the watchdog trips now."""
        if self.state == WatchdogState.OK and t_s - self.last_command_s >= self.timeout_s - _EPS_S:
            self.state = WatchdogState.TRIPPED
            self.events += 1
            self.trips_s.append(t_s)
            self.trip_last_frame_s.append(self.last_command_s)
            return True
        return False
