"""`redbot-hil run`: the main command (redbot_hil/run.py) - three role processes, then the supervisor's report.

Prints a table (rich) or, with --json, one JSON object on stdout. Bad input: one line, exit code 2
(checked before any process starts where possible; a role that refuses its input also gives 2).
A role that dies or never becomes ready: one line with its stderr tail, exit code 1.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys


def _ports(text: str) -> tuple[int, int, int]:
    try:
        parts = tuple(int(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: three port numbers, e.g. 7447,7448,7449") from None
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: three port numbers (supervisor, plant, controller)")
    return parts  # type: ignore[return-value]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run supervisor, plant and controller as separate processes; print the report",
                       description="Starts the three roles (Zenoh peers on loopback by default), runs S seconds "
                                   "(lock step: S s of plant time), stops them and prints the supervisor's report.")
    p.add_argument("--seconds", type=float, default=10.0, metavar="S", help="run length (default 10)")
    p.add_argument("--transport", metavar="zenoh|can", help="bus transport (default zenoh)")
    p.add_argument("--plant", metavar="mujoco|fmu:PATH", help="plant implementation (default mujoco)")
    p.add_argument("--root", metavar="boom|planar", help="plant root: boom (default) or free planar")
    p.add_argument("--mode", metavar="realtime|lockstep", help="loop mode (default realtime)")
    p.add_argument("--params", metavar="FILE", help="evolved parameter file (default: the bundled 1.5 Hz human gait)")
    p.add_argument("--config", metavar="FILE", help="TOML configuration file shared by every role")
    p.add_argument("-o", "--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help="config override passed to every role (repeatable)")
    p.add_argument("--ports", type=_ports, metavar="S,P,C", help="Zenoh listen ports (default: free ones)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--plot", metavar="DIR", help="write the supervisor's PNG plots here")
    p.add_argument("--baseline", action="store_true", help="run cyclictest in the same window, print beside ours")
    p.add_argument("--viewer", action="store_true", help="open MuJoCo's viewer (needs a display)")
    p.add_argument("--video", metavar="FILE.gif", help="render the run offscreen (needs an EGL/OSMesa GL backend)")
    p.add_argument("--cpg", metavar="ifa|matsuoka",
                   help="controller CPG: ifa (seed A, default) or matsuoka (seed B, ankles driven: plant --ankles)")
    p.add_argument("--trajectory", metavar="FILE.npz", help="keep the plant's per-command qpos/qvel/time dump here")
    p.add_argument("--ready-timeout", type=float, default=None, metavar="S", help="wait this long for each READY (60)")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    from redbot_hil.run import READY_TIMEOUT_S, RoleError, RunOptions, prepare, run

    opts = RunOptions(seconds=args.seconds, transport=args.transport, plant=args.plant, mode=args.mode,
                      params=args.params, config=args.config, overrides=list(args.overrides), plot=args.plot,
                      baseline=args.baseline, viewer=args.viewer, video=args.video, root=args.root, ports=args.ports,
                      cpg=args.cpg, trajectory=args.trajectory,
                      ready_timeout_s=READY_TIMEOUT_S if args.ready_timeout is None else args.ready_timeout)
    plan = prepare(opts)

    def on_term(*_):
        raise SystemExit(143)   # unwinds through Loop.close(): every role is ended

    signal.signal(signal.SIGTERM, on_term)
    try:
        report = run(opts, plan)
    except RoleError as e:
        print(f"redbot-hil run: {e}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        from supervisor.report import print_table

        print_table(report)
    return 0
