"""Subcommands of this package for `redbot-hil` (see redbot_hil/cli.py): `controller`, `set`, and the staged
GA's half of `evolve` (add_evolve_args, run_evolve; walk/cli.py registers the command).

Flag types shared with other packages: `ParamsFile` (an evolved parameter file, checked when parsed),
`GaitTarget` (--freq / --phase in the network's range, controller.spiking.stages.check_targets).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.errors import UsageError
from common.roleargs import NameOrFile, Number, OutputDir, OutputFile, TextFile, add_command


class ParamsFile(TextFile):
    """argparse type of --params: a parameter file controller.spiking.params reads (checked when parsed)."""

    def __init__(self):
        super().__init__("JSON parameter file (redbot-hil evolve --out)")

    def __call__(self, text: str) -> str:
        super().__call__(text)
        from common.roleargs import paths_checked
        from controller.spiking.params import ParamsError, load_params

        if not paths_checked():
            return text

        try:
            load_params(text)
        except ParamsError as e:
            why = str(e).removeprefix(f"parameter file {text!r}: ").removeprefix(f"{text}: ")
            self.fail(text, why)
        return text


def check_params_key(cfg) -> None:
    """The config's controller.params (from a config file or -o) checked as --params is: UsageError naming the key."""
    if cfg.controller.params is not None and cfg.controller.cpg == "ifa":
        try:
            ParamsFile()(cfg.controller.params)
        except argparse.ArgumentTypeError as e:
            raise UsageError(f"config key 'controller.params' = {e}") from None


class GaitTarget(Number):
    """argparse type of --freq / --phase: a number the network reaches (controller.spiking.stages.check_targets)."""

    def __init__(self, which: str):
        super().__init__()
        self.which = which

    def __call__(self, text: str) -> float:
        from controller.spiking.stages import FREQ_RANGE_HZ, check_targets

        try:
            v = float(text)
        except ValueError:
            v = float("nan")
        try:
            check_targets(v, 90.0) if self.which == "freq" else check_targets(FREQ_RANGE_HZ[0], v)
        except ValueError as e:
            self.fail(text, f"allowed: {str(e).rsplit(': ', 1)[-1]}")
        return v


def add_evolve_args(p: argparse.ArgumentParser) -> None:
    """The staged GA's options of `evolve` (walk/cli.py registers the command)."""
    p.add_argument("--freq", type=GaitTarget("freq"), metavar="HZ",
                   help="walking frequency, 0.5..3.5 Hz (the staged GA needs it; the walk stage: evolve at it first, "
                        "or with --params slow or speed that network to it)")
    p.add_argument("--phase", type=GaitTarget("phase"), metavar="DEG",
                   help="knee burst lag after the hip, 1..175 deg (the staged GA needs it)")
    p.add_argument("--profile", metavar="human|FILE.csv", type=NameOrFile("CSV gait profile", (".csv",)),
                   help="also evolve the hip and knee pools to this profile ('human' = bundled measured curve); the "
                        "walk stage: first fit the start network's pools to it, its oscillator kept (e.g. "
                        "controller/data/planned_gait_1p5hz.csv, a profile the free planar robot can walk)")
    p.add_argument("--seed", type=Number(0, 2**32 - 1, integer=True), default=0, metavar="N",
                   help="GA seed, 0..4294967295 (same seed, same result; default 0)")
    p.add_argument("--topology", default="redbot", metavar="NAME|FILE.json",
                   type=NameOrFile("JSON network topology", (".json",)),
                   help="network description: a bundled name (redbot, lewis12) or a JSON file (default redbot)")
    p.add_argument("--out", default="evolved_params.json", metavar="FILE", type=OutputFile(create_parent=True),
                   help="parameter file to write, its directory created (default ./evolved_params.json; "
                        "--json names it as params_file)")
    p.add_argument("--dt-ms", type=Number(0.05, 1.0, unit="ms"), default=1.0, metavar="MS",
                   help="integration step the network is evolved (and later run) at, 0.05..1 ms (default 1)")
    p.add_argument("--period-term", action="store_true",
                   help="extension beyond seed A: also score the measured period, so the onset-to-onset "
                        "frequency matches the target more closely")
    p.add_argument("--no-adaptation-reset", action="store_true",
                   help="claim A11's ablation: no adaptation reset after t_reset of silence (t_reset = 1000 s)")
    p.add_argument("--json", action="store_true", help="print one JSON line with the result on stdout")
    p.add_argument("--plot", metavar="DIR", type=OutputDir(),
                   help="write Fig. 3/5/6/7b PNGs into DIR (runs the frequency and phase sweeps)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands (`evolve` is registered by walk/cli.py, which adds the walk stage to it)."""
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

    missing = [flag for flag, v in (("--freq", args.freq), ("--phase", args.phase)) if v is None]
    if missing:
        raise UsageError(f"the staged GA needs {' and '.join(missing)} (or --stage walk)")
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

    p = add_command(sub, "controller", help="run the controller process (network -> servo commands on the bus)",
                    description="Tick loop on absolute deadlines (realtime) or command by command (lockstep); "
                                "prints READY controller, and writes its report at exit (--report).",
                    examples=["redbot-hil controller --listen tcp/127.0.0.1:7448 --connect tcp/127.0.0.1:7447",
                              "redbot-hil controller --params gait.json --seconds 10 --json"],
                    func=run_controller)
    add_bus_args(p)
    add_role_args(p, seconds_help="stop after S s (wall time in realtime, plant time in lockstep); "
                                  "default: until SIGTERM")
    g = p.add_argument_group("controller")
    g.add_argument("--cpg", choices=CPGS.names(),
                   help="the CPG (controller.cpgs): " + "; ".join(f"{e.name}: {e.help}" for e in CPGS)
                        + " (default controller.cpg)")
    g.add_argument("--params", metavar="FILE", type=ParamsFile(),
                   help="evolved parameter file (default: controller.params, else the bundled 1.5 Hz human gait)")
    g.add_argument("--record", metavar="FILE", type=OutputFile(),
                   help="record every frame sent and received (.log, .blf, ...)")
    g.add_argument("--sched-fifo", action="store_true", help="ask for SCHED_FIFO (also controller.sched_fifo)")
    g.add_argument("--spin-us", type=Number(0, 100_000, unit="us"), metavar="US",
                   help="busy-wait this long before each deadline, 0..100000 us (default 200)")
    g.add_argument("--blend-s", type=Number(0, 60, above=True, unit="s"), metavar="S",
                   help="cross-fade length of a live network swap, > 0 and <= 60 s (default 0.3)")
    g.add_argument("--no-reconfig", action="store_true", help="do not start the re-configuration worker")


def _register_set(sub: argparse._SubParsersAction) -> None:
    from bus.args import add_bus_args

    p = add_command(sub, "set", help="ask a running controller for a new gait (sends a GAIT_SET frame)",
                    description="Sends GAIT_SET on redbot/<id>/gait/set; the controller re-evolves and swaps the "
                                "network in without a jump. Next to a running `redbot-hil run` it finds the "
                                "controller by itself (the run file); else --connect, --config or --run-dir.",
                    examples=["redbot-hil set --freq 2.0 --phase 45 --wait 10",
                              "redbot-hil set --freq 1.2 --phase 60 --connect tcp/192.0.2.10:7447 --json"],
                    func=run_set)
    add_bus_args(p, run_file=True)
    g = p.add_argument_group("gait")
    g.add_argument("--freq", type=GaitTarget("freq"), required=True, metavar="HZ",
                   help="stepping frequency, 0.5..3.5 Hz (what the network reaches)")
    g.add_argument("--phase", type=GaitTarget("phase"), required=True, metavar="DEG",
                   help="knee lag after the hip, 1..175 deg")
    g.add_argument("--request-id", type=Number(0, 255, integer=True), metavar="N", help="0..255 (default: random)")
    g.add_argument("--wait", type=Number(0, 3600, unit="s"), default=0.0, metavar="S",
                   help="wait up to S s (0..3600) for the controller's answer (swapped, rejected or failed)")
    g.add_argument("--json", action="store_true", help="print the answers as one JSON line")


def run_controller(args: argparse.Namespace) -> int:
    from common.lifecycle import run_role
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
    check_params_key(cfg)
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
    where = getattr(args, "run_file", None)
    if args.json:
        print(json.dumps({"request_id": rid, "freq_hz": args.freq, "phase_deg": args.phase, "matched": matched,
                          "answers": states, "run_file": where}))
    else:
        print(f"GAIT_SET request {rid}: {args.freq:g} Hz, {args.phase:g} deg sent"
              + (f" to the run of {where}" if where else "")
              + (f"; answers: {', '.join(states) or 'none'}" if args.wait > 0 else ""))
    if not matched and not states:
        z = cfg.transport.zenoh
        eps = ", ".join([*z.connect, *z.peers.values()]) or "no endpoint (multicast scouting is off)"
        print(f"redbot-hil set: no controller of robot {cfg.robot_id} subscribed (tried {eps}); start "
              f"`redbot-hil run` in this directory (set finds it), or give --connect, --config or --run-dir",
              file=sys.stderr)
        return 1
    if args.wait > 0:
        return 0 if states and states[-1] == "swapped" else 1
    return 0
