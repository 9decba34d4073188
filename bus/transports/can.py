"""python-can implementation of bus.transport.Transport: SocketCAN (vcan0, can0) or `virtual`.

Receivers select frames with acceptance filters derived from bus.ids (exact identifiers of the
wanted topics' functions for this robot, or the robot-id nibble for "everything of this robot"),
so on SocketCAN the kernel drops the rest. Own sends are never received back
(receive_own_messages=False), like a Zenoh REMOTE subscriber. Error frames, remote frames,
extended or CAN FD frames are counted as wire errors and skipped: the project speaks classic
11-bit frames only. python-can's `virtual` interface joins buses of the same channel name inside
one process (for tests without a kernel CAN stack).

Arrival times are python-can's receive stamps (the kernel's for socketcan) moved onto
common.clock, so a frame read late from the socket still carries the time it arrived.
A missing or down interface gives CanInterfaceError naming the channel and the command that
creates it; recv(None) wakes at least every 0.1 s so close() from another thread is prompt.
"""
from __future__ import annotations

import errno
import time
from pathlib import Path
from typing import Iterable

import can

from bus.ids import ROBOT_ID_BITS, make_id
from bus.raw import MAX_DLC, MAX_STD_ID, RawFrame
from bus.transport import FrameSink, Transport, TransportError, check_robot_id, check_topics, functions_of
from common.clock import now_ns
from common.errors import UsageError

INTERFACES = ("socketcan", "virtual")
_POLL_S = 0.1
_ROBOT_MASK = (1 << ROBOT_ID_BITS) - 1
# Matches only an extended frame with id 0: used for send-only transports (receive nothing of ours).
_NOTHING = [{"can_id": 0, "can_mask": 0x1FFFFFFF, "extended": True}]


class CanInterfaceError(TransportError):
    """The CAN interface is missing, down, or this kernel has no CAN support."""


def _hint(channel: str) -> str:
    kind = "vcan" if channel.startswith("vcan") else "can"
    if kind == "vcan":
        return f"on Linux: ip link add dev {channel} type vcan && ip link set up {channel}"
    return f"on Linux: ip link set {channel} up type can bitrate 500000"


def can_filters(robot_id: int, topics: Iterable[str] | None, any_robot: bool = False) -> list[dict] | None:
    """python-can acceptance filters for a receiver of `topics` (None: all) of one robot (or any)."""
    if topics is not None:
        topics = tuple(topics)
        if not topics:
            return list(_NOTHING)
        fns = functions_of(topics)
        if any_robot:
            return [{"can_id": int(f) << ROBOT_ID_BITS, "can_mask": MAX_STD_ID & ~_ROBOT_MASK, "extended": False} for f in fns] or list(_NOTHING)
        return [{"can_id": make_id(f, robot_id), "can_mask": MAX_STD_ID, "extended": False} for f in fns] or list(_NOTHING)
    if any_robot:
        return [{"can_id": 0, "can_mask": 0, "extended": False}]
    return [{"can_id": robot_id, "can_mask": _ROBOT_MASK, "extended": False}]


def _error_for(channel: str, e: OSError) -> CanInterfaceError:
    code = getattr(e, "errno", None) or getattr(e, "error_code", None)
    if code == errno.ENODEV:
        return CanInterfaceError(f"CAN channel {channel!r}: no such CAN interface; {_hint(channel)}")
    if code == errno.ENETDOWN:
        return CanInterfaceError(f"CAN channel {channel!r}: interface is down; on Linux: ip link set up {channel}")
    if code in (errno.EAFNOSUPPORT, errno.EPROTONOSUPPORT):
        return CanInterfaceError(
            f"CAN channel {channel!r}: this kernel has no SocketCAN support (no such CAN interface); "
            f"on Linux: modprobe vcan, then {_hint(channel).removeprefix('on Linux: ')}"
        )
    return CanInterfaceError(f"CAN channel {channel!r}: {e}; {_hint(channel)}")


def _arrival_ns(msg: can.Message) -> int:
    """When the frame reached the bus, on common.clock: python-can stamps wall-clock time (the kernel's
    for socketcan); its age is subtracted from now_ns, so a frame read late keeps its arrival time."""
    t = now_ns()
    age_s = time.time() - (msg.timestamp or 0.0)
    return t - int(age_s * 1e9) if 0.0 <= age_s < 60.0 else t


class CanTransport(Transport):
    """RawFrames over a python-can bus (socketcan or virtual)."""

    kind = "can"

    def __init__(
        self,
        robot_id: int,
        *,
        channel: str = "vcan0",
        interface: str = "socketcan",
        subscribe: Iterable[str] | None = None,
        any_robot: bool = False,
        record_to: FrameSink | None = None,
    ):
        super().__init__(record_to)
        if interface not in INTERFACES:
            raise TransportError(f"CAN interface {interface!r}: allowed: {', '.join(INTERFACES)}")
        self.robot_id = check_robot_id(robot_id)
        self.topics = check_topics(subscribe)
        self.channel = channel
        self._last_rx_ns = 0
        self.interface = interface
        self.filters = can_filters(self.robot_id, self.topics, any_robot)
        try:
            self.bus = can.Bus(interface=interface, channel=channel, can_filters=self.filters, receive_own_messages=False)
        except (OSError, can.CanError) as e:
            raise _error_for(channel, e) from None

    def _send(self, frame: RawFrame) -> None:
        msg = can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=False, dlc=len(frame.data))
        try:
            self.bus.send(msg)
        except can.CanOperationError as e:
            self.counters.send_errors += 1
            if e.error_code in (errno.ENETDOWN, errno.ENODEV, errno.ENXIO):
                raise _error_for(self.channel, e) from None
            raise TransportError(f"CAN channel {self.channel!r}: send of 0x{frame.can_id:03X} failed: {e}") from None

    def _recv(self, timeout_s: float | None) -> RawFrame | None:
        deadline = None if timeout_s is None else now_ns() + int(max(timeout_s, 0.0) * 1e9)
        while not self._closed:
            wait_s = _POLL_S if deadline is None else min(_POLL_S, max(0.0, (deadline - now_ns()) / 1e9))
            try:
                msg = self.bus.recv(wait_s)
            except can.CanOperationError as e:
                if self._closed:
                    return None
                raise _error_for(self.channel, e) from None
            except (OSError, ValueError):  # socket closed under us by close()
                return None
            if msg is not None:
                # frames of one socket arrive in order: the wall-to-monotonic conversion (two clock
                # reads) may jitter by microseconds, so arrival stamps are kept non-decreasing
                t = max(_arrival_ns(msg), self._last_rx_ns)
                self._last_rx_ns = t
                if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd \
                        or msg.dlc > MAX_DLC or msg.arbitration_id > MAX_STD_ID:
                    self.counters.wire_errors += 1
                else:
                    return RawFrame(msg.arbitration_id, bytes(msg.data), t)
            if deadline is not None and now_ns() >= deadline:
                return None
        return None

    @classmethod
    def from_config(cls, cfg, role, topics, *, any_robot=False, queue_size=4096, record_to=None) -> "CanTransport":
        c = cfg.transport.can
        return cls(robot_id=cfg.robot_id, channel=c.channel, interface=c.interface, subscribe=topics,
                   any_robot=any_robot, record_to=record_to)

    def _close(self) -> None:
        try:
            self.bus.shutdown()
        except (OSError, can.CanError):
            pass


def preflight(cfg) -> None:
    """A role process needs a real CAN channel: python-can's 'virtual' bus reaches only its own process."""
    c = cfg.transport.can
    if c.interface == "virtual":
        raise UsageError("--transport can: python-can's 'virtual' interface is in-process only; "
                         "separate processes need transport.can.interface = socketcan")
    if not Path(f"/sys/class/net/{c.channel}").exists():
        raise UsageError(f"--transport can: CAN channel {c.channel!r} does not exist on this host "
                         f"(no vcan/can interface; see docs/vcan.md)")
