"""Which roles share a clock: host announcements over Zenoh liveliness tokens.

    clock_id() -> ClockId                      this process's monotonic clock: kernel boot id +
                                               time namespace (+ hostname, for people)
    announce(session, robot_id, role)          liveliness token redbot/<id>/host/<role>/<boot>/<timens>/<host>
                                               (keep the returned token alive; undeclared on close)
    peer_clocks(session, robot_id, timeout_s)  {role: [ClockId]} of the roles announced now
    ClockWatcher(session, robot_id)            every clock announced since it started (also of
                                               roles gone since): .clocks() -> {role: [ClockId]}
    latency_validity(own, peers) -> dict       which latency figures the supervisor may report

Why: every role stamps frames with its CLOCK_MONOTONIC (common.clock). Two stamps are comparable
only when both processes read the same clock, which Linux gives to processes with the same boot
id (/proc/sys/kernel/random/boot_id) and the same time namespace (/proc/self/ns/time: a time
namespace may offset CLOCK_MONOTONIC). Containers and network namespaces on one host share both;
different hosts never share a boot id. The hostname alone is not the test (a container has its
own). This needs no clock synchronisation and never guesses: a role that did not announce
itself makes its one-way latency "unknown", which the supervisor must not report as valid.

Figures (supervisor/metrics.py names):
- command one-way latency: controller stamp -> supervisor arrival: valid iff controller ~ supervisor
- feedback one-way latency: plant stamp -> supervisor arrival: valid iff plant ~ supervisor
- loop latency at the supervisor (command stamp -> feedback arrival there): valid iff controller ~ supervisor
- loop latency at the controller (its own send -> feedback arrival, controller report): always valid
"""
from __future__ import annotations

import os
import re
import socket
from dataclasses import dataclass

HOST_TOPIC = "host"
ROLES = ("controller", "plant", "supervisor", "bridge", "record")
_SAFE = re.compile(r"[^A-Za-z0-9_.\-]")


@dataclass(frozen=True)
class ClockId:
    """The monotonic clock a process reads. Equal boot_id and time_ns: the same clock."""

    boot_id: str
    time_ns: str
    hostname: str = ""

    def same_clock(self, other: "ClockId") -> bool:
        return bool(self.boot_id) and self.boot_id == other.boot_id and self.time_ns == other.time_ns


def clock_id() -> ClockId:
    try:
        with open("/proc/sys/kernel/random/boot_id") as f:
            boot = f.read().strip()
    except OSError:
        boot = ""
    try:
        tns = os.readlink("/proc/self/ns/time")  # e.g. time:[4026531834]
        tns = re.sub(r"\D", "", tns)
    except OSError:
        tns = "0"  # kernel without time namespaces: one monotonic clock per boot
    return ClockId(boot, tns or "0", socket.gethostname())


def _key(robot_id: int, role: str, cid: ClockId | None = None) -> str:
    base = f"redbot/{int(robot_id)}/{HOST_TOPIC}/{role}"
    if cid is None:
        return base
    return f"{base}/{_SAFE.sub('_', cid.boot_id) or 'none'}/{cid.time_ns}/{_SAFE.sub('_', cid.hostname) or 'none'}"


def announce(session, robot_id: int, role: str, cid: ClockId | None = None):
    """Declare this process's clock for `role` of `robot_id`; returns the LivelinessToken."""
    if role not in ROLES:
        raise ValueError(f"role {role!r}: allowed: {', '.join(ROLES)}")
    return session.liveliness().declare_token(_key(robot_id, role, cid or clock_id()))


def parse_key(key: str) -> tuple[str, ClockId] | None:
    """(role, ClockId) of an announcement key, None for anything else."""
    parts = str(key).split("/")
    if len(parts) != 7 or parts[0] != "redbot" or parts[2] != HOST_TOPIC or parts[3] not in ROLES:
        return None
    boot = "" if parts[4] == "none" else parts[4]
    return parts[3], ClockId(boot, parts[5], "" if parts[6] == "none" else parts[6])


def peer_clocks(session, robot_id: int, timeout_s: float = 1.0) -> dict[str, list[ClockId]]:
    """Every announced clock of the robot's roles now (a role may run more than once)."""
    out: dict[str, list[ClockId]] = {}
    replies = session.liveliness().get(f"redbot/{int(robot_id)}/{HOST_TOPIC}/**", timeout=timeout_s)
    for reply in replies:
        ok = getattr(reply, "ok", None)
        if ok is None:
            continue
        parsed = parse_key(ok.key_expr)
        if parsed:
            out.setdefault(parsed[0], []).append(parsed[1])
    return out


def _verdict(own: ClockId, clocks: list[ClockId] | None) -> str:
    if not clocks:
        return "unknown"
    return "same-clock" if all(own.same_clock(c) for c in clocks) else "different-clock"


def latency_validity(own: ClockId, peers: dict[str, list[ClockId]]) -> dict:
    """What the supervisor (clock `own`) may report as latency, given the announced clocks."""
    ctrl, plant = _verdict(own, peers.get("controller")), _verdict(own, peers.get("plant"))
    valid = {"command_latency": ctrl == "same-clock", "feedback_latency": plant == "same-clock",
             "loop_latency": ctrl == "same-clock"}
    if valid["command_latency"] and valid["feedback_latency"]:
        text = "one-way and loop latency on one clock (every role shares this host's CLOCK_MONOTONIC)"
    else:
        text = ("one-way latency only where the sender shares the supervisor's clock (controller: "
                f"{ctrl}, plant: {plant}); loop latency from the controller's own report (its clock) is always valid")
    return {"controller": ctrl, "plant": plant, "valid": valid, "latency_clock": text}


class ClockWatcher:
    """Liveliness subscriber (with history) that remembers every announced clock of the robot,
    so a report written after a role stopped still knows where it ran."""

    def __init__(self, session, robot_id: int):
        import threading

        self._lock = threading.Lock()
        self._seen: dict[str, list[ClockId]] = {}
        self._sub = session.liveliness().declare_subscriber(f"redbot/{int(robot_id)}/{HOST_TOPIC}/**", self._on,
                                                            history=True)

    def _on(self, sample) -> None:
        parsed = parse_key(sample.key_expr)
        if parsed is None:
            return
        role, cid = parsed
        with self._lock:
            if cid not in self._seen.setdefault(role, []):
                self._seen[role].append(cid)

    def clocks(self) -> dict[str, list[ClockId]]:
        with self._lock:
            return {k: list(v) for k, v in self._seen.items()}

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception:  # the session may already be closed
            pass


def assumed_single_host(kind: str = "can") -> dict:
    """latency_validity() for a bus with no announcements (CAN): every figure is valid only on the
    operator's word that all roles share this host (a CAN bus reaches no other host's clock here)."""
    return {"controller": "assumed-same-clock", "plant": "assumed-same-clock",
            "valid": {"command_latency": True, "feedback_latency": True, "loop_latency": True},
            "latency_clock": f"assumed: {kind.upper()}, single host (no clock announcements on this bus: one-way "
                             "and loop latency are valid only if every role runs on the supervisor's host)"}
