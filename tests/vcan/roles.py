"""The separate OS processes of the vcan scenarios (run as `python roles.py ROLE ...`).

send:      put servo command ticks on the CAN channel through the project's codec (bus.codec)
           and CAN transport (bus.can_transport), paced, and write what was sent (JSON).
receive:   print READY once its socket is bound, decode with bus.codec.Decoder (which counts and
           drops bad frames) until N frames were seen or the channel went idle; write the
           accepted frames and the reject counters.
zenoh-sub: print READY once its Zenoh session listens, collect frames of robot 1 until N arrived
           (or idle); write them.
Each role is its own process so the scenarios exercise real sockets between processes. Values
are made by `tick_values`, so the host test can recompute what must have arrived.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bus.can_transport import CanTransport  # noqa: E402
from bus.clock import Deadlines  # noqa: E402
from bus.codec import Decoder, encode, frame_id, limits_from_servos, signals  # noqa: E402
from bus.config import load_config  # noqa: E402
from bus.frames import command_frames  # noqa: E402

ROBOT_ID = 1


def servo_limits() -> tuple[tuple[float, float], ...]:
    """(min_us, max_us) of each servo of the default configuration (the RedBot's four)."""
    return limits_from_servos(load_config(None).servos)


def tick_values(k: int, limits) -> tuple[list[int], list[bool], int]:
    """Pulses, enable flags and seq of command tick k: distinct per tick, inside the limits."""
    pulses, enabled = [], []
    for i, (lo, hi) in enumerate(limits):
        span = int(hi - lo) + 1
        pulses.append(int(lo) + (k * (7 + 6 * i) + 97 * i) % span)
        enabled.append((k + i) % 5 != 0)
    return pulses, enabled, k


def expected_signals(ticks: int, limits) -> list[dict]:
    """Signals of every frame of `ticks` ticks without the sender's time stamp (host-side check)."""
    out = []
    for k in range(ticks):
        pulses, enabled, seq = tick_values(k, limits)
        for f in command_frames(ROBOT_ID, pulses, enabled, seq, stamp_us=0):
            s = signals(f)
            del s["stamp_us"]
            out.append({"can_id": frame_id(f), **s})
    return out


def role_send(a: argparse.Namespace) -> int:
    limits = servo_limits()
    sent = []
    with CanTransport(ROBOT_ID, channel=a.channel, subscribe=()) as bus:
        ticker = Deadlines(a.period_s)
        for k in range(a.ticks):
            pulses, enabled, seq = tick_values(k, limits)
            for f in command_frames(ROBOT_ID, pulses, enabled, seq):
                raw = encode(f, limits)
                bus.send(raw)
                sent.append({"can_id": raw.can_id, "data": raw.data.hex(), "signals": signals(f)})
            ticker.wait()
        counters = bus.counters.as_dict()
    Path(a.out).write_text(json.dumps({"sent": sent, "tx_counters": counters}))
    return 0


def role_receive(a: argparse.Namespace) -> int:
    decoder = Decoder(robot_id=ROBOT_ID, limits=servo_limits())
    got = []
    with CanTransport(ROBOT_ID, channel=a.channel, subscribe=None) as bus:  # every frame of robot 1
        print("READY", flush=True)
        seen = 0
        while seen < a.count:
            raw = bus.recv(a.idle_s)
            if raw is None:
                break
            seen += 1
            frame = decoder.decode(raw)
            if frame is not None:
                got.append({"can_id": raw.can_id, "signals": signals(frame)})
        counters = bus.counters.as_dict()
    Path(a.out).write_text(json.dumps({
        "received": got, "decoder": decoder.counters, "rejected": decoder.rejected,
        "last_error": str(decoder.last_error) if decoder.last_error else None, "rx_counters": counters,
    }))
    return 0


def role_zenoh_sub(a: argparse.Namespace) -> int:
    from bus.zenoh_transport import ZenohTransport

    got = []
    with ZenohTransport(ROBOT_ID, listen=[a.listen], subscribe=None) as z:
        print("READY", flush=True)
        while len(got) < a.count:
            raw = z.recv(a.idle_s)
            if raw is None:
                break
            got.append({"can_id": raw.can_id, "data": raw.data.hex()})
            if a.first_line and len(got) == 1:
                print("FIRST", flush=True)
        counters = z.counters.as_dict()
    Path(a.out).write_text(json.dumps({"received": got, "rx_counters": counters}))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    sub = p.add_subparsers(dest="role", required=True)
    s = sub.add_parser("send")
    s.add_argument("--channel", required=True)
    s.add_argument("--ticks", type=int, required=True, help="command ticks (2 frames each for 4 servos)")
    s.add_argument("--period-s", type=float, default=0.005, help="tick period (a slow receiver must keep up: no flow control on CAN)")
    s.add_argument("--out", required=True)
    s.set_defaults(func=role_send)
    r = sub.add_parser("receive")
    r.add_argument("--channel", required=True)
    r.add_argument("--count", type=int, required=True, help="stop after this many frames (accepted or not)")
    r.add_argument("--idle-s", type=float, default=15.0, help="stop after this long without a frame")
    r.add_argument("--out", required=True)
    r.set_defaults(func=role_receive)
    z = sub.add_parser("zenoh-sub")
    z.add_argument("--listen", required=True, help="e.g. tcp/127.0.0.1:PORT")
    z.add_argument("--count", type=int, required=True)
    z.add_argument("--idle-s", type=float, default=15.0)
    z.add_argument("--first-line", action="store_true", help="print FIRST when the first frame arrived")
    z.add_argument("--out", required=True)
    z.set_defaults(func=role_zenoh_sub)
    a = p.parse_args(argv)
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
