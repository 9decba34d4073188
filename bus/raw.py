"""The unit every transport carries: an 11-bit identifier and 0-8 data bytes.

Zenoh payloads and CAN frames hold the same bytes, so a CAN<->Zenoh bridge is a copy.
Typed frames (commands, feedback, status) are made from and into RawFrame by `bus.codec`.
"""
from __future__ import annotations

from dataclasses import dataclass

MAX_STD_ID = 0x7FF
MAX_DLC = 8


@dataclass(frozen=True, slots=True)
class RawFrame:
    can_id: int
    data: bytes
    timestamp_ns: int = 0  # receiver's arrival time (common.clock.now_ns); 0 when not yet received


def to_wire(frame: RawFrame) -> bytes:
    """Zenoh payload: 2-byte little-endian identifier, then the CAN data bytes unchanged."""
    return frame.can_id.to_bytes(2, "little") + bytes(frame.data)


def from_wire(payload: bytes, timestamp_ns: int = 0) -> RawFrame:
    """Inverse of `to_wire`; raises ValueError on a payload that cannot be a classic CAN frame."""
    if not 2 <= len(payload) <= 2 + MAX_DLC:
        raise ValueError(f"wire payload of {len(payload)} bytes: must be 2..{2 + MAX_DLC}")
    can_id = int.from_bytes(payload[:2], "little")
    if can_id > MAX_STD_ID:
        raise ValueError(f"wire identifier 0x{can_id:X} exceeds 11 bits")
    return RawFrame(can_id, bytes(payload[2:]), timestamp_ns)
