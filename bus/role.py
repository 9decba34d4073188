"""A role on the bus: the lifecycle of common.lifecycle plus the configured transport and the clock
announcement, opened in start() and closed in close(), so every bus role does them the same way.

    BusRole(config, record=None)   subclass it; set `name`, implement setup() (after the transport is
                                   open), loop(stop), report(); teardown() runs before the transport closes
        .transport                 the transport cfg.transport.kind names (bus.transports)
        .recorder                  bus.recording.Recorder of every frame sent and received (--record FILE)
        .recorded                  its final counters once close() has completed the file (None before)
        .clock_token               this process's clock announcement (None where the bus has none)
"""
from __future__ import annotations

from bus.transport import Transport, TransportError
from common.config import Config
from common.errors import UsageError
from common.lifecycle import Role


class BusRole(Role):
    subscribe: object = None     # topics (None: the role's default, bus.transport.ROLE_TOPICS)
    any_robot: bool = False      # every robot's frames, not only the config's robot id
    def __init__(self, config: Config, *, record: str | None = None):
        self.config = config
        self.record_path = record
        self.recorder = None
        self.recorded = None
        self.transport: Transport | None = None
        self.clock_token = None

    def start(self) -> None:
        from bus.transports import TRANSPORTS, open_transport

        TRANSPORTS.preflight(self.config.transport.kind, self.config)
        self.recorder = open_recorder(self.record_path)
        kw = {} if self.subscribe is None else {"subscribe": self.subscribe}
        if self.any_robot:
            kw.update(subscribe=None, any_robot=True)
        try:
            self.transport = open_transport(self.config, self.name, record_to=self.recorder, **kw)
        except (TransportError, ValueError) as e:
            raise UsageError(f"--transport {self.config.transport.kind}: {str(e).splitlines()[0]}") from None
        self.transport.inject(self.config.faults, self.config.controller.command_period_s)
        self.clock_token = self.transport.announce_clock(self.name)
        self.setup()

    def setup(self) -> None:
        """Build what needs the open transport."""

    def teardown(self) -> None:
        """Last words on the bus (a STOPPING status), before the transport closes."""

    def close(self) -> None:
        try:
            if self.transport is not None:
                self.teardown()
        finally:
            if self.recorder is not None:   # the file is complete before the transport's own close can stall
                if self.transport is not None:
                    self.transport.recorder = None
                self.recorded = self.recorder.close()
                self.recorder = None
            if self.transport is not None:
                self.transport.close()   # the clock token goes with the session


def open_recorder(path: str | None):
    """A bus.recording.Recorder for --record FILE (the extension picks the format), or None."""
    if path is None:
        return None
    from bus.recording import Recorder, RecordingError

    try:
        return Recorder(path)
    except (RecordingError, ValueError, OSError) as e:
        raise UsageError(f"--record {path!r}: {e}") from None
