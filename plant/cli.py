"""`redbot-hil plant` / `python -m plant`: the plant role (plant/process.py) behind the bus.

Flags: the bus flags (bus/args.py), `--plant NAME[:ARG]` (plant.plants.PLANTS: mujoco, fmu:PATH),
`--root boom|planar`, `--ankles`, `--seconds S` (wall seconds in real time, plant seconds in lock step),
`--report FILE`, `--trajectory FILE.npz`, `--record FILE`. Lifecycle, READY line, report and bounded
exit: common.lifecycle.run_role. Arguments are checked before MuJoCo and Zenoh are imported.
"""
from __future__ import annotations

import argparse

from common.errors import UsageError
from plant.plants import PLANTS

ROOTS = ("boom", "planar")  # plant.model.ROOTS, repeated so that checking arguments needs no MuJoCo import


def add_plant_args(p: argparse.ArgumentParser) -> None:
    from bus.args import add_bus_args
    from common.roleargs import add_role_args

    add_bus_args(p)
    add_role_args(p, seconds_help="stop after S s of wall time (realtime) or of plant time (lockstep); "
                                  "default: until SIGTERM")
    g = p.add_argument_group("plant")
    g.add_argument("--plant", metavar=PLANTS.metavar(), help="plant implementation (default: config plant.kind)")
    g.add_argument("--root", metavar="|".join(ROOTS), help="root of the model: boom (torso pitch held) or planar")
    g.add_argument("--ankles", action="store_true", help="drive the ankles too (seven-link model, six servos)")
    g.add_argument("--trajectory", metavar="FILE.npz", help="on exit, write per-command qpos, qvel, time (numpy .npz)")
    g.add_argument("--record", metavar="FILE", help="record every frame sent and received (bus.recording)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `plant` subcommand."""
    p = sub.add_parser("plant", help="run the plant (MuJoCo RedBot) behind the bus",
                       description="Plant role: receives servo commands, steps the physics, publishes feedback and status.")
    add_plant_args(p)
    p.set_defaults(func=run_plant)


def plant_config(args: argparse.Namespace):
    """The one config with --plant, --root and --ankles folded in; UsageError / ConfigError naming the flag or key."""
    from common.roleargs import config_from_args

    extra: dict = {}
    if args.plant is not None:
        extra.update(PLANTS.overrides(args.plant, "--plant"))
    if args.root is not None:
        if args.root not in ROOTS:
            raise UsageError(f"--root {args.root!r}: allowed: {', '.join(ROOTS)}")
        extra["plant.root"] = args.root
    if args.ankles:
        extra["plant.ankles_driven"] = True
    return config_from_args(args, extra)


def run_plant(args: argparse.Namespace) -> int:
    from common.lifecycle import check_report_path, run_role
    from common.log import setup
    from plant.process import PlantRole

    setup("plant")
    config = plant_config(args)
    for flag in ("trajectory", "record"):
        check_report_path(getattr(args, flag), f"--{flag}")
    role = PlantRole(config, seconds=args.seconds, trajectory=args.trajectory, record=args.record)
    return run_role(role, args.report, json_out=args.json)


def main(argv: list[str] | None = None) -> int:
    """`python -m plant`."""
    from common.roleargs import role_main

    return role_main("plant", add_plant_args, run_plant, argv, "Plant role of redbot-hil (see `redbot-hil plant`).")
