"""`redbot-hil supervisor` / `python -m supervisor`: the supervisor role (supervisor/process.py).

Flags: the bus flags (bus/args.py), `--seconds S`, `--report FILE` (JSON, default config
supervisor.report), `--plot DIR` (PNGs), `--baseline` (cyclictest in the same window, also config
supervisor.baseline), `--baseline-priority N` (0 = SCHED_OTHER; default SCHED_FIFO 50 when
permitted), `--json` (the report as one JSON line on stdout at exit), `--record FILE`.
Lifecycle, READY line, report and bounded exit: common.lifecycle.run_role.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from common.errors import UsageError


def add_supervisor_args(p: argparse.ArgumentParser) -> None:
    from bus.args import add_bus_args
    from common.roleargs import add_role_args

    add_bus_args(p)
    add_role_args(p, seconds_help="stop after S s of wall time (default: until SIGTERM)",
                  report_help="write the JSON report here at exit (default: supervisor.report)")
    g = p.add_argument_group("supervisor")
    g.add_argument("--plot", metavar="DIR", help="write latency_histogram.png and tick_lateness.png here")
    g.add_argument("--baseline", action="store_true", help="run cyclictest (rt-tests) in the same window")
    g.add_argument("--baseline-priority", type=int, metavar="N",
                   help="cyclictest SCHED_FIFO priority, 0 = SCHED_OTHER (default 50 when permitted)")
    g.add_argument("--record", metavar="FILE", help="record every frame received (bus.recording)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `supervisor` subcommand."""
    p = sub.add_parser("supervisor", help="watch the bus: tick lateness, jitter, latency, gaps, watchdog, walk",
                       description="Supervisor role: subscribes to every topic of the robot and reports at exit.")
    add_supervisor_args(p)
    p.set_defaults(func=run_supervisor)


def run_supervisor(args: argparse.Namespace) -> int:
    from common.lifecycle import run_role
    from common.log import setup
    from common.roleargs import config_from_args
    from supervisor.process import SupervisorRole

    setup("supervisor")
    config = config_from_args(args)
    if args.baseline_priority is not None and not 0 <= args.baseline_priority <= 99:
        raise UsageError(f"--baseline-priority {args.baseline_priority}: must be 0..99")
    if args.plot is not None:
        try:
            Path(args.plot).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--plot {args.plot!r}: cannot create the directory ({e.strerror})") from None
    role = SupervisorRole(config, seconds=args.seconds, baseline=args.baseline,
                          baseline_priority=args.baseline_priority, plot_dir=args.plot, record=args.record)
    return run_role(role, args.report or config.supervisor.report, json_out=args.json)


def main(argv: list[str] | None = None) -> int:
    """`python -m supervisor` (same flags and exit codes as `redbot-hil supervisor`)."""
    from common.roleargs import role_main

    return role_main("supervisor", add_supervisor_args, run_supervisor, argv, "Supervisor role of redbot-hil.")
