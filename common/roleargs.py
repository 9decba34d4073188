"""Command-line flags every role shares, and how they become the one config.

    add_config_args(parser)      --config FILE, -o KEY=VALUE, --robot-id, --mode
    add_role_args(parser, ...)   --seconds S, --report FILE and --json of a long-running role
    config_from_args(args)       config file < -o overrides < explicit flags -> common.config.Config
    seconds(text)                argparse type of every duration flag: a finite number > 0
    OneLineParser, role_main     `python -m <role>`: bad arguments are one line and exit code 2

The bus flags (--transport, --listen, --connect, ...) are added by bus.args, whose choices come from
the transport registry; config_from_args maps them all, so a flag means the same in every process.
"""
from __future__ import annotations

import argparse
import math
import sys

from common.config import Config, load_config, parse_override
from common.errors import UsageError

FLAG_KEYS = {   # flag attribute -> config key
    "robot_id": "robot_id",
    "mode": "mode",
    "transport": "transport.kind",
    "zenoh_mode": "transport.zenoh.mode",
    "channel": "transport.can.channel",
    "interface": "transport.can.interface",
    "listen": "transport.zenoh.listen",
    "connect": "transport.zenoh.connect",
}
MODES = ("realtime", "lockstep")


def seconds(text: str) -> float:
    """argparse type of a duration: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text}: must be a number > 0")
    return v


def add_config_args(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    g = parser.add_argument_group("configuration")
    g.add_argument("--config", metavar="FILE", help="TOML configuration file (common/config.py)")
    g.add_argument("-o", "--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config key, e.g. -o controller.tick_hz=500 (repeatable)")
    g.add_argument("--robot-id", type=int, metavar="N", help="robot id 1..15 (Zenoh namespace and CAN id)")
    g.add_argument("--mode", choices=MODES, metavar="|".join(MODES), help="loop mode (default realtime)")
    return g


def add_role_args(parser: argparse.ArgumentParser, seconds_help: str = "stop after S s (default: until SIGTERM)",
                  report_help: str = "write the role's JSON report here at exit", seconds_aliases=()) -> None:
    g = parser.add_argument_group("run")
    g.add_argument("--seconds", *seconds_aliases, dest="seconds", type=seconds, metavar="S", help=seconds_help)
    g.add_argument("--report", metavar="FILE", help=report_help)
    g.add_argument("--json", action="store_true", help="also print the report as one JSON line on stdout at exit")


def config_from_args(args: argparse.Namespace, extra: dict | None = None) -> Config:
    """Config file < -o overrides < explicit flags < `extra` (a role's own flags as config keys).
    Raises common.errors.ConfigError (exit code 2 in the CLI)."""
    overrides: dict = {}
    for text in getattr(args, "overrides", None) or []:
        k, v = parse_override(text)
        overrides[k] = v
    for attr, key in FLAG_KEYS.items():
        v = getattr(args, attr, None)
        if v is not None:
            overrides[key] = list(v) if isinstance(v, list) else v
    overrides.update(extra or {})
    return load_config(getattr(args, "config", None), overrides)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose bad-argument message is one line on stderr with exit code 2, as for any bad input."""

    def __init__(self, *args, role: str, **kwargs):
        super().__init__(*args, **kwargs)
        self.role = role

    def error(self, message: str):
        self.exit(2, f"{self.role}: error: {message}\n")


def role_main(role: str, add_args, handler, argv: list[str] | None, description: str) -> int:
    """`python -m <role>`: parse the role's flags, run `handler(args)`; a UsageError (ConfigError too) is
    one line `<role>: error: ...` and exit code 2 (the same flags and exit codes as `redbot-hil <role>`)."""
    parser = OneLineParser(prog=f"python -m {role}", description=description, role=role)
    add_args(parser)
    args = parser.parse_args(argv)
    try:
        return handler(args)
    except UsageError as e:
        print(f"{role}: error: {e}", file=sys.stderr)
        return 2


def run_parsed(args: argparse.Namespace, prog: str) -> int:
    """Run a parsed subcommand's handler: a UsageError (ConfigError too) is one line and exit code 2,
    Ctrl-C exit code 130."""
    try:
        return int(args.func(args) or 0)
    except UsageError as e:
        print(f"{prog} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def subcommands_main(register, argv: list[str] | None = None, prog: str = "redbot-hil") -> int:
    """`python -m <package>`: a parser of this package's subcommands only (`register(subparsers)`), so a
    role starts even while another package's CLI is broken; the same flags and exit codes as redbot-hil."""
    parser = argparse.ArgumentParser(prog=prog)
    register(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    return run_parsed(parser.parse_args(sys.argv[1:] if argv is None else argv), prog)
