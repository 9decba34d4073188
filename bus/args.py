"""The bus flags of every role and tool on the bus: the config flags plus the transport and its
endpoints, with the transport names from the registry (bus.transports.TRANSPORTS).

    add_bus_args(parser)                     config flags, --transport, --listen/--connect, --zenoh-mode,
                                             --channel, --interface
    add_bus_args(parser, run_file=True)      also --run-dir DIR: a bus tool (set, dump, record, replay,
                                             bridge, health) reads the run file a running `redbot-hil run`
                                             left there, or in the working directory by default
                                             (common.roleargs.run_file_of)
    add_transport_args(group, endpoints)     the transport flags alone (`run` takes them without endpoints)
"""
from __future__ import annotations

import argparse

from bus.transports import TRANSPORTS
from common.roleargs import RUN_FILE, Endpoint, add_config_args, add_run_dir_arg

ZENOH_MODES = ("peer", "client", "router")
CAN_INTERFACES = ("socketcan", "virtual")


def add_transport_args(g, endpoints: bool = True) -> None:
    g.add_argument("--transport", choices=TRANSPORTS.names(), help="bus transport (default zenoh)")
    if endpoints:
        g.add_argument("--listen", metavar="ENDPOINT", action="append", default=None, type=Endpoint(),
                       help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
        g.add_argument("--connect", metavar="ENDPOINT", action="append", default=None, type=Endpoint(),
                       help="Zenoh endpoint to connect to, e.g. tcp/192.0.2.10:7447 (repeatable)")
        g.add_argument("--zenoh-mode", choices=ZENOH_MODES, help="Zenoh session mode (default peer)")
    g.add_argument("--channel", metavar="NAME", help="CAN channel, e.g. vcan0 or can0")
    g.add_argument("--interface", choices=CAN_INTERFACES, help="python-can interface (default socketcan)")


def add_bus_args(parser: argparse.ArgumentParser, run_file: bool = False) -> None:
    add_config_args(parser)
    g = parser.add_argument_group("transport")
    add_transport_args(g)
    if run_file:
        add_run_dir_arg(g, f"read the endpoints from DIR/{RUN_FILE}, which a running `redbot-hil run` leaves "
                           f"there (default: ./{RUN_FILE} when no --config, --connect or --listen is given)")

