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
    log.info("%s", stats.summary().removeprefix("dump: "))
    return 0


class _LogFile:
    """argparse type of a log file to write: its extension picks a python-can writer (bus.recording)."""

    kind = "output_file"

    @property
    def suffixes(self) -> tuple[str, ...]:
        from bus.recording import WRITE_FORMATS

        return WRITE_FORMATS

    def __call__(self, text: str) -> str:
        from common.roleargs import OutputFile

        return OutputFile(self.suffixes)(text)


def register(sub: argparse._SubParsersAction) -> None:
    """Add bridge, record, replay and dump."""
    from bus.args import add_bus_args
    from common.roleargs import InputFile, Number, add_command, add_role_args, seconds

    count = Number(1, integer=True)
    p = add_command(sub, "bridge", help="copy frames both ways between a CAN channel and Zenoh for one robot",
                    description="CAN <-> Zenoh bridge for one robot id (no loops, no duplicates; see bus/bridge.py). "
                                "Prints READY bridge; SIGTERM or --seconds ends it.",
                    examples=["redbot-hil bridge --channel can0 --connect tcp/192.0.2.10:7447",
                              "redbot-hil bridge --interface virtual --seconds 5"], func=run_bridge)
    add_bus_args(p, run_file=True)
    add_role_args(p)

    p = add_command(sub, "record", help="record frames to a python-can log (.log candump, .blf, .asc, .csv, .trc)",
                    description="Records every frame of the robot to a python-can log file until SIGTERM, "
                                "--seconds or --count. Next to a running `redbot-hil run` it finds the run's "
                                "endpoints by itself (the run file).",
                    examples=["redbot-hil record run.log --seconds 5", "redbot-hil record run.blf --count 1000"],
                    func=run_record)
    p.add_argument("file", type=_LogFile(), help="output log; the extension picks the format")
    p.add_argument("--count", type=count, metavar="N", help="stop after N frames")
    p.add_argument("--all-robots", action="store_true", help="record every robot's frames, not only --robot-id's")
    add_bus_args(p, run_file=True)
    add_role_args(p, seconds_aliases=("--duration",))

    p = add_command(sub, "replay", help="play a python-can log back onto the transport",
                    description="Sends the frames of a python-can log with their original spacing (or --fast, "
                                "or --speed X times as fast).",
                    examples=["redbot-hil replay run.log", "redbot-hil replay run.blf --fast --only tx"],
                    func=run_replay)
    p.add_argument("file", type=InputFile("python-can log file"), help="log to play (.log, .blf, .asc, .csv, .trc)")
    p.add_argument("--fast", action="store_true", help="send back to back instead of with the original timing")
    p.add_argument("--speed", type=Number(0, above=True), default=1.0, metavar="X",
                   help="time scale of the original timing (2 = twice as fast; default 1)")
    p.add_argument("--only", choices=("all", "rx", "tx"), default="all", help="frames of one direction only")
    p.add_argument("--wait-s", type=Number(0, 3600, unit="s"), default=5.0, metavar="S",
                   help="wait up to this long for receivers first (Zenoh; default 5, 0 = do not wait)")
    add_bus_args(p, run_file=True)

    p = add_command(sub, "dump", help="print frames live, decoded with signal names; count rejected frames",
                    description="Prints every frame as candump -ta does, plus the codec's reading of it; at the "
                                "end, the frames rejected per reason. Next to a running `redbot-hil run` it "
                                "finds the run's endpoints by itself (the run file).",
                    examples=["redbot-hil dump --seconds 2", "redbot-hil dump --count 20 --all-robots"],
                    func=run_dump)
    p.add_argument("--seconds", "--duration", dest="seconds", type=seconds, metavar="S", help="stop after S seconds")
    p.add_argument("--count", type=count, metavar="N", help="stop after N frames")
    p.add_argument("--all-robots", action="store_true", help="every robot's frames, not only --robot-id's")
    add_bus_args(p, run_file=True)


def main(argv: list[str] | None = None) -> int:
    """`python -m bus SUBCOMMAND ...`: the same as `redbot-hil SUBCOMMAND ...` for this package's subcommands."""
    from common.roleargs import subcommands_main

    return subcommands_main(register, argv)
