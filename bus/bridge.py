"""CAN <-> Zenoh bridge for one robot id: a frame is copied, byte for byte, both ways.

Why it cannot loop or duplicate: the CAN side never receives its own sends
(receive_own_messages=False) and the Zenoh side never receives its own puts (REMOTE-only
locality), so a frame copied from CAN to Zenoh is not seen again by the CAN->Zenoh direction,
and vice versa. Both sides filter on the robot id, so one bridge per robot and CAN bus; two
bridges between the same CAN bus and the same Zenoh network would copy each other's frames
(do not run two).

Each direction runs in its own thread, so a slow Zenoh peer never delays CAN reception; the
counters say what was copied and what failed.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import asdict, dataclass

from bus.transport import Transport, TransportError
from common.errors import UsageError
from common.lifecycle import Role

log = logging.getLogger(__name__)

_POLL_S = 0.1


@dataclass
class BridgeCounters:
    can_to_zenoh: int = 0
    zenoh_to_can: int = 0
    can_to_zenoh_errors: int = 0
    zenoh_to_can_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class Bridge:
    """Copies frames between a CAN transport and a Zenoh transport (both opened with subscribe=None)."""

    def __init__(self, can_side: Transport, zenoh_side: Transport):
        self.can_side = can_side
        self.zenoh_side = zenoh_side
        self.counters = BridgeCounters()
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._copy, args=(can_side, zenoh_side, "can_to_zenoh"), name="bridge:can->zenoh", daemon=True),
            threading.Thread(target=self._copy, args=(zenoh_side, can_side, "zenoh_to_can"), name="bridge:zenoh->can", daemon=True),
        ]
        self.error: str | None = None

    def start(self) -> "Bridge":
        for t in self._threads:
            t.start()
        return self

    def _copy(self, src: Transport, dst: Transport, name: str) -> None:
        while not self._stop.is_set():
            try:
                frame = src.recv(_POLL_S)
            except TransportError as e:  # e.g. the CAN interface went down
                self.error = str(e)
                self._stop.set()
                return
            if frame is None:
                continue
            try:
                dst.send(frame)
                setattr(self.counters, name, getattr(self.counters, name) + 1)
            except (TransportError, ValueError):
                setattr(self.counters, name + "_errors", getattr(self.counters, name + "_errors") + 1)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until stop() or a fatal transport error; True if stopped."""
        return self._stop.wait(timeout_s)

    def stop(self) -> None:
        """Stop both directions (returns within about 0.2 s); the transports stay open."""
        self._stop.set()
        for t in self._threads:
            if t.is_alive() and t is not threading.current_thread():
                t.join(timeout=1.0)

    def __enter__(self) -> "Bridge":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class BridgeRole(Role):
    """`redbot-hil bridge`: the Bridge between the config's CAN channel and its Zenoh session, as a role."""

    name = "bridge"

    def __init__(self, config):
        self.config = config
        self.can_side = self.zenoh_side = self.clock_token = None
        self.bridge: Bridge | None = None

    def start(self) -> None:
        from bus.transports import open_transport

        try:
            self.can_side = open_transport(self.config, "bridge", kind="can", subscribe=None)
            self.zenoh_side = open_transport(self.config, "bridge", kind="zenoh", subscribe=None)
        except (TransportError, ValueError) as e:
            raise UsageError(str(e).splitlines()[0]) from None
        self.clock_token = self.zenoh_side.announce_clock("bridge")
        c, z = self.config.transport.can, self.config.transport.zenoh
        log.info("robot %d: %s %s <-> zenoh %s listen=%s connect=%s (redbot/%d/**)", self.config.robot_id,
                 c.interface, c.channel, z.mode, list(z.listen), list(z.connect), self.config.robot_id)

    def loop(self, stop) -> None:
        self.bridge = Bridge(self.can_side, self.zenoh_side).start()
        try:
            while not stop.is_set() and not self.bridge.wait(0.2):
                pass
        finally:
            self.bridge.stop()
        if self.bridge.error:
            log.error("stopped: %s", self.bridge.error)
            self.exit_code = 1

    def close(self) -> None:
        for side in (self.can_side, self.zenoh_side):
            if side is not None:
                side.close()

    def report(self) -> dict:
        return {"copied": self.bridge.counters.as_dict() if self.bridge else None,
                "can": self.can_side.counters.as_dict() if self.can_side else None,
                "zenoh": self.zenoh_side.counters.as_dict() if self.zenoh_side else None,
                "error": self.bridge.error if self.bridge else None}

    def summary(self, report: dict) -> str:
        return f"{report['copied']}; can {report['can']}; zenoh {report['zenoh']}"
