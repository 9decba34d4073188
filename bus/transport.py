"""The one transport interface (send a RawFrame, receive with a timeout, close) and its factory.

Shaped like python-can's `BusABC`: `send(frame)`, `recv(timeout_s) -> RawFrame | None`, `close()`
(idempotent, returns within 1 s), a context manager. Subclasses implement `_send`, `_recv`,
`_close`; this base counts, records (optional `record_to` recorder) and stamps arrival times with
`common.clock.now_ns`, so the two implementations cannot differ in those rules.

What a receiver gets is chosen by *topic* (`bus.ids.TOPIC`: "servo/cmd", "servo/state",
"status", plus OTHER_TOPIC for identifiers of unknown function) and robot id: Zenoh turns that
into key expressions, CAN into acceptance filters. `subscribe=None` means every topic of the
robot. Neither transport delivers a process's own sends back to it (CAN: no own messages;
Zenoh: remote-only locality), which is what keeps the bridge free of loops.

Implementations register in bus/transports/ (TRANSPORTS), whose `open_transport(cfg, role)` picks
one by `cfg.transport.kind`; nothing above bus/ needs to know which one is in use.
"""
from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Iterable, Protocol

from bus.ids import MAX_ROBOT_ID, OTHER_TOPIC, TOPIC, Function
from bus.raw import MAX_DLC, MAX_STD_ID, RawFrame
from common.clock import now_ns

if TYPE_CHECKING:
    from common.config import Config, FaultsConfig

ALL_TOPICS: tuple[str, ...] = tuple(dict.fromkeys(TOPIC.values())) + (OTHER_TOPIC,)

# Default subscriptions per role (a role may pass subscribe= explicitly). Unknown roles get all.
ROLE_TOPICS: dict[str, tuple[str, ...] | None] = {
    "controller": ("servo/state", "status", "gait/set"),
    "plant": ("servo/cmd",),
    "supervisor": None,
    "bridge": None,
    "dump": None,
    "record": None,
    "replay": (),
}


class TransportError(RuntimeError):
    """The transport cannot be opened or used (endpoint, interface, closed); the message says what to do."""


class TransportClosed(TransportError):
    """send() on a transport that was closed."""


class FrameSink(Protocol):
    """Anything that takes frames for recording (bus.recording.Recorder)."""

    def write(self, frame: RawFrame, *, is_rx: bool = True) -> None: ...


@dataclass
class Counters:
    """What a transport did; read any time, e.g. for a status frame."""

    sent: int = 0
    received: int = 0
    dropped: int = 0       # arrived but thrown away because the receive queue was full
    wire_errors: int = 0   # not a classic 11-bit CAN frame / undecodable payload
    send_errors: int = 0   # send failed (transmit buffer full, congestion drop reported)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def check_frame(frame: RawFrame) -> None:
    """Raise ValueError unless `frame` is a classic CAN frame (11-bit id, 0..8 bytes)."""
    if not 0 <= frame.can_id <= MAX_STD_ID:
        raise ValueError(f"can_id 0x{frame.can_id:X} must be an 11-bit identifier (0..0x{MAX_STD_ID:X})")
    if len(frame.data) > MAX_DLC:
        raise ValueError(f"frame 0x{frame.can_id:03X} has {len(frame.data)} data bytes: at most {MAX_DLC}")


def functions_of(topics: Iterable[str]) -> list[Function]:
    """Known function codes whose frames travel on any of `topics`."""
    wanted = set(topics)
    return [f for f in Function if TOPIC.get(f, OTHER_TOPIC) in wanted]


def check_topics(topics: Iterable[str] | None) -> tuple[str, ...] | None:
    if topics is None:
        return None
    topics = tuple(topics)
    for t in topics:
        if t not in ALL_TOPICS:
            raise ValueError(f"unknown topic {t!r}; allowed: {', '.join(ALL_TOPICS)}")
    return topics


def check_robot_id(robot_id: int) -> int:
    if not 1 <= robot_id <= MAX_ROBOT_ID:
        raise ValueError(f"robot_id {robot_id} must be in 1..{MAX_ROBOT_ID}")
    return robot_id


class Transport(ABC):
    """Send and receive RawFrames. Thread-safe for one sender thread and one receiver thread."""

    kind: str = "?"

    def __init__(self, record_to: FrameSink | None = None):
        self.counters = Counters()
        self.recorder = record_to
        self._closed = False
        self._close_lock = threading.Lock()
        self._faults: list = []          # bus.faults.FaultInjector per path with faults (inject())
        self._delay = None               # bus.faults.DelayLine of the delayed frames

    # -- public interface -------------------------------------------------------------------
    def send(self, frame: RawFrame) -> None:
        """Put one frame on the bus. Raises ValueError for a frame that cannot be a classic CAN
        frame, TransportClosed after close(), TransportError if the bus itself is unusable."""
        if self._closed:
            raise TransportClosed(f"{self.kind} transport is closed")
        check_frame(frame)
        for injector in self._faults:
            if injector.applies(frame):
                delay_ns = injector.decide(frame)
                if delay_ns is None:
                    return                      # lost on the way
                if delay_ns:
                    self._delay.put(frame, delay_ns)
                    return
                break
        self._send_now(frame)

    def _send_now(self, frame: RawFrame) -> None:
        self._send(frame)
        self.counters.sent += 1
        if self.recorder is not None:
            self.recorder.write(RawFrame(frame.can_id, frame.data, frame.timestamp_ns or now_ns()), is_rx=False)

    def inject(self, faults: "FaultsConfig", command_period_s: float) -> None:
        """Apply the config's faults (bus.faults) to what this transport sends from now on."""
        from bus.faults import PATHS, DelayLine, FaultInjector

        self._faults = [FaultInjector(p, getattr(faults, p), faults.seed, command_period_s)
                        for p in PATHS if getattr(faults, p).active]
        if self._faults and self._delay is None:
            self._delay = DelayLine(self._send_now)

    def faults_report(self) -> dict | None:
        """What the injected faults did, per path (None when none were injected)."""
        if not self._faults:
            return None
        out = {inj.path: inj.counters.as_dict() for inj in self._faults}
        if self._delay is not None:
            out["unsent_at_close"] = self._delay.unsent
        return out

    def recv(self, timeout_s: float | None = None) -> RawFrame | None:
        """Next frame (timestamp_ns = arrival, common.clock.now_ns), or None after `timeout_s`
        (None: wait until a frame arrives or the transport is closed). Never raises for bad
        frames on the wire: they are counted in `counters.wire_errors` and skipped."""
        if self._closed:
            return None
        frame = self._recv(timeout_s)
        if frame is None:
            return None
        self.counters.received += 1
        if self.recorder is not None:
            self.recorder.write(frame, is_rx=True)
        return frame

    def wait_matched(self, can_ids: Iterable[int], timeout_s: float) -> bool:
        """Wait until someone receives frames with these identifiers (Zenoh: a matching
        subscriber exists; CAN: always true). Returns False on timeout."""
        return True

    def announce_clock(self, role: str) -> Any:
        """Tell the other roles which monotonic clock this process stamps with (bus/hosts.py); returns
        a handle to keep alive, or None where the bus carries no announcements (CAN)."""
        return None

    def watch_clocks(self):
        """A bus.hosts.ClockWatcher of the other roles' announcements, or None (no announcements)."""
        return None

    def close(self) -> None:
        """Release the bus; idempotent; returns within about 1 s even if the peer has gone."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        if self._delay is not None:
            self._delay.close()
        self._close()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "Transport":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @classmethod
    def from_config(cls, cfg: "Config", role: str, topics: tuple[str, ...] | None, *, any_robot: bool = False,
                    queue_size: int = 4096, record_to: FrameSink | None = None) -> "Transport":
        """The transport as the config's own section describes it (bus.transports.open_transport)."""
        raise NotImplementedError

    # -- implementation ---------------------------------------------------------------------
    @abstractmethod
    def _send(self, frame: RawFrame) -> None: ...

    @abstractmethod
    def _recv(self, timeout_s: float | None) -> RawFrame | None: ...

    @abstractmethod
    def _close(self) -> None: ...
