"""Bus subcommands for `redbot-hil`: bridge, record, replay, dump (handlers thin; logic in the modules).

bridge and record are roles (common.lifecycle.run_role: READY, --report, bounded exit); replay and dump
are tools that end on SIGTERM/SIGINT, after their count or duration, with a summary line on stderr.
Every subcommand takes the bus flags (bus/args.py). `python -m bus ...` works as well as
`redbot-hil ...`.
"""
from __future__ import annotations

import argparse
import logging
import sys

from common.errors import UsageError

log = logging.getLogger(__name__)


def _open(cfg, role: str, **kw):
    from bus.transport import TransportError
    from bus.transports import open_transport

    try:
        return open_transport(cfg, role, **kw)
    except (TransportError, ValueError) as e:
        raise UsageError(str(e)) from None


def _tool(handler):
    """A tool's lifecycle: logging as `name: ...`, stop on SIGTERM/SIGINT, a bus that fails while running
    is one line and exit 1, and a bounded exit once its summary is out (common.lifecycle.leave)."""
    import functools

    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        from bus.transport import TransportError
        from common.lifecycle import Stop, leave
        from common.log import setup

        setup(args.command)
        try:
            rc = handler(args, Stop().install())
        except TransportError as e:
            log.error("error: %s", e)
            rc = 1
        leave(rc)

    return run


def run_bridge(args: argparse.Namespace) -> int:
    from bus.bridge import BridgeRole
    from common.lifecycle import run_role
    from common.log import setup
    from common.roleargs import config_from_args

    setup("bridge")
    return run_role(BridgeRole(config_from_args(args)), args.report, json_out=args.json)


def run_record(args: argparse.Namespace) -> int:
    from bus.record import RecordRole
    from common.lifecycle import run_role
    from common.log import setup
    from common.roleargs import config_from_args

    setup("record")
    role = RecordRole(config_from_args(args), args.file, all_robots=args.all_robots, count=args.count,
                      seconds=args.seconds)
    return run_role(role, args.report, json_out=args.json)


@_tool
def run_replay(args: argparse.Namespace, stop) -> int:
    from bus.recording import RecordingError, read_log, replay
    from common.roleargs import config_from_args

    cfg = config_from_args(args)
    try:
        log_ = read_log(args.file)
    except RecordingError as e:
        raise UsageError(str(e)) from None
    frames = log_.frames
    if args.only != "all":
        frames = [f for f, rx in zip(log_.frames, log_.is_rx) if rx == (args.only == "rx")]
    t = _open(cfg, "replay", subscribe=())
    try:
        ids = sorted({f.can_id for f in frames})
        if ids and args.wait_s > 0 and not t.wait_matched(ids, args.wait_s):
            log.warning("no receiver for some frames after %s s; replaying anyway", args.wait_s)
        stats = replay(frames, t, fast=args.fast, stop=stop.event, speed=args.speed)
    finally:
        t.close()
    log.info("%d/%d frames sent from %s (%d non-RedBot frames skipped), %d send errors, max lateness %.0f us",
             stats.sent, len(frames), args.file, log_.skipped, stats.send_errors, stats.max_late_ns / 1e3)
    return 1 if stats.send_errors else 0


@_tool
def run_dump(args: argparse.Namespace, stop) -> int:
    from bus import codec
    from bus.dump import run_dump as dump_loop
    from common.roleargs import config_from_args

    cfg = config_from_args(args)
    t = _open(cfg, "dump", subscribe=None, any_robot=args.all_robots)
    decoder = codec.Decoder(robot_id=None if args.all_robots else cfg.robot_id, limits=cfg.servos)
    try:
        stats = dump_loop(t, decoder, sys.stdout, stop=stop.event, count=args.count, duration_s=args.seconds)
    finally:
        t.close()
    log.info("%s", stats.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add bridge, record, replay and dump."""
    from bus.args import add_bus_args
    from common.roleargs import add_role_args, seconds

    p = sub.add_parser("bridge", help="copy frames both ways between a CAN channel and Zenoh for one robot",
                       description="CAN <-> Zenoh bridge for one robot id (no loops, no duplicates; see bus/bridge.py).")
    add_bus_args(p)
    add_role_args(p)
    p.set_defaults(func=run_bridge)

    p = sub.add_parser("record", help="record frames to a python-can log (.log candump, .blf, .asc, .csv, .trc)",
                       description="Records every frame of the robot to a python-can log file until SIGTERM, "
                                   "--seconds or --count.")
    p.add_argument("file", help="output log; the extension picks the format")
    p.add_argument("--count", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--all-robots", action="store_true", help="record every robot's frames, not only --robot-id's")
    add_bus_args(p)
    add_role_args(p, seconds_aliases=("--duration",))
    p.set_defaults(func=run_record)

    p = sub.add_parser("replay", help="play a python-can log back onto the transport",
                       description="Sends the frames of a python-can log with their original spacing (or --fast).")
    p.add_argument("file", help="log to play (.log, .blf, .asc, .csv, .trc)")
    p.add_argument("--fast", action="store_true", help="send back to back instead of with the original timing")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="time scale of the original timing (2 = twice as fast)")
    p.add_argument("--only", choices=("all", "rx", "tx"), default="all", metavar="all|rx|tx",
                   help="frames of one direction only")
    p.add_argument("--wait-s", type=float, default=5.0, metavar="S",
                   help="wait up to this long for receivers first (Zenoh)")
    add_bus_args(p)
    p.set_defaults(func=run_replay)

    p = sub.add_parser("dump", help="print frames live, decoded with signal names; count rejected frames",
                       description="Prints every frame as candump -ta does, plus the codec's reading of it.")
    p.add_argument("--seconds", "--duration", dest="seconds", type=seconds, metavar="S", help="stop after S seconds")
    p.add_argument("--count", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--all-robots", action="store_true", help="every robot's frames, not only --robot-id's")
    add_bus_args(p)
    p.set_defaults(func=run_dump)


def main(argv: list[str] | None = None) -> int:
    """`python -m bus SUBCOMMAND ...`: the same as `redbot-hil SUBCOMMAND ...` for this package's subcommands."""
    from common.roleargs import subcommands_main

    return subcommands_main(register, argv)
