"""`redbot-hil record` as a role: every frame of the robot (or of every robot) into a python-can log.

The transport's recorder (bus.role.BusRole, --record) does the writing: each frame received is
written as it arrives, through bus.recording.Recorder's bounded queue; frames lost to a full queue or
a failed write are counted, and the exit code is 1 when any was lost.
"""
from __future__ import annotations

import logging

from bus.role import BusRole
from common.clock import NS_PER_S, now_ns

log = logging.getLogger(__name__)


class RecordRole(BusRole):
    name = "record"

    def __init__(self, config, path: str, *, all_robots: bool = False, count: int | None = None,
                 seconds: float | None = None):
        super().__init__(config, record=path)
        self.path = path
        self.any_robot = all_robots
        self.count = count
        self.seconds = seconds
        self.frames = 0
        self.lost = None

    def setup(self) -> None:
        log.info("%s -> %s", self.config.transport.kind, self.path)

    def loop(self, stop) -> None:
        end_ns = None if self.seconds is None else now_ns() + int(self.seconds * NS_PER_S)
        recv = self.transport.recv
        while not stop.is_set() and (self.count is None or self.frames < self.count) \
                and (end_ns is None or now_ns() < end_ns):
            if recv(0.1) is not None:
                self.frames += 1

    def close(self) -> None:
        super().close()
        self.lost = self.recorded
        if self.lost is not None and self.lost.lost:
            self.exit_code = 1

    def report(self) -> dict:
        c = self.lost
        return {"file": self.path, "frames": self.frames,
                "written": c.written if c else 0, "dropped": c.dropped if c else 0, "failed": c.failed if c else 0,
                "transport": self.transport.counters.as_dict() if self.transport else None}

    def summary(self, report: dict) -> str:
        return (f"{report['written']} frames written to {self.path}; lost: {report['dropped']} queue full, "
                f"{report['failed']} write errors; transport {report['transport']}")
