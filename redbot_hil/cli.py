"""`redbot-hil` entry point.

Each package contributes its subcommands through a `register(subparsers)` function in its own
`cli` module, so this file only lists them. A subcommand's handler returns the exit code; bad
input exits with code 2 and one line on stderr, any other error with code 1 and one line
(REDBOT_HIL_DEBUG=1 adds the traceback): common.roleargs.guard.
"""
from __future__ import annotations

import argparse
import importlib

from common import roleargs

# Modules that add subcommands; each exposes register(subparsers).
SUBCOMMAND_MODULES = (
    "controller.cli",
    "walk.cli",
    "controller.matsuoka.cli",
    "bus.cli",
    "plant.cli",
    "supervisor.cli",
    "redbot_hil.run_cli",
    "fmu.cli",
    "deploy.cli",
)


def build_parser() -> argparse.ArgumentParser:
    return roleargs.build_parser([importlib.import_module(name).register for name in SUBCOMMAND_MODULES])


def main(argv: list[str] | None = None) -> int:
    """The exit code (argparse's own exits too, so that main() can be called in-process)."""
    args = roleargs.parse(build_parser(), argv)
    return args if isinstance(args, int) else roleargs.run_parsed(args, "redbot-hil")
