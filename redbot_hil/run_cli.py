"""`redbot-hil run`: the main command (redbot_hil/run.py) - three role processes, then the supervisor's report.

Prints the endpoints the roles listen on (stderr) and, on a terminal, a progress line while the roles start
and run; then the report: a verdict, the settings and a table (rich), or with --json one JSON line on stdout.
While it runs, the run file (./.redbot-run.toml, or in --run-dir) lets `set`, `dump`, `record`, `replay`,
`bridge` and `health` find the roles. Bad input: one line, exit code 2 (checked before any process starts
where possible; a role that refuses its input also gives 2). A role that dies or never becomes ready: one
line with its stderr tail, exit code 1. Ctrl-C or SIGTERM: the roles stop, the partial report headed
"interrupted after N s" is printed, exit code 130 or 143.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading

from common.roleargs import RUN_FILE


def _ports(text: str) -> tuple[int, int, int]:
    try:
        parts = tuple(int(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: three port numbers, e.g. 7447,7448,7449") from None
    if len(parts) != 3 or not all(1 <= p <= 65535 for p in parts):
        raise argparse.ArgumentTypeError(f"{text!r}: three port numbers 1..65535 (supervisor, plant, controller)")
    return parts  # type: ignore[return-value]


_ports.kind = "ports"   # type: ignore[attr-defined]


def register(sub: argparse._SubParsersAction) -> None:
    from bus.args import add_transport_args
    from bus.faults import parse_fault
    from common.config import FRICTION_RANGE, SLOPE_MAX_DEG
    from common.roleargs import (
        MODES,
        Number,
        OutputDir,
        OutputFile,
        Spec,
        add_command,
        add_config_file_args,
        robot_id,
        seconds,
    )
    from controller.cli import ParamsFile
    from controller.cpgs import CPGS
    from plant.cli import ROOTS
    from plant.disturbances import parse_push
    from plant.plants import PLANTS

    p = add_command(sub, "run", help="run supervisor, plant and controller as separate processes; print the report",
                    description="Starts the three roles (Zenoh peers on loopback by default), runs S seconds "
                                "(lock step: S s of plant time), stops them and prints the supervisor's report: "
                                "a verdict, the settings, the figures. While it runs, `set`, `dump` and `record` "
                                f"started in the same directory find its roles (./{RUN_FILE}).",
                    examples=["redbot-hil run --seconds 10", "redbot-hil run --mode lockstep --seconds 5 --json",
                              "redbot-hil run --params gait.json --plot out/",
                              "redbot-hil run --root planar --push 0.3@5 --fault cmd:loss=0.1 --json",
                              "redbot-hil set --freq 2.0 --phase 45 --wait 10     # beside a running run"],
                    func=run_command)
    p.add_argument("--seconds", type=seconds, default=10.0, metavar="S", help="run length (default 10)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON line")
    g = p.add_argument_group("configuration")
    add_config_file_args(g)
    g.add_argument("--robot-id", type=robot_id, metavar="N", help="robot id 1..15 (Zenoh namespace and CAN id)")
    g.add_argument("--mode", choices=MODES, help="loop mode (default realtime)")
    add_transport_args(g, endpoints=False)
    g.add_argument("--plant", metavar=PLANTS.metavar(), help="plant implementation (default mujoco)")
    g.add_argument("--root", choices=ROOTS, help="plant root: boom (default) or free planar")
    g.add_argument("--cpg", choices=CPGS.names(),
                   help="controller CPG: ifa (seed A, default) or matsuoka (seed B, ankles driven: plant --ankles)")
    g.add_argument("--params", metavar="FILE", type=ParamsFile(),
                   help="evolved parameter file (default: the bundled 1.5 Hz human gait)")
    g.add_argument("--ports", type=_ports, metavar="S,P,C", help="Zenoh listen ports (default: free ones)")
    g = p.add_argument_group("disturbances and faults")
    g.add_argument("--push", dest="pushes", action="append", default=[], metavar="IMPULSE_NS@TIME_S",
                   type=Spec(parse_push, ("0.5", "x@5", "0@5", "0.5@-1", "nan@5", "500@5")),
                   help="a horizontal push on the torso, e.g. 0.5@5 (0.5 N s forward at 5 s; negative: backward); "
                        "repeatable")
    g.add_argument("--slope-deg", type=Number(-SLOPE_MAX_DEG, SLOPE_MAX_DEG, unit="deg"), metavar="DEG",
                   help=f"ground slope, uphill + (default 0; the model takes +-{SLOPE_MAX_DEG:g})")
    g.add_argument("--friction", type=Number(*FRICTION_RANGE), metavar="MU", help="ground sliding friction (default 1.0)")
    g.add_argument("--fault", dest="faults", action="append", default=[], metavar="[cmd:|fb:]KIND=VALUE",
                   type=Spec(parse_fault, ("loss", "loss=2", "loss=-0.1", "delay_ms=x", "burst=50ms", "wobble=1",
                                           "up:loss=0.1", "jitter_ms=nan")),
                   help="a fault on the bus: loss=0.1, delay_ms=5, jitter_ms=2, burst=50ms@10s; cmd: the command "
                        "path, fb: the feedback path, no prefix: both; repeatable")
    g = p.add_argument_group("output")
    g.add_argument("--plot", metavar="DIR", type=OutputDir(), help="write the supervisor's PNG plots here")
    g.add_argument("--baseline", action="store_true", help="run cyclictest in the same window, print beside ours")
    g.add_argument("--viewer", action="store_true", help="open MuJoCo's viewer (needs a display)")
    g.add_argument("--video", metavar="FILE.gif", type=OutputFile((".gif",)),
                   help="render the run offscreen (needs an EGL/OSMesa GL backend)")
    g.add_argument("--trajectory", metavar="FILE.npz", type=OutputFile((".npz",)),
                   help="keep the plant's per-command qpos/qvel/time dump here")
    g.add_argument("--run-dir", metavar="DIR", type=OutputDir(), default=".",
                   help=f"write the run file {RUN_FILE} here while the run runs (default: the working directory)")
    g.add_argument("--ready-timeout", type=seconds, default=None, metavar="S", help="wait this long for each READY (60)")


class _Progress:
    """A progress line on a terminal (rich, on stderr): which role starts, then the run's seconds."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[what]}"),
                            TimeElapsedColumn(), console=Console(stderr=True), transient=True)
        self.task = None

    def __enter__(self):
        self.bar.__enter__()
        self.task = self.bar.add_task("starting", total=None, what="")
        return self

    def __exit__(self, *exc):
        self.bar.__exit__(*exc)

    def __call__(self, stage: str, role: str | None = None, elapsed_s: float = 0.0, total_s: float | None = None):
        if stage == "start":
            self.bar.update(self.task, description=f"starting the {role}", what="")
        elif stage == "running":
            what = f"{elapsed_s:.0f} / {total_s:g} s" if total_s else f"{elapsed_s:.0f} s of wall time (lock step)"
            self.bar.update(self.task, description="running", total=total_s, completed=elapsed_s, what=what)
        elif stage == "stopping":
            self.bar.update(self.task, description="stopping the roles, reading their reports", what="")


def _endpoints_line(plan) -> str:
    from redbot_hil.run import endpoints

    where = ", ".join(f"{role} {ep}" for role, ep in endpoints(plan).items())
    shown = os.path.join(plan.opts.run_dir, RUN_FILE) if plan.run_file else None
    tail = f"; while it runs, {shown} lets set, dump and record started there find them" if shown else ""
    return f"redbot-hil run: roles ready: {where}{tail}"


def run_command(args: argparse.Namespace) -> int:
    from redbot_hil.run import READY_TIMEOUT_S, RoleError, RunOptions, prepare, run

    overrides = list(args.overrides)
    for key, value in (("robot_id", args.robot_id), ("transport.can.channel", args.channel),
                       ("transport.can.interface", args.interface)):
        if value is not None:
            overrides.append(f"{key}={json.dumps(value)}")
    opts = RunOptions(seconds=args.seconds, transport=args.transport, plant=args.plant, mode=args.mode,
                      params=args.params, config=args.config, overrides=overrides, plot=args.plot,
                      baseline=args.baseline, viewer=args.viewer, video=args.video, root=args.root, ports=args.ports,
                      cpg=args.cpg, trajectory=args.trajectory, run_dir=args.run_dir, pushes=args.pushes,
                      slope_deg=args.slope_deg, friction=args.friction, faults=args.faults,
                      ready_timeout_s=READY_TIMEOUT_S if args.ready_timeout is None else args.ready_timeout)
    plan = prepare(opts)
    stop = threading.Event()
    caught: list[int] = []

    def on_signal(signum, _frame):
        caught.append(signum)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    show = not args.json and sys.stdout.isatty() and sys.stderr.isatty()
    try:
        if show:
            with _Progress() as progress:
                report = run(opts, plan, progress=progress, stop=stop,
                             announce=lambda p: progress.bar.console.print(_endpoints_line(p), highlight=False))
        else:
            report = run(opts, plan, stop=stop, announce=lambda p: print(_endpoints_line(p), file=sys.stderr,
                                                                          flush=True))
    except RoleError as e:
        if not caught:
            print(f"redbot-hil run: {e}", file=sys.stderr)
            return 1
        report = {"interrupted": {"after_s": None, "during": "start-up"}}
    if caught:
        report.setdefault("interrupted", {"after_s": None, "during": "start-up"})["signal"] = \
            signal.Signals(caught[0]).name
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        from supervisor.report import print_table

        print_table(report)
    return 128 + caught[0] if caught else 0
