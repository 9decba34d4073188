"""The separate OS processes of the vcan scenarios (run as `python roles.py ROLE ...`).

send:      put servo command ticks on the CAN channel through the project's codec (bus.codec)
           and CAN transport (bus.transports.can), paced, and write what was sent (JSON).
receive:   print READY once its socket is bound, decode with bus.codec.Decoder (which counts and
           drops bad frames) until N frames were seen or the channel went idle; write the
           accepted frames and the reject counters.
zenoh-pub: print READY once its Zenoh session listens; on GO (stdin) wait for a matching
           subscriber, send command ticks, then an end marker; write what was sent.
zenoh-sub: print READY once its Zenoh session listens, MARKER when the first marker frame came
           through, collect the frames of robot 1 until the end marker; write them.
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

from bus.codec import Decoder, encode, frame_id, limits_from_servos, signals  # noqa: E402
from bus.frames import command_frames  # noqa: E402
from bus.transports.can import CanTransport  # noqa: E402
from common.clock import Deadlines  # noqa: E402
from common.config import load_config  # noqa: E402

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
            if a.until and f"{raw.can_id:03X}#{raw.data.hex().upper()}" == a.until:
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
    """Zenoh side of the bridge: every frame of robot 1, raw (no decoding), until the end marker."""
    from bus.transports.zenoh import ZenohTransport

    got, markers = [], 0
    with ZenohTransport(ROBOT_ID, listen=[a.listen], subscribe=None) as z:
        print("READY", flush=True)
        while True:
            raw = z.recv(a.idle_s)
            if raw is None:
                break
            text = f"{raw.can_id:03X}#{raw.data.hex().upper()}"
            if text in a.marker:
                markers += 1
                if markers == 1:
                    print("MARKER", flush=True)  # the bridge is carrying frames
                if text == a.marker[-1]:
                    break
                continue
            got.append({"can_id": raw.can_id, "data": raw.data.hex()})
        counters = z.counters.as_dict()
    Path(a.out).write_text(json.dumps({"received": got, "markers": markers, "rx_counters": counters}))
    return 0


def role_zenoh_pub(a: argparse.Namespace) -> int:
    """Zenoh side sending: after GO on stdin and a matching subscriber (the bridge), command ticks
    through bus.codec + ZenohTransport, then the end marker."""
    from bus.raw import RawFrame
    from bus.transports.zenoh import ZenohTransport

    limits = servo_limits()
    marker_id, marker_data = a.end_marker.split("#")
    sent = []
    with ZenohTransport(ROBOT_ID, listen=[a.listen], subscribe=()) as z:
        print("READY", flush=True)
        sys.stdin.readline()
        ids = [frame_id(f) for f in command_frames(ROBOT_ID, *tick_values(0, limits)[:2], 0)] + [int(marker_id, 16)]
        matched = z.wait_matched(ids, a.match_timeout_s)
        ticker = Deadlines(a.period_s)
        for k in range(a.ticks):
            pulses, enabled, seq = tick_values(k, limits)
            for f in command_frames(ROBOT_ID, pulses, enabled, seq):
                raw = encode(f, limits)
                z.send(raw)
                sent.append({"can_id": raw.can_id, "data": raw.data.hex(), "signals": signals(f)})
            ticker.wait()
        z.send(RawFrame(int(marker_id, 16), bytes.fromhex(marker_data)))
        counters = z.counters.as_dict()
    Path(a.out).write_text(json.dumps({"sent": sent, "matched": matched, "tx_counters": counters}))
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
    r.add_argument("--until", default="", help="stop at this frame (ID#HEX), which is not counted")
    r.add_argument("--out", required=True)
    r.set_defaults(func=role_receive)
    z = sub.add_parser("zenoh-sub")
    z.add_argument("--listen", required=True, help="e.g. tcp/127.0.0.1:PORT")
    z.add_argument("--idle-s", type=float, default=30.0)
    z.add_argument("--marker", action="append", required=True,
                   help="ID#HEX of a marker frame (not collected); the last one given ends the role")
    z.add_argument("--out", required=True)
    z.set_defaults(func=role_zenoh_sub)
    zp = sub.add_parser("zenoh-pub")
    zp.add_argument("--listen", required=True)
    zp.add_argument("--ticks", type=int, required=True)
    zp.add_argument("--period-s", type=float, default=0.005)
    zp.add_argument("--end-marker", required=True, help="ID#HEX sent after the ticks")
    zp.add_argument("--match-timeout-s", type=float, default=60.0)
    zp.add_argument("--out", required=True)
    zp.set_defaults(func=role_zenoh_pub)
    a = p.parse_args(argv)
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
