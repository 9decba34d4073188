"""`redbot-hil plant` / `python -m plant`: run the plant role (plant/process.py) behind the bus.

Flags: the shared role flags (common/roleargs.py) plus `--plant mujoco|fmu:PATH`, `--root boom|planar`, `--ankles`,
`--seconds S` (wall seconds in real time, plant seconds in lock step), `--trajectory FILE.npz`, `--record FILE`.
Prints `READY plant` once the transport is open and the plant built; SIGTERM/SIGINT stop it (exit 0) after one
summary line on stderr (`plant: stopped {json}`). Bad input: one line on stderr, exit code 2. Arguments are
checked before MuJoCo and Zenoh are imported, so a mistake is reported at once.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import signal
import sys
import threading
from pathlib import Path

from common.config import Config
from common.roleargs import add_common_args, config_from_args

ROOTS = ("boom", "planar")  # plant.model.ROOTS, repeated so that checking arguments needs no MuJoCo import
FMU_MISSING = ("--plant fmu:PATH: the FMU plant is not yet available (issue 5 adds plant/fmu_plant.py); "
               "use --plant mujoco")


def add_plant_args(p: argparse.ArgumentParser) -> None:
    add_common_args(p)
    g = p.add_argument_group("plant")
    g.add_argument("--plant", metavar="mujoco|fmu:PATH", help="plant implementation (default: config plant.kind)")
    g.add_argument("--root", metavar="boom|planar", help="root of the model: boom (torso pitch held) or planar")
    g.add_argument("--ankles", action="store_true", help="drive the ankles too (seven-link model, six servos)")
    g.add_argument("--seconds", type=float, metavar="S",
                   help="stop after S s of wall time (realtime) or of plant time (lockstep); default: until SIGTERM")
    g.add_argument("--trajectory", metavar="FILE.npz", help="on exit, write per-command qpos, qvel, time (numpy .npz)")
    g.add_argument("--record", metavar="FILE", help="record every frame sent and received (bus.recording)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `plant` subcommand."""
    p = sub.add_parser("plant", help="run the plant (MuJoCo RedBot) behind the bus",
                       description="Plant role: receives servo commands, steps the physics, publishes feedback and status.")
    add_plant_args(p)
    p.set_defaults(func=run_plant)


def _usage_error(message: str) -> Exception:
    from redbot_hil.cli import UsageError

    return UsageError(message)


def plant_config(args: argparse.Namespace) -> Config:
    """The one config with --plant and --root folded in; raises UsageError / ConfigError naming the flag or key."""
    overrides = list(getattr(args, "overrides", None) or [])
    if args.root is not None:
        if args.root not in ROOTS:
            raise _usage_error(f"--root {args.root!r}: allowed: {', '.join(ROOTS)}")
        overrides.append(f'plant.root="{args.root}"')
    if args.plant is not None:
        kind, sep, path = args.plant.partition(":")
        if args.plant == "mujoco":
            overrides.append('plant.kind="mujoco"')
        elif kind == "fmu" and sep and path:
            overrides += ['plant.kind="fmu"', f"plant.fmu_path={json.dumps(path)}"]
        else:
            raise _usage_error(f"--plant {args.plant!r}: allowed: mujoco, fmu:PATH")
    ns = argparse.Namespace(**{**vars(args), "overrides": overrides})
    return config_from_args(ns)


def check_args(args: argparse.Namespace, config: Config) -> None:
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise _usage_error(f"--seconds {args.seconds!r}: must be a number > 0")
    for flag in ("trajectory", "record"):
        path = getattr(args, flag)
        if path is not None and not Path(path).resolve().parent.is_dir():
            raise _usage_error(f"--{flag} {path!r}: directory {str(Path(path).resolve().parent)!r} does not exist")
    if config.plant.kind == "fmu" and importlib.util.find_spec("plant.fmu_plant") is None:
        raise _usage_error(FMU_MISSING)


def make_plant(config: Config, ankles_driven: bool):
    """The plant config.plant.kind asks for; a bad model or calibration is a UsageError."""
    try:
        if config.plant.kind == "fmu":
            from plant.fmu_plant import FmuPlant  # issue 5: FmuPlant.from_config(config, ankles_driven=...)

            return FmuPlant.from_config(config, ankles_driven=ankles_driven)
        from plant.mujoco_plant import MujocoPlant

        return MujocoPlant.from_config(config, ankles_driven=ankles_driven)
    except (ValueError, OSError) as e:
        raise _usage_error(f"--plant {config.plant.kind}: {e}") from None


def open_recorder(path: str | None):
    """A bus.recording.Recorder for --record (format from the extension: .log, .blf, ...), or None."""
    if path is None:
        return None
    from bus.recording import Recorder

    try:
        return Recorder(path)
    except (ValueError, OSError) as e:
        raise _usage_error(f"--record {path!r}: {e}") from None


def run_plant(args: argparse.Namespace) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    config = plant_config(args)
    check_args(args, config)

    from bus.transport import TransportError, open_transport
    from plant.process import PlantProcess, Trajectory

    plant = make_plant(config, args.ankles)
    recorder = open_recorder(args.record)
    try:
        transport = open_transport(config, "plant", record_to=recorder)
    except (TransportError, ValueError) as e:
        if recorder is not None:
            recorder.close()
        raise _usage_error(f"--transport {config.transport.kind}: {e}") from None
    from bus import hosts

    clock_token = hosts.announce_on(transport, config.robot_id, "plant")  # its clock, for the supervisor (None: CAN)
    trajectory = Trajectory() if args.trajectory else None
    proc = PlantProcess(config, plant, transport, trajectory)
    print("READY plant", flush=True)
    rc = 0
    try:
        proc.run(stop, args.seconds)
    finally:
        transport.close()
        if recorder is not None:
            recorder.close()
        if trajectory is not None:
            try:
                trajectory.save(args.trajectory, proc.watchdog)
            except OSError as e:
                print(f"plant: error: --trajectory {args.trajectory!r}: {e.strerror or e}", file=sys.stderr)
                rc = 2
        plant.close()
        print("plant: stopped " + json.dumps(proc.summary()), file=sys.stderr, flush=True)
    del clock_token   # undeclared with the session
    from bus.cli import _exit_now   # a closing session or interpreter finalization never holds the exit

    _exit_now(rc)


def main(argv: list[str] | None = None) -> int:
    """`python -m plant`."""
    from common.roleargs import role_main

    return role_main("plant", add_plant_args, run_plant, argv, "Plant role of redbot-hil (see `redbot-hil plant`).")
