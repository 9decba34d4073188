"""The separate OS processes of the vcan scenarios (run as `python roles.py ROLE ...`).

send:    put N servo command frames on the channel, paced, and write what was sent (JSON).
receive: print READY once the socket is bound, take frames until N were seen or the channel is
         idle, and write what arrived (JSON).
Each role is its own process so the scenarios exercise a real kernel socket between processes.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import can

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bus.clock import Deadlines  # noqa: E402
from bus.ids import Function, make_id  # noqa: E402


def command_payload(i: int) -> tuple[int, bytes]:
    """Frame i of the test stream: distinct, checkable identifier and bytes."""
    group = i % 3
    can_id = make_id(Function.SERVO_CMD_0 + group, 1)
    pulse_a, pulse_b = 700 + (i * 7) % 1601, 2300 - (i * 13) % 1601
    data = pulse_a.to_bytes(2, "little") + pulse_b.to_bytes(2, "little") + (i % 65536).to_bytes(2, "little") + b"\x03\x00"
    return can_id, data


def open_bus(channel: str) -> can.BusABC:
    return can.Bus(interface="socketcan", channel=channel, receive_own_messages=False)


def role_send(a: argparse.Namespace) -> int:
    sent = []
    with open_bus(a.channel) as bus:
        ticker = Deadlines(a.period_s)
        for i in range(a.count):
            can_id, data = command_payload(i)
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            sent.append([can_id, data.hex()])
            ticker.wait()
    Path(a.out).write_text(json.dumps({"sent": sent}))
    return 0


def role_receive(a: argparse.Namespace) -> int:
    got = []
    with open_bus(a.channel) as bus:
        print("READY", flush=True)
        while len(got) < a.count:
            msg = bus.recv(a.idle_s)
            if msg is None:
                break
            got.append([msg.arbitration_id, bytes(msg.data).hex()])
    Path(a.out).write_text(json.dumps({"received": got}))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    sub = p.add_subparsers(dest="role", required=True)
    s = sub.add_parser("send")
    s.add_argument("--channel", required=True)
    s.add_argument("--count", type=int, required=True)
    s.add_argument("--period-s", type=float, default=0.001)
    s.add_argument("--out", required=True)
    s.set_defaults(func=role_send)
    r = sub.add_parser("receive")
    r.add_argument("--channel", required=True)
    r.add_argument("--count", type=int, required=True)
    r.add_argument("--idle-s", type=float, default=10.0, help="stop after this long without a frame")
    r.add_argument("--out", required=True)
    r.set_defaults(func=role_receive)
    a = p.parse_args(argv)
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
