"""`redbot-hil supervisor` / `python -m supervisor`: the supervisor role (supervisor/process.py).

Flags: the shared role flags (common/roleargs.py) plus `--seconds S`, `--report FILE` (JSON, default
config supervisor.report), `--plot DIR` (PNGs), `--baseline` (cyclictest in the same window, also
config supervisor.baseline), `--baseline-priority N` (0 = SCHED_OTHER; default SCHED_FIFO 50 when
permitted), `--json` (the report as one JSON line on stdout at exit), `--record FILE`.
Prints `READY supervisor` once subscribed; SIGTERM/SIGINT: stop, write the report, exit 0.
Bad input: one line on stderr, exit code 2.

Zenoh: announces its clock and watches the other roles' announcements (bus/hosts.py), so the report
gives a one-way latency only where the sender shares its clock.

Stop (SIGTERM must end it promptly, also on a loaded host): the post-stop drain is bounded
(supervisor/process.py); once the report is written and stdout flushed, a Zenoh session still
closing is waited for at most EXIT_WAIT_S, then the process leaves with os._exit: neither Zenoh's
non-daemon closer thread nor the interpreter's finalization (which drops Zenoh objects while Zenoh's
own threads may still wait for the GIL) can hold the exit; nothing is left to write by then. If the
supervisor is still alive STUCK_DUMP_S after SIGTERM, faulthandler prints every thread's stack on
stderr, so a stop that hangs says where.
"""
from __future__ import annotations

import argparse
import faulthandler
import json
import os
import math
import signal
import sys
import threading
from pathlib import Path

EXIT_WAIT_S = 3.0   # at exit: wait this long for Zenoh sessions still closing, then leave anyway
STUCK_DUMP_S = 5.0  # still running this long after SIGTERM: dump the threads' stacks (faulthandler)


def add_supervisor_args(p: argparse.ArgumentParser) -> None:
    from common.roleargs import add_common_args

    add_common_args(p)
    g = p.add_argument_group("supervisor")
    g.add_argument("--seconds", type=float, metavar="S", help="stop after S s of wall time (default: until SIGTERM)")
    g.add_argument("--report", metavar="FILE", help="write the JSON report here at exit (default: supervisor.report)")
    g.add_argument("--plot", metavar="DIR", help="write latency_histogram.png and tick_lateness.png here")
    g.add_argument("--baseline", action="store_true", help="run cyclictest (rt-tests) in the same window")
    g.add_argument("--baseline-priority", type=int, metavar="N",
                   help="cyclictest SCHED_FIFO priority, 0 = SCHED_OTHER (default 50 when permitted)")
    g.add_argument("--json", action="store_true", help="print the report as one JSON line on stdout at exit")
    g.add_argument("--record", metavar="FILE", help="record every frame received (bus.recording)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `supervisor` subcommand, and `run` (redbot_hil/run.py)."""
    p = sub.add_parser("supervisor", help="watch the bus: tick lateness, jitter, latency, gaps, watchdog, walk",
                       description="Supervisor role: subscribes to every topic of the robot and reports at exit.")
    add_supervisor_args(p)
    p.set_defaults(func=run_supervisor)


def _usage(msg: str) -> Exception:
    from redbot_hil.cli import UsageError

    return UsageError(msg)


def check_args(args: argparse.Namespace) -> None:
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise _usage(f"--seconds {args.seconds!r}: must be a number > 0")
    if args.baseline_priority is not None and not 0 <= args.baseline_priority <= 99:
        raise _usage(f"--baseline-priority {args.baseline_priority}: must be 0..99")
    for flag in ("report", "record"):
        path = getattr(args, flag)
        if path is not None and not Path(path).resolve().parent.is_dir():
            raise _usage(f"--{flag} {path!r}: directory {str(Path(path).resolve().parent)!r} does not exist")
    if args.plot is not None:
        try:
            Path(args.plot).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _usage(f"--plot {args.plot!r}: cannot create the directory ({e.strerror})") from None


def run_supervisor(args: argparse.Namespace) -> int:
    stop = threading.Event()

    def on_signal(*_) -> None:
        if not stop.is_set():
            faulthandler.dump_traceback_later(STUCK_DUMP_S, exit=False)
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)
    from common.roleargs import config_from_args

    config = config_from_args(args)
    check_args(args)
    from bus.transport import TransportError, open_transport
    from supervisor.baseline import Cyclictest
    from supervisor.process import SupervisorProcess

    recorder = None
    if args.record:
        from bus.recording import Recorder

        try:
            recorder = Recorder(args.record)
        except (ValueError, OSError) as e:
            raise _usage(f"--record {args.record!r}: {e}") from None
    try:
        transport = open_transport(config, "supervisor", record_to=recorder)
    except (TransportError, ValueError) as e:
        if recorder is not None:
            recorder.close()
        raise _usage(f"--transport {config.transport.kind}: {str(e).splitlines()[0]}") from None
    baseline = None
    if args.baseline or config.supervisor.baseline:
        baseline = Cyclictest(interval_us=round(1e6 / config.controller.tick_hz), priority=args.baseline_priority)
    from bus import hosts

    token = hosts.announce_on(transport, config.robot_id, "supervisor")
    watcher = hosts.watch_on(transport, config.robot_id)   # None on CAN: "assumed: CAN, single host"
    proc = SupervisorProcess(config, transport, baseline=baseline, plot_dir=args.plot, report_path=args.report,
                             clocks=watcher)
    print("READY supervisor", flush=True)
    try:
        proc.run(stop, args.seconds)
    finally:   # token and watcher go with the session: transport.close() bounds that, an undeclare here would not
        transport.close()
        if recorder is not None:
            recorder.close()
    report = proc.finish()
    if args.json:
        print(json.dumps(report, allow_nan=False), flush=True)
    leave(0)
    return 0


def leave(rc: int) -> None:
    """The report is out: wait at most EXIT_WAIT_S for Zenoh sessions still closing, then exit now
    (os._exit), without the interpreter finalization that can hang on Zenoh's threads."""
    zt = sys.modules.get("bus.transports.zenoh")
    if zt is not None and not zt.wait_all_closed(EXIT_WAIT_S):
        print(f"supervisor: a Zenoh session did not finish closing in {EXIT_WAIT_S:g} s; exiting anyway",
              file=sys.stderr)
    faulthandler.cancel_dump_traceback_later()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def main(argv: list[str] | None = None) -> int:
    """`python -m supervisor` (same flags and exit codes as `redbot-hil supervisor`)."""
    from common.roleargs import role_main

    return role_main("supervisor", add_supervisor_args, run_supervisor, argv, "Supervisor role of redbot-hil.")
