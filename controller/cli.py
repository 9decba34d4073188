"""Subcommands of this package for `redbot-hil` (see redbot_hil/cli.py): `evolve`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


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
    p.add_argument("--period-term", action="store_true",
                   help="extension beyond seed A: also score the measured period, so the onset-to-onset "
                        "frequency matches the target more closely")
    p.add_argument("--json", action="store_true", help="print one JSON object with the result on stdout")
    p.add_argument("--plot", metavar="DIR", help="write Fig. 3/5/6/7b PNGs (runs the frequency and phase sweeps)")
    p.set_defaults(func=run_evolve)


class _Progress:
    """A rich progress bar on a terminal; silent otherwise."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._bar = None
        self._tasks: dict[str, int] = {}

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            from controller.stages import STAGE_LIMITS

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
    from redbot_hil.cli import UsageError

    from controller.gaitdata import GaitDataError, load_profile
    from controller.network import TopologyError
    from controller.params import save_params
    from controller.stages import EvolutionError, check_targets, evolve

    try:
        check_targets(args.freq, args.phase)
    except ValueError as e:
        raise UsageError(str(e)) from None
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
                         on_generation=progress, period_term=args.period_term)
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
        from controller import plots

        out["plots"] = plots.write_all(Path(args.plot), res, profile, seed=args.seed, topology=args.topology,
                                       phase_deg=args.phase, progress=show, period_term=args.period_term)
    if args.json:
        print(json.dumps(out))
    else:
        for s in res.stages:
            print(f"{s.name:<13} generations {s.generations:>2}  fitness {s.fitness:.3g}  "
                  f"{'converged' if s.converged else 'NOT converged'}  {s.wall_s:.2f} s")
        line = f"frequency {res.frequency_hz:.3f} Hz (seed A formula {res.frequency_paper_hz:.3f} Hz), phase {res.phase_deg:.2f} deg"
        if res.mse_hip_deg2 is not None:
            line += f", MSE hip {res.mse_hip_deg2:.2f} deg^2, knee {res.mse_knee_deg2:.2f} deg^2"
        print(line)
        print(f"wrote {args.out}")
    return 0
