"""`redbot-hil` entry point.

Each package contributes its subcommands through a `register(subparsers)` function in its own
`cli` module, so this file only lists them. A subcommand's handler returns the exit code; bad
arguments exit with code 2 and one line on stderr (argparse's convention, kept everywhere).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from common.config import ConfigError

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


class UsageError(Exception):
    """A bad argument or input file: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="redbot-hil", description="Spiking-CPG biped hardware-in-the-loop co-simulation.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UsageError, ConfigError) as e:
        print(f"redbot-hil {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
