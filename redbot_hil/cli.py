"""`redbot-hil` entry point.

Each package contributes its subcommands through a `register(subparsers)` function in its own
`cli` module, so this file only lists them. A subcommand's handler returns the exit code; bad
arguments exit with code 2 and one line on stderr (argparse's convention, kept everywhere).
"""
from __future__ import annotations

import argparse
import importlib

from common.roleargs import run_parsed

# Modules that add subcommands; each exposes register(subparsers).
SUBCOMMAND_MODULES = (
    "controller.cli",
    "controller.matsuoka.cli",
    "bus.cli",
    "plant.cli",
    "supervisor.cli",
    "redbot_hil.run_cli",
    "fmu.cli",
    "deploy.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="redbot-hil", description="Spiking-CPG biped hardware-in-the-loop co-simulation.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_parsed(build_parser().parse_args(argv), "redbot-hil")
