"""Command-line flags every role shares (controller, plant, supervisor, bridge, record, ...).

`add_common_args(parser)` adds them; `config_from_args(args)` turns them into the one validated
`common.config.Config` (file, then `-o key=value` overrides, then the explicit flags), so a flag
means the same thing in every process.
"""
from __future__ import annotations

import argparse

from common.config import Config, load_config


def add_common_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("configuration and transport")
    g.add_argument("--config", metavar="FILE", help="TOML configuration file (common/config.py)")
    g.add_argument("-o", "--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help="override one config key, e.g. -o controller.tick_hz=500 (repeatable)")
    g.add_argument("--robot-id", type=int, help="robot id 1..15 (Zenoh namespace and CAN id)")
    g.add_argument("--transport", choices=("zenoh", "can"), help="bus transport (default zenoh)")
    g.add_argument("--mode", choices=("realtime", "lockstep"), help="loop mode (default realtime)")
    g.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                   help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--connect", metavar="ENDPOINT", action="append", default=None,
                   help="Zenoh endpoint to connect to (repeatable)")
    g.add_argument("--zenoh-mode", choices=("peer", "client", "router"), help="Zenoh session mode (default peer)")
    g.add_argument("--channel", help="CAN channel, e.g. vcan0 or can0")
    g.add_argument("--interface", choices=("socketcan", "virtual"), help="python-can interface")


def config_from_args(args: argparse.Namespace) -> Config:
    """Config file < -o overrides < explicit flags. Raises common.config.ConfigError (exit code 2 in the CLI)."""
    overrides: dict = {}
    from common.config import parse_override

    for text in getattr(args, "overrides", None) or []:
        k, v = parse_override(text)
        overrides[k] = v
    flag_keys = {
        "robot_id": "robot_id",
        "transport": "transport.kind",
        "mode": "mode",
        "zenoh_mode": "transport.zenoh.mode",
        "channel": "transport.can.channel",
        "interface": "transport.can.interface",
    }
    for attr, key in flag_keys.items():
        v = getattr(args, attr, None)
        if v is not None:
            overrides[key] = v
    for attr, key in (("listen", "transport.zenoh.listen"), ("connect", "transport.zenoh.connect")):
        v = getattr(args, attr, None)
        if v is not None:
            overrides[key] = list(v)
    return load_config(getattr(args, "config", None), overrides)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose bad-argument message is one line on stderr with exit code 2, as for any bad input."""

    def __init__(self, *args, role: str, **kwargs):
        super().__init__(*args, **kwargs)
        self.role = role

    def error(self, message: str):
        self.exit(2, f"{self.role}: error: {message}\n")


def role_main(role: str, add_args, handler, argv: list[str] | None, description: str) -> int:
    """`python -m <role>`: parse the role's flags, run `handler(args)`; a UsageError or ConfigError is one
    line `<role>: error: ...` and exit code 2 (the same flags and exit codes as `redbot-hil <role>`)."""
    import sys

    from common.config import ConfigError
    from redbot_hil.cli import UsageError

    parser = OneLineParser(prog=f"python -m {role}", description=description, role=role)
    add_args(parser)
    args = parser.parse_args(argv)
    try:
        return handler(args)
    except (UsageError, ConfigError) as e:
        print(f"{role}: error: {e}", file=sys.stderr)
        return 2
