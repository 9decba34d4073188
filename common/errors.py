"""The errors every role shares.

A `UsageError` is something the user typed or handed over that cannot be used (a flag, a file, a
config value): every command prints it as one line and exits with code 2. `ConfigError` is the
usage error of the config model; its message names the key, the value and what is allowed.
"""
from __future__ import annotations


class UsageError(Exception):
    """A bad argument, input file or config value: printed as one line, exit code 2."""


class ConfigError(UsageError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""
