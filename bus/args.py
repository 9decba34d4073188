"""The bus flags of every role and tool on the bus: the config flags plus the transport and its
endpoints, with the transport names from the registry (bus.transports.TRANSPORTS)."""
from __future__ import annotations

import argparse

from bus.transports import TRANSPORTS
from common.roleargs import add_config_args


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    g = parser.add_argument_group("transport")
    g.add_argument("--transport", choices=TRANSPORTS.names(), metavar=TRANSPORTS.metavar(),
                   help="bus transport (default zenoh)")
    g.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                   help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--connect", metavar="ENDPOINT", action="append", default=None,
                   help="Zenoh endpoint to connect to (repeatable)")
    g.add_argument("--zenoh-mode", choices=("peer", "client", "router"), metavar="peer|client|router",
                   help="Zenoh session mode (default peer)")
    g.add_argument("--channel", metavar="NAME", help="CAN channel, e.g. vcan0 or can0")
    g.add_argument("--interface", choices=("socketcan", "virtual"), metavar="socketcan|virtual",
                   help="python-can interface")
