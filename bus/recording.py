"""Record frames to python-can log files and play them back onto any transport.

The file format follows the extension through python-can's writers and readers (`.log` =
candump -L, `.blf` = Vector BLF, also `.asc`, `.csv`, `.trc`). Timestamps in the file are the
frames' own (common.clock, CLOCK_MONOTONIC seconds; BLF keeps them relative to its first frame).

`Recorder` is what any role feeds frames to (`open_transport(..., record_to=Recorder(path))`
records every frame sent and received): `write()` never blocks the caller; a writer thread
drains a bounded queue. Nothing is lost silently: frames that found the queue full are counted
in `dropped`, frames the writer failed to write in `failed`.

`replay()` sends a log's frames with their original spacing (absolute deadlines on common.clock,
so errors do not accumulate) or back to back (`fast=True`).
"""
from __future__ import annotations

import atexit
import queue
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterable

import can

from bus.raw import MAX_DLC, MAX_STD_ID, RawFrame
from bus.transport import Transport
from common.clock import NS_PER_S, now_ns

WRITE_FORMATS = (".log", ".blf", ".asc", ".csv", ".trc")
_SPIN_NS = 200_000  # busy-wait the last 0.2 ms before a replay deadline (time.sleep overshoots)


class RecordingError(ValueError):
    """A log file that cannot be written or read (unknown extension, missing file, bad content)."""


def _check_suffix(path: Path) -> None:
    if path.suffix.lower() not in WRITE_FORMATS:
        raise RecordingError(f"log file {str(path)!r}: unknown extension {path.suffix!r}; allowed: {', '.join(WRITE_FORMATS)}")


def to_message(frame: RawFrame, *, is_rx: bool = True, channel: str | None = None) -> can.Message:
    return can.Message(timestamp=frame.timestamp_ns / NS_PER_S, arbitration_id=frame.can_id, is_extended_id=False,
                       data=frame.data, dlc=len(frame.data), is_rx=is_rx, channel=channel)


@dataclass
class RecorderCounters:
    written: int = 0
    dropped: int = 0  # write() found the queue full
    failed: int = 0   # the writer raised for this frame

    @property
    def lost(self) -> int:
        return self.dropped + self.failed


class Recorder:
    """Non-blocking frame recorder into one python-can log file (format from the extension)."""

    def __init__(self, path: str | Path, *, channel: str = "can0", queue_size: int = 100_000):
        self.path = Path(path)
        _check_suffix(self.path)
        self.channel = channel
        self.counters = RecorderCounters()
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        try:
            self._writer = can.Logger(self.path)
        except OSError as e:
            raise RecordingError(f"log file {str(self.path)!r}: cannot write: {e.strerror or e}") from None
        self._closed = False
        self._thread = threading.Thread(target=self._drain, name=f"recorder:{self.path.name}", daemon=True)
        self._thread.start()
        atexit.register(self.close)  # a role that forgets close() still gets its file completed

    def write(self, frame: RawFrame, *, is_rx: bool = True) -> None:
        """Queue one frame for the file; never blocks. Counted as dropped if the queue is full or closed."""
        if self._closed:
            self.counters.dropped += 1
            return
        try:
            self._queue.put_nowait((frame, is_rx))
        except queue.Full:
            self.counters.dropped += 1

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            frame, is_rx = item
            try:
                self._writer.on_message_received(to_message(frame, is_rx=is_rx, channel=self.channel))
                self.counters.written += 1
            except Exception:  # noqa: BLE001 - any writer failure is counted, never propagated into a role
                self.counters.failed += 1

    def close(self) -> RecorderCounters:
        """Write what is queued, close the file; idempotent. Returns the final counters."""
        if not self._closed:
            self._closed = True
            self._queue.put(None)
            self._thread.join()
            try:
                self._writer.stop()
            except OSError:
                self.counters.failed += 1
        return self.counters

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class LogContents:
    frames: list[RawFrame]
    is_rx: list[bool]
    skipped: int  # extended, remote, error or FD frames: not RedBot frames


def read_log(path: str | Path) -> LogContents:
    """All classic 11-bit data frames of a python-can log, with timestamp_ns from the file."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"log file {str(p)!r} does not exist")
    _check_suffix(p)
    frames: list[RawFrame] = []
    is_rx: list[bool] = []
    skipped = 0
    try:
        with can.LogReader(p) as reader:
            for msg in reader:
                if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd \
                        or msg.arbitration_id > MAX_STD_ID or len(msg.data) > MAX_DLC:
                    skipped += 1
                    continue
                frames.append(RawFrame(msg.arbitration_id, bytes(msg.data), round((msg.timestamp or 0.0) * NS_PER_S)))
                is_rx.append(bool(msg.is_rx))
    except Exception as e:  # noqa: BLE001 - python-can's readers fail in their own ways (struct.error, zlib.error, ...)
        raise RecordingError(f"log file {str(p)!r} cannot be read as a {p.suffix} log (damaged, or not one: "
                             f"{e or type(e).__name__})") from None
    return LogContents(frames, is_rx, skipped)


@dataclass
class ReplayStats:
    sent: int = 0
    send_errors: int = 0
    max_late_ns: int = 0  # largest (send time - due time) with original timing

    def as_dict(self) -> dict:
        return asdict(self)


def _sleep_until(deadline_ns: int, stop: threading.Event | None) -> bool:
    """Sleep (then spin) until deadline_ns; False if `stop` was set meanwhile. Polls `stop` every
    10 ms rather than waiting on it: a signal handler may set it in this very thread."""
    while True:
        remaining = deadline_ns - now_ns() - _SPIN_NS
        if remaining <= 0:
            break
        if stop is not None and stop.is_set():
            return False
        time.sleep(min(remaining / NS_PER_S, 0.01))
    while now_ns() < deadline_ns:
        pass
    return stop is None or not stop.is_set()


def replay(frames: Iterable[RawFrame], transport: Transport, *, fast: bool = False,
           stop: threading.Event | None = None, speed: float = 1.0) -> ReplayStats:
    """Send `frames` onto `transport`: original spacing scaled by 1/speed, or back to back if `fast`."""
    if not speed > 0:
        raise ValueError(f"speed {speed!r} must be > 0")
    stats = ReplayStats()
    start_ns = first_ns = None
    for f in frames:
        if stop is not None and stop.is_set():
            break
        if not fast:
            if start_ns is None:
                start_ns, first_ns = now_ns(), f.timestamp_ns
            due = start_ns + int((f.timestamp_ns - first_ns) / speed)
            if not _sleep_until(due, stop):
                break
            stats.max_late_ns = max(stats.max_late_ns, now_ns() - due)
        try:
            transport.send(RawFrame(f.can_id, f.data))
            stats.sent += 1
        except (ValueError, OSError, RuntimeError):
            stats.send_errors += 1
    return stats
