"""`redbot-hil plant` / `python -m plant`: the plant role (plant/process.py) behind the bus.

Flags: the bus flags (bus/args.py), `--plant NAME[:ARG]` (plant.plants.PLANTS: mujoco, fmu:PATH),
`--root boom|planar`, `--ankles`, `--seconds S` (wall seconds in real time, plant seconds in lock step),
`--report FILE`, `--trajectory FILE.npz`, `--record FILE`. Lifecycle, READY line, report and bounded
exit: common.lifecycle.run_role. Arguments are checked before MuJoCo and Zenoh are imported.
"""
from __future__ import annotations

import argparse

from plant.plants import PLANTS

ROOTS = ("boom", "planar")  # plant.model.ROOTS, repeated so that checking arguments needs no MuJoCo import


def add_plant_args(p: argparse.ArgumentParser) -> None:
    from bus.args import add_bus_args
    from common.roleargs import OutputFile, add_role_args

    add_bus_args(p)
    add_role_args(p, seconds_help="stop after S s of wall time (realtime) or of plant time (lockstep); "
                                  "default: until SIGTERM")
    g = p.add_argument_group("plant")
    g.add_argument("--plant", metavar=PLANTS.metavar(), help="plant implementation (default: config plant.kind)")
    g.add_argument("--root", choices=ROOTS, help="root of the model: boom (torso pitch held) or planar")
    g.add_argument("--ankles", action="store_true", help="drive the ankles too (seven-link model, six servos)")
    g.add_argument("--trajectory", metavar="FILE.npz", type=OutputFile((".npz",)),
                   help="on exit, write per-command qpos, qvel, time (numpy .npz)")
    g.add_argument("--record", metavar="FILE", type=OutputFile(),
                   help="record every frame sent and received (bus.recording)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `plant` subcommand."""
    from common.roleargs import add_command

    p = add_command(sub, "plant", help="run the plant (MuJoCo RedBot) behind the bus",
                    description="Plant role: receives servo commands, steps the physics, publishes feedback and "
                                "status; prints READY plant, and writes its report at exit (--report).",
                    examples=["redbot-hil plant --listen tcp/127.0.0.1:7447 --connect tcp/127.0.0.1:7448",
                              "redbot-hil plant --plant fmu:RedBotPlant.fmu --seconds 10 --json"],
                    func=run_plant)
    add_plant_args(p)


def plant_config(args: argparse.Namespace):
    """The one config with --plant, --root and --ankles folded in; UsageError / ConfigError naming the flag or key."""
    from common.roleargs import config_from_args

    extra: dict = {}
    if args.plant is not None:
        extra.update(PLANTS.overrides(args.plant, "--plant"))
    if args.root is not None:
        extra["plant.root"] = args.root
    if args.ankles:
        extra["plant.ankles_driven"] = True
    return config_from_args(args, extra)


def run_plant(args: argparse.Namespace) -> int:
    from common.lifecycle import run_role
    from common.log import setup
    from plant.process import PlantRole

    setup("plant")
    config = plant_config(args)
    role = PlantRole(config, seconds=args.seconds, trajectory=args.trajectory, record=args.record)
    return run_role(role, args.report, json_out=args.json)


def main(argv: list[str] | None = None) -> int:
    """`python -m plant`."""
    from common.roleargs import role_main

    return role_main("plant", add_plant_args, run_plant, argv, "Plant role of redbot-hil (see `redbot-hil plant`).")
