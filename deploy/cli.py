"""Deployment subcommands: `router`, `certs`, `health` (deploy/router.py, deploy/certs.py).

    redbot-hil router [--config FILE] [-o KEY=VALUE] [--listen EP] [--connect EP] [--seconds S]
        a Zenoh router (mode router; default listen tcp/127.0.0.1:7447); prints `READY router`;
        SIGTERM/SIGINT: close and exit 0; bad input (port in use, bad file): one line, exit 2.
    redbot-hil certs --out DIR [--robot-id N ...] [--router-host H ...] [--port P] [--refer-dir D]
        CA, router and per-role client certificates, passwords, router/role session files.
    redbot-hil health --role ROLE [--config FILE ...] [--timeout S]
        exit 0 once a STATUS frame of ROLE arrives (router: once its endpoint accepts a session),
        1 otherwise: the container HEALTHCHECK (docker/Dockerfile).
"""
from __future__ import annotations

import argparse
import sys

from common.errors import UsageError
from common.roleargs import (
    Endpoint,
    Host,
    Number,
    OutputDir,
    add_command,
    add_config_file_args,
    add_role_args,
    port,
    robot_id,
    seconds,
)


def _session_args(p: argparse.ArgumentParser, listen_help: str, connect_help: str) -> None:
    g = p.add_argument_group("configuration")
    add_config_file_args(g)
    g.add_argument("--listen", metavar="ENDPOINT", action="append", default=None, type=Endpoint(), help=listen_help)
    g.add_argument("--connect", metavar="ENDPOINT", action="append", default=None, type=Endpoint(), help=connect_help)


def run_router(args: argparse.Namespace) -> int:
    from common.lifecycle import run_role
    from common.log import setup
    from common.roleargs import config_from_args
    from deploy.router import RouterRole

    setup("router")
    return run_role(RouterRole(config_from_args(args), seconds=args.seconds), args.report, json_out=args.json)


def run_certs(args: argparse.Namespace) -> int:
    from deploy.certs import write_security_profile

    try:
        prof = write_security_profile(args.out, robot_ids=args.robot_id or [1], router_hosts=args.router_host or ["127.0.0.1"],
                                      port=args.port, days=args.days, refer_dir=args.refer_dir)
    except ValueError as e:
        raise UsageError(str(e)) from None
    except OSError as e:
        raise UsageError(f"--out {args.out!r}: cannot write {e.filename or args.out!r} ({e.strerror or e})") from None
    print(f"wrote CA, router and {len(prof.roles)} role certificates to {prof.out_dir}")
    print(f"router:  redbot-hil router --config {prof.router_toml}")
    for name, path in prof.roles.items():
        role = name.rsplit("-", 1)[0]
        if role in ("controller", "plant", "supervisor"):
            print(f"{name}: redbot-hil {role} --config {path}")
    return 0


def run_health(args: argparse.Namespace) -> int:
    from bus.transport import TransportError
    from common.roleargs import config_from_args
    from deploy.router import wait_status

    cfg = config_from_args(args)
    z = cfg.transport.zenoh
    if z.mode == "client" and not (z.connect or z.peers):
        raise UsageError("--zenoh-mode client: needs --connect ENDPOINT (the router to ask)")
    try:
        ok = wait_status(cfg, args.role, args.timeout)
    except TransportError as e:
        print(f"redbot-hil health: {e}", file=sys.stderr)
        return 1
    print(f"{args.role}: {'healthy' if ok else 'no status within %g s' % args.timeout}")
    return 0 if ok else 1


def register(sub: argparse._SubParsersAction) -> None:
    from common.roleargs import add_run_dir_arg
    from deploy.router import HEALTH_ROLES

    p = add_command(sub, "router", help="run a Zenoh router (multi-host deployments)",
                    description="Zenoh router from zenoh-python with the project's settings; prints READY router. "
                                "Roles reach it as Zenoh clients (deploy/profiles/client.toml).",
                    examples=["redbot-hil router --listen tcp/192.0.2.10:7447",
                              "redbot-hil router --config deploy/profiles/router.toml --seconds 5"], func=run_router)
    _session_args(p, "endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)",
                  "another router to connect to (repeatable)")
    add_role_args(p)

    p = add_command(sub, "certs", help="generate TLS certificates, passwords and the secured router/role profiles",
                    description="Private CA, router and per-role certificates, user/password dictionary, "
                                "router access control (deploy/certs.py).",
                    examples=["redbot-hil certs --out certs --robot-id 1 --router-host 192.0.2.10",
                              "redbot-hil certs --out docker/certs --router-host router --refer-dir /certs"],
                    func=run_certs)
    p.add_argument("--out", required=True, metavar="DIR", type=OutputDir(),
                   help="directory to write (created, mode 0700)")
    p.add_argument("--robot-id", type=robot_id, action="append", metavar="N",
                   help="robot id 1..15 (repeatable; default 1)")
    p.add_argument("--router-host", action="append", metavar="HOST", type=Host(),
                   help="address or name clients reach the router by (repeatable; first = listen; default 127.0.0.1)")
    p.add_argument("--port", type=port, default=7447, metavar="PORT", help="router TLS port 1..65535 (default 7447)")
    p.add_argument("--days", type=Number(1, 36500, integer=True), default=365, metavar="N",
                   help="certificate validity in days, 1..36500 (default 365)")
    p.add_argument("--refer-dir", metavar="DIR", help="directory the session files name (e.g. /certs in a container)")

    p = add_command(sub, "health", help="exit 0 once a role's status frame arrives (container health check)",
                    description="Health check by the status key redbot/<id>/status: exit 0 once a STATUS frame of "
                                "--role arrives (router: once a session to it opens), 1 after --timeout. Next to "
                                "a running `redbot-hil run` it finds the run's endpoints by itself (the run file).",
                    examples=["redbot-hil health --role plant --connect tcp/127.0.0.1:7447",
                              "redbot-hil health --role router --connect tcp/127.0.0.1:7447 --timeout 2"],
                    func=run_health)
    _session_args(p, "endpoint to listen on while waiting (repeatable)",
                  "where the role or router is reached, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--role", required=True, choices=HEALTH_ROLES, help="whose status to wait for")
    p.add_argument("--robot-id", type=robot_id, metavar="N", help="robot id 1..15")
    p.add_argument("--zenoh-mode", choices=("peer", "client"), help="Zenoh session mode (default: the config's)")
    p.add_argument("--timeout", type=seconds, default=5.0, metavar="S", help="wait at most S s (default 5)")
    add_run_dir_arg(p, "read the endpoints from the run file a running `redbot-hil run` left in DIR")
