"""Bus subcommands for `redbot-hil`: bridge, record, replay, dump (handlers thin; logic in the modules).

Every subcommand takes the shared role flags of common/roleargs.py (--transport, --robot-id,
--listen/--connect, --zenoh-mode, --channel, --interface, --config, -o key=value). SIGTERM and
SIGINT end a tool cleanly: the loop stops, files are flushed, sessions closed, exit code 0.
`python -m bus.cli <subcommand> ...` works as well as `redbot-hil <subcommand> ...`.
"""
from __future__ import annotations

import argparse
import faulthandler
import os
import signal
import sys
import threading

from common.config import Config
from common.roleargs import add_common_args, config_from_args

STUCK_DUMP_S = 5.0  # a tool still running this long after SIGTERM/SIGINT prints its threads' stacks


def stop_on_signals() -> threading.Event:
    """An Event set by SIGTERM or SIGINT (main thread only), so loops end and clean up.

    The main thread must only poll it (is_set) or wait on it with short timeouts from other
    threads: a handler that set()s an Event the main thread is inside wait() on can deadlock."""
    stop = threading.Event()

    def handler(signum, frame):  # noqa: ARG001
        stop.set()
        # still running STUCK_DUMP_S after the signal: print every thread's stack, so a hang is diagnosable
        faulthandler.dump_traceback_later(STUCK_DUMP_S, exit=False)

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, handler)
    return stop


def _usage(msg: str) -> Exception:
    from redbot_hil.cli import UsageError

    return UsageError(msg)


def _open(cfg: Config, role: str, **kw):
    from bus.transport import TransportError, open_transport

    try:
        return open_transport(cfg, role, **kw)
    except (TransportError, ValueError) as e:
        raise _usage(str(e)) from None


def _log_channel(cfg: Config) -> str:
    return cfg.transport.can.channel if cfg.transport.kind == "can" else "zenoh"


def _err(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _bus_errors_are_one_line(handler):
    """A bus that fails while running (CAN interface gone down, ...) ends the tool with one line, exit 1."""
    import functools

    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        from bus.transport import TransportError

        try:
            rc = handler(args)
        except TransportError as e:
            _err(f"redbot-hil {args.command}: error: {e}")
            rc = 1
        _exit_now(rc)

    return run


def _exit_now(rc: int) -> None:
    """A tool's work is done and its summary printed: wait (bounded) for Zenoh sessions still
    closing, then leave with os._exit, so interpreter finalization never drops Zenoh objects
    while Zenoh's own threads wait for the GIL (seen as a rare hang after SIGTERM)."""
    _exit_if_sessions_hang(rc)
    faulthandler.cancel_dump_traceback_later()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def _exit_if_sessions_hang(rc: int, timeout_s: float = 3.0) -> None:
    """Everything is flushed by now; if a Zenoh session is still closing (a peer that does not
    answer), do not let the interpreter wait for it: leave with the tool's exit code."""
    zt = sys.modules.get("bus.transports.zenoh")
    if zt is not None and not zt.wait_all_closed(timeout_s):
        _err(f"redbot-hil: a Zenoh session did not finish closing in {timeout_s:g} s; exiting anyway")
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)


# --------------------------------------------------------------------------------- bridge
@_bus_errors_are_one_line
def run_bridge(args: argparse.Namespace) -> int:
    import dataclasses

    from bus.bridge import Bridge

    cfg = config_from_args(args)
    stop = stop_on_signals()
    can_cfg = cfg.model_copy(update={"transport": cfg.transport.model_copy(update={"kind": "can"})})
    zen_cfg = cfg.model_copy(update={"transport": cfg.transport.model_copy(update={"kind": "zenoh"})})
    can_side = _open(can_cfg, "bridge", subscribe=None)
    try:
        zen_side = _open(zen_cfg, "bridge", subscribe=None)
    except Exception:
        can_side.close()
        raise
    c, z = cfg.transport.can, cfg.transport.zenoh
    _err(f"bridge: robot {cfg.robot_id}: {c.interface} {c.channel} <-> zenoh {z.mode} "
         f"listen={list(z.listen)} connect={list(z.connect)} (redbot/{cfg.robot_id}/**)")
    bridge = Bridge(can_side, zen_side).start()
    try:
        while not stop.is_set() and not bridge.wait(0.2):
            pass
    finally:
        bridge.stop()
        can_side.close()
        zen_side.close()
    _err(f"bridge: {dataclasses.asdict(bridge.counters)}; can {can_side.counters.as_dict()}; zenoh {zen_side.counters.as_dict()}")
    if bridge.error:
        _err(f"bridge: stopped: {bridge.error}")
        return 1
    return 0


# --------------------------------------------------------------------------------- record
@_bus_errors_are_one_line
def run_record(args: argparse.Namespace) -> int:
    from common.clock import NS_PER_S, now_ns
    from bus.recording import Recorder, RecordingError

    cfg = config_from_args(args)
    stop = stop_on_signals()
    try:
        rec = Recorder(args.file, channel=_log_channel(cfg))
    except RecordingError as e:
        raise _usage(str(e)) from None
    t = _open(cfg, "record", subscribe=None, any_robot=args.all_robots)
    n = 0
    end_ns = None if args.duration is None else now_ns() + int(args.duration * NS_PER_S)
    _err(f"record: {cfg.transport.kind} -> {args.file}")
    try:
        while not stop.is_set() and (args.count is None or n < args.count) and (end_ns is None or now_ns() < end_ns):
            f = t.recv(0.1)
            if f is not None:
                rec.write(f)
                n += 1
    finally:
        t.close()
        c = rec.close()
    _err(f"record: {c.written} frames written to {args.file}; lost: {c.dropped} queue full, {c.failed} write errors; "
         f"transport {t.counters.as_dict()}")
    return 1 if c.lost else 0


# --------------------------------------------------------------------------------- replay
@_bus_errors_are_one_line
def run_replay(args: argparse.Namespace) -> int:
    from bus.recording import RecordingError, read_log, replay

    cfg = config_from_args(args)
    stop = stop_on_signals()
    try:
        log = read_log(args.file)
    except RecordingError as e:
        raise _usage(str(e)) from None
    frames = log.frames
    if args.only != "all":
        frames = [f for f, rx in zip(log.frames, log.is_rx) if rx == (args.only == "rx")]
    t = _open(cfg, "replay", subscribe=())
    try:
        ids = sorted({f.can_id for f in frames})
        if ids and args.wait_s > 0 and not t.wait_matched(ids, args.wait_s):
            _err(f"replay: no receiver for some frames after {args.wait_s} s; replaying anyway")
        stats = replay(frames, t, fast=args.fast, stop=stop, speed=args.speed)
    finally:
        t.close()
    _err(f"replay: {stats.sent}/{len(frames)} frames sent from {args.file} ({log.skipped} non-RedBot frames skipped), "
         f"{stats.send_errors} send errors, max lateness {stats.max_late_ns / 1e3:.0f} us")
    return 1 if stats.send_errors else 0


# --------------------------------------------------------------------------------- dump
@_bus_errors_are_one_line
def run_dump(args: argparse.Namespace) -> int:
    from bus import codec
    from bus.dump import run_dump as dump_loop

    cfg = config_from_args(args)
    stop = stop_on_signals()
    t = _open(cfg, "dump", subscribe=None, any_robot=args.all_robots)
    decoder = codec.Decoder(robot_id=None if args.all_robots else cfg.robot_id, limits=cfg.servos)
    try:
        stats = dump_loop(t, decoder, sys.stdout, stop=stop, count=args.count, duration_s=args.duration)
    finally:
        t.close()
    _err(stats.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add bridge, record, replay and dump."""
    p = sub.add_parser("bridge", help="copy frames both ways between a CAN channel and Zenoh for one robot",
                       description="CAN <-> Zenoh bridge for one robot id (no loops, no duplicates; see bus/bridge.py).")
    add_common_args(p)
    p.set_defaults(func=run_bridge)

    p = sub.add_parser("record", help="record frames to a python-can log (.log candump, .blf, .asc, .csv, .trc)")
    p.add_argument("file", help="output log; the extension picks the format")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--count", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--all-robots", action="store_true", help="record every robot's frames, not only --robot-id's")
    add_common_args(p)
    p.set_defaults(func=run_record)

    p = sub.add_parser("replay", help="play a python-can log back onto the transport")
    p.add_argument("file", help="log to play (.log, .blf, .asc, .csv, .trc)")
    p.add_argument("--fast", action="store_true", help="send back to back instead of with the original timing")
    p.add_argument("--speed", type=float, default=1.0, help="time scale of the original timing (2 = twice as fast)")
    p.add_argument("--only", choices=("all", "rx", "tx"), default="all", help="frames of one direction only")
    p.add_argument("--wait-s", type=float, default=5.0, help="wait up to this long for receivers first (Zenoh)")
    add_common_args(p)
    p.set_defaults(func=run_replay)

    p = sub.add_parser("dump", help="print frames live, decoded with signal names; count rejected frames")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--count", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--all-robots", action="store_true", help="every robot's frames, not only --robot-id's")
    add_common_args(p)
    p.set_defaults(func=run_dump)


def main(argv: list[str] | None = None) -> int:
    """`python -m bus.cli SUBCOMMAND ...`: the same as `redbot-hil SUBCOMMAND ...`."""
    from redbot_hil.cli import main as redbot_main

    return redbot_main(argv)


if __name__ == "__main__":
    sys.exit(main())
