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
    from common.roleargs import Number, OutputDir, OutputFile, add_role_args

    add_bus_args(p)
    add_role_args(p, seconds_help="stop after S s of wall time (default: until SIGTERM)",
                  report_help="write the JSON report here at exit (default: supervisor.report)")
    g = p.add_argument_group("supervisor")
    g.add_argument("--plot", metavar="DIR", type=OutputDir(),
                   help="write latency_histogram.png and tick_lateness.png here")
    g.add_argument("--baseline", action="store_true", help="run cyclictest (rt-tests) in the same window")
    g.add_argument("--baseline-priority", type=Number(0, 99, integer=True), metavar="N",
                   help="cyclictest SCHED_FIFO priority 0..99, 0 = SCHED_OTHER (default 50 when permitted)")
    g.add_argument("--record", metavar="FILE", type=OutputFile(), help="record every frame received (bus.recording)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `supervisor` subcommand."""
    from common.roleargs import add_command

    p = add_command(sub, "supervisor", help="watch the bus: tick lateness, jitter, latency, gaps, watchdog, walk",
                    description="Supervisor role: subscribes to every topic of the robot; at exit prints the "
                                "report (the table of `redbot-hil run`, or with --json one JSON line) and writes "
                                "it to --report.",
                    examples=["redbot-hil supervisor --listen tcp/127.0.0.1:7449 --seconds 10",
                              "redbot-hil supervisor --connect tcp/192.0.2.10:7447 --report report.json --plot out/"],
                    func=run_supervisor)
    add_supervisor_args(p)


def run_supervisor(args: argparse.Namespace) -> int:
    import json
    import os
    import tempfile

    from common.lifecycle import leave, run_role
    from common.log import setup
    from common.roleargs import config_from_args
    from supervisor.process import SupervisorRole

    setup("supervisor")
    config = config_from_args(args)
    if args.plot is not None:
        try:
            Path(args.plot).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--plot {args.plot!r}: cannot create the directory ({e.strerror})") from None
    role = SupervisorRole(config, seconds=args.seconds, baseline=args.baseline,
                          baseline_priority=args.baseline_priority, plot_dir=args.plot, record=args.record)
    path, tmp = args.report or config.supervisor.report, None
    if path is None and not args.json:   # the table needs the report: through a file of our own
        fd, tmp = tempfile.mkstemp(prefix="redbot-supervisor-", suffix=".json")
        os.close(fd)
        path = tmp
    rc = run_role(role, path, json_out=args.json, exit_now=False)
    if not args.json:
        from supervisor.report import print_table

        try:
            print_table(json.loads(Path(path).read_text()))
        except (OSError, ValueError):
            pass
    if tmp is not None:
        os.unlink(tmp)
    leave(rc)
    return rc


def main(argv: list[str] | None = None) -> int:
    """`python -m supervisor` (same flags and exit codes as `redbot-hil supervisor`)."""
    from common.roleargs import role_main

    return role_main("supervisor", add_supervisor_args, run_supervisor, argv, "Supervisor role of redbot-hil.")
