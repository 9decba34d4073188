"""Subcommands of this package for `redbot-hil` (see redbot_hil/cli.py)."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add this package's subcommands (none yet)."""
