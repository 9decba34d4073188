"""`redbot-hil dump`: print frames live, decoded with signal names, and count the rejected ones.

Like `candump -ta`, plus the codec's reading of each frame:

    (12.345678) 011 [8] DC 05 00 ...  SERVO_CMD_0 robot=1 pulse0_us=1500 enable0=1 ...
    (12.346012) 011 [3] 01 02 03  REJECTED length: id 0x011: ...

Frames that reach the transport but cannot be frames at all (bad Zenoh payloads, CAN error
frames) are counted by the transport (wire_errors); frames that are not valid RedBot frames are
counted by the codec's Decoder, per reason. The summary at the end shows both.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TextIO

from bus import codec
from bus.raw import RawFrame
from bus.transport import Transport
from common.clock import NS_PER_S, now_ns

_POLL_S = 0.1


def format_frame(raw: RawFrame, decoder: codec.Decoder) -> tuple[str, bool]:
    """One dump line for `raw` and whether it decoded (the decoder counts it either way)."""
    head = f"({raw.timestamp_ns / NS_PER_S:.6f}) {raw.can_id:03X} [{len(raw.data)}] {raw.data.hex(' ').upper()}"
    frame = decoder.decode(raw)
    if frame is None:
        err = decoder.last_error
        return f"{head}  REJECTED {getattr(err, 'kind', 'frame')}: {err}", False
    return f"{head}  {codec.describe(frame)}", True


@dataclass
class DumpStats:
    frames: int = 0
    decoded: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    transport: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        rej = sum(self.rejected.values())
        why = ", ".join(f"{k}={v}" for k, v in self.rejected.items() if v) or "none"
        t = self.transport
        return (f"dump: {self.frames} frames, {self.decoded} decoded, {rej} rejected ({why}); "
                f"transport: wire_errors={t.get('wire_errors', 0)} dropped={t.get('dropped', 0)}")


def run_dump(transport: Transport, decoder: codec.Decoder, out: TextIO, *, stop: threading.Event | None = None,
             count: int | None = None, duration_s: float | None = None) -> DumpStats:
    """Print frames until `stop`, `count` frames or `duration_s` seconds; return the counts."""
    stats = DumpStats()
    end_ns = None if duration_s is None else now_ns() + int(duration_s * NS_PER_S)
    while not (stop is not None and stop.is_set()):
        if count is not None and stats.frames >= count:
            break
        if end_ns is not None and now_ns() >= end_ns:
            break
        raw = transport.recv(_POLL_S)
        if raw is None:
            continue
        line, ok = format_frame(raw, decoder)
        stats.frames += 1
        stats.decoded += ok
        print(line, file=out, flush=True)
    stats.rejected = {k: v for k, v in decoder.counters.items() if k != "ok"}
    stats.transport = transport.counters.as_dict()
    return stats
