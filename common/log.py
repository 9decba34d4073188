"""Logging set-up shared by every process: one line per message on stderr, prefixed with the role.

Modules log through `logging.getLogger(__name__)`; a process's entry point calls `setup(role)` once.
Nothing is configured at import, so a library user keeps their own logging.
"""
from __future__ import annotations

import logging
import sys


def setup(role: str, level: int = logging.INFO) -> None:
    """Messages of every module at `level` and above go to stderr as `<role>: <message>`."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, "_redbot", False):
            root.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{role}: %(message)s"))
    handler._redbot = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level)
