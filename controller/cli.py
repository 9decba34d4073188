"""Subcommands of this package for `redbot-hil` (see redbot_hil/cli.py): `evolve`, `controller`, `set`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.errors import UsageError
from common.roleargs import seconds


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands."""
    p = sub.add_parser("evolve", help="evolve a spiking CPG for a walking frequency and hip-knee phase",
                       description="Staged GA of seed A: frequency, gait (hip-to-knee phase), optionally joint profiles.")
    p.add_argument("--freq", type=float, required=True, metavar="HZ", help="walking frequency, 0.5..3.5 Hz")
    p.add_argument("--phase", type=float, required=True, metavar="DEG", help="knee burst lag after the hip, 1..175 deg")
    p.add_argument("--profile", metavar="human|FILE.csv",
                   help="also evolve the hip and knee pools to this profile ('human' = bundled measured curve)")
    p.add_argument("--seed", type=int, default=0, help="GA seed (same seed, same result)")
    p.add_argument("--topology", default="redbot", metavar="NAME|FILE.json", help="network description")
    p.add_argument("--out", default="evolved_params.json", metavar="FILE", help="parameter file to write")
    p.add_argument("--dt-ms", type=float, default=1.0, metavar="MS",
                   help="integration step the network is evolved (and later run) at, 0.05..1 ms (default 1)")
    p.add_argument("--period-term", action="store_true",
                   help="extension beyond seed A: also score the measured period, so the onset-to-onset "
                        "frequency matches the target more closely")
    p.add_argument("--no-adaptation-reset", action="store_true",
                   help="claim A11's ablation: no adaptation reset after t_reset of silence (t_reset = 1000 s)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the result on stdout")
    p.add_argument("--plot", metavar="DIR", help="write Fig. 3/5/6/7b PNGs (runs the frequency and phase sweeps)")
    p.set_defaults(func=run_evolve)
    _register_controller(sub)
    _register_set(sub)


class _Progress:
    """A rich progress bar on a terminal; silent otherwise."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._bar = None
        self._tasks: dict[str, int] = {}

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            from controller.spiking.stages import STAGE_LIMITS

            self._limits = STAGE_LIMITS
            self._bar = Progress(TextColumn("{task.description:<14}"), BarColumn(), TextColumn("gen {task.completed:>2.0f}"),
                                 TextColumn("best {task.fields[best]}"), TimeElapsedColumn(), console=None, transient=False)
            self._bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)

    def __call__(self, stage: str, rep) -> None:
        if self._bar is None:
            return
        if stage not in self._tasks:
            for tid in self._tasks.values():  # a finished stage: fill its bar
                self._bar.update(tid, total=self._bar.tasks[tid].completed or 1)
            self._tasks[stage] = self._bar.add_task(stage, total=self._limits[stage][0], best="-")
        self._bar.update(self._tasks[stage], completed=rep.generation, best=f"{rep.best_fitness:.3g}")


def run_evolve(args: argparse.Namespace) -> int:
    from controller.spiking.gaitdata import GaitDataError, load_profile
    from controller.spiking.network import TopologyError
    from controller.spiking.params import save_params
    from controller.spiking.stages import EvolutionError, check_targets, evolve

    try:
        check_targets(args.freq, args.phase)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if not (0.05 <= args.dt_ms <= 1.0):
        raise UsageError(f"--dt-ms {args.dt_ms} is not allowed: use 0.05..1 ms")
    profile = None
    if args.profile is not None:
        try:
            profile = load_profile(args.profile)
        except GaitDataError as e:
            raise UsageError(str(e)) from None
    if args.plot:
        plot_dir = Path(args.plot)
        try:
            plot_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--plot {args.plot}: cannot create directory ({e.strerror})") from None
    show = sys.stderr.isatty()
    try:
        with _Progress(show) as progress:
            res = evolve(args.freq, args.phase, profile=profile, seed=args.seed, topology=args.topology,
                         on_generation=progress, period_term=args.period_term, dt_s=args.dt_ms * 1e-3,
                         adaptation_reset=not args.no_adaptation_reset)
    except TopologyError as e:
        raise UsageError(str(e)) from None
    except EvolutionError as e:
        print(f"redbot-hil evolve: {e}", file=sys.stderr)
        return 1
    try:
        save_params(res.params, args.out)
    except OSError as e:
        raise UsageError(f"--out {args.out}: cannot write ({e.strerror})") from None
    out = res.to_json()
    out["params_file"] = str(args.out)
    if args.plot:
        from controller.spiking import plots

        out["plots"] = plots.write_all(Path(args.plot), res, profile, seed=args.seed, topology=args.topology,
                                       phase_deg=args.phase, progress=show, period_term=args.period_term)
    if args.json:
        print(json.dumps(out))
    else:
        for s in res.stages:
            print(f"{s.name:<13} generations {s.generations:>2}  fitness {s.fitness:.3g}  "
                  f"{'converged' if s.converged else 'NOT converged'}  {s.wall_s:.2f} s")
        for suffix, label in (("", f"dt {args.dt_ms:g} ms"), ("_at_reference_dt", f"dt {out['reference_dt_s'] * 1e3:g} ms")):
            def num(key: str, fmt: str, suffix: str = suffix) -> str:
                v = out.get(key + suffix)
                return "-" if v is None else format(v, fmt)
            line = (f"{label}: frequency {num('frequency_hz', '.3f')} Hz (seed A formula {num('frequency_paper_hz', '.3f')}"
                    f" Hz), duty {num('duty', '.3f')}, phase {num('phase_deg', '.2f')} deg (joint angles "
                    f"{num('angle_phase_deg', '.2f')} deg), fastest joint neuron {num('max_rate_hz', '.0f')} Hz")
            if res.mse_hip_deg2 is not None:
                line += f", MSE hip {num('mse_hip_deg2', '.2f')} deg^2, knee {num('mse_knee_deg2', '.2f')} deg^2"
            print(line)
        print(f"{'accepted' if out['accepted'] else 'NOT accepted'} (the seed's targets at both steps); wrote {args.out}")
    return 0


# -- `controller` and `set` (the controller process and its live re-configuration) ----------------


def _register_controller(sub: argparse._SubParsersAction) -> None:
    from bus.args import add_bus_args
    from common.roleargs import add_role_args
    from controller.cpgs import CPGS

    p = sub.add_parser("controller", help="run the controller process (network -> servo commands on the bus)",
                       description="Tick loop on absolute deadlines (realtime) or command by command (lockstep); "
                                   "prints READY controller, and writes its report at exit (--report).")
    add_bus_args(p)
    add_role_args(p, seconds_help="stop after S s (wall time in realtime, plant time in lockstep); "
                                  "default: until SIGTERM")
    g = p.add_argument_group("controller")
    g.add_argument("--cpg", choices=CPGS.names(), metavar=CPGS.metavar(),
                   help="the CPG (controller.cpgs): " + "; ".join(f"{e.name}: {e.help}" for e in CPGS)
                        + " (default controller.cpg)")
    g.add_argument("--params", metavar="FILE",
                   help="evolved parameter file (default: controller.params, else the bundled 1.5 Hz human gait)")
    g.add_argument("--record", metavar="FILE", help="record every frame sent and received (.log, .blf, ...)")
    g.add_argument("--sched-fifo", action="store_true", help="ask for SCHED_FIFO (also controller.sched_fifo)")
    g.add_argument("--spin-us", type=float, metavar="US", help="busy-wait this long before each deadline (default 200)")
    g.add_argument("--blend-s", type=seconds, metavar="S", help="cross-fade length of a live network swap (default 0.3)")
    g.add_argument("--no-reconfig", action="store_true", help="do not start the re-configuration worker")
    p.set_defaults(func=run_controller)


def _register_set(sub: argparse._SubParsersAction) -> None:
    from bus.args import add_bus_args

    p = sub.add_parser("set", help="ask a running controller for a new gait (sends a GAIT_SET frame)",
                       description="Sends GAIT_SET on redbot/<id>/gait/set; the controller re-evolves and swaps "
                                   "the network in without a jump. Use --connect to reach the controller.")
    add_bus_args(p)
    p.add_argument("--freq", type=float, required=True, metavar="HZ", help="stepping frequency (the network reaches 0.5..3.5 Hz)")
    p.add_argument("--phase", type=float, required=True, metavar="DEG", help="knee lag after the hip (1..175 deg)")
    p.add_argument("--request-id", type=int, metavar="N", help="0..255 (default: random)")
    p.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="wait up to S s for the controller's answer (swapped, rejected or failed)")
    p.add_argument("--json", action="store_true", help="print the answers as one JSON object")
    p.set_defaults(func=run_set)


def run_controller(args: argparse.Namespace) -> int:
    from common.lifecycle import check_report_path, run_role
    from common.log import setup
    from common.roleargs import config_from_args
    from controller.runtime.realtime import SPIN_US_DEFAULT
    from controller.runtime.role import ControllerRole

    setup("controller")
    extra: dict = {}
    if args.cpg is not None:
        extra["controller.cpg"] = args.cpg
    if args.params is not None:
        extra["controller.params"] = args.params
    cfg = config_from_args(args, extra)
    if args.spin_us is not None and not (0.0 <= args.spin_us <= 100_000.0):
        raise UsageError(f"--spin-us {args.spin_us}: must be >= 0 and at most 100000")
    if args.blend_s is not None and args.blend_s > 60.0:
        raise UsageError(f"--blend-s {args.blend_s}: must be > 0 and at most 60")
    check_report_path(args.record, "--record")
    role = ControllerRole(cfg, seconds=args.seconds, spin_us=SPIN_US_DEFAULT if args.spin_us is None else args.spin_us,
                          record=args.record, blend_s=args.blend_s, reconfig=not args.no_reconfig,
                          sched_fifo=args.sched_fifo)
    return run_role(role, args.report, json_out=args.json)


def run_set(args: argparse.Namespace) -> int:
    import random

    from bus.codec import FrameError
    from bus.transport import TransportError
    from bus.transports import open_transport
    from common.roleargs import config_from_args
    from controller.runtime.reconfigurator import request_gait

    cfg = config_from_args(args)
    rid = random.randrange(256) if args.request_id is None else args.request_id
    if not 0 <= rid <= 255:
        raise UsageError(f"--request-id {rid}: must be 0..255")
    if not (args.wait == args.wait and 0 <= args.wait <= 3600):
        raise UsageError(f"--wait {args.wait}: must be 0..3600 s")
    try:
        tr = open_transport(cfg, "set", subscribe=("gait/set",) if args.wait > 0 else ())
    except TransportError as e:
        raise UsageError(str(e)) from None
    try:
        matched, answers = request_gait(tr, cfg.robot_id, args.freq, args.phase, rid, wait_s=args.wait)
    except FrameError as e:   # frequency or phase outside what the frame carries
        raise UsageError(str(e)) from None
    finally:
        tr.close()
    states = [a.state.name.lower() for a in answers]
    if args.json:
        print(json.dumps({"request_id": rid, "freq_hz": args.freq, "phase_deg": args.phase, "matched": matched,
                          "answers": states}))
    else:
        print(f"GAIT_SET request {rid}: {args.freq} Hz, {args.phase} deg sent"
              + ("" if matched else " (no controller subscribed yet)")
              + (f"; answers: {', '.join(states) or 'none'}" if args.wait > 0 else ""))
    if args.wait > 0:
        return 0 if states and states[-1] == "swapped" else 1
    return 0
