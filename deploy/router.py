"""A Zenoh router for multi-host deployments, run from zenoh-python's router mode.

    router_config(cfg) -> zenoh.Config     the project's session settings (bus.transports.zenoh.session_config)
                                           in mode "router"; listens on tcp/127.0.0.1:7447 unless
                                           transport.zenoh.listen says otherwise (nothing on a
                                           non-loopback address unless asked for)
    Router(cfg).open() / .close()          the running router (context manager)
    RouterRole(cfg, seconds=None)          the router as a role: READY once it listens, until stopped
    wait_status(cfg, role, timeout_s)      True once a STATUS frame of `role` arrives (health check)

The router only forwards: roles are its clients (profile deploy/profiles/client.toml) or peers that
connect to it. With a secured profile (deploy/certs.py) the same code reads TLS, password
dictionary and access control from transport.zenoh.zenoh_config. The `eclipse/zenoh` image
(zenohd) is the container alternative; this one keeps the project's QoS, lease and scouting.
"""
from __future__ import annotations

import threading

from bus.transport import TransportError
from common.config import Config
from common.errors import UsageError
from common.lifecycle import Role

DEFAULT_LISTEN = ("tcp/127.0.0.1:7447",)
HEALTH_ROLES = ("controller", "plant", "supervisor", "router")


def router_config(cfg: Config):
    """zenoh.Config of the router: the project's settings, mode router, loopback default listen."""
    from bus.transports.zenoh import session_config

    z = cfg.transport.zenoh
    return session_config("router", connect=z.connect, listen=z.listen or DEFAULT_LISTEN,
                          multicast_scouting=z.multicast_scouting, low_latency=z.low_latency,
                          zenoh_config=z.zenoh_config)


class Router:
    """One Zenoh router session; close() is bounded like the transport's."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.listen = list(cfg.transport.zenoh.listen or DEFAULT_LISTEN)
        self.session = None

    def open(self) -> "Router":
        import zenoh

        from bus.transports.zenoh import _zerr

        conf = router_config(self.cfg)
        try:
            self.session = zenoh.open(conf)
        except zenoh.ZError as e:
            raise TransportError(f"cannot open zenoh router (listen={self.listen}): {_zerr(e)}") from None
        return self

    def zid(self) -> str:
        return str(self.session.zid())

    def clients(self) -> int:
        """Sessions connected to this router now (routers + peers; clients are not listed by Zenoh)."""
        info = self.session.info
        return len(info.peers_zid()) + len(info.routers_zid())

    def close(self) -> None:
        s, self.session = self.session, None
        if s is None:
            return
        closer = threading.Thread(target=s.close, name="zenoh-router-close")
        closer.start()
        closer.join(0.9)

    def __enter__(self) -> "Router":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


class RouterRole(Role):
    """`redbot-hil router` as a role (common.lifecycle.run_role): READY once it listens, until SIGTERM or --seconds."""

    name = "router"

    def __init__(self, cfg: Config, seconds: float | None = None):
        self.router = Router(cfg)
        self.seconds = seconds
        self.zid = None

    def start(self) -> None:
        try:
            self.router.open()
        except TransportError as e:
            raise UsageError(str(e)) from None
        self.zid = self.router.zid()

    def loop(self, stop) -> None:
        stop.wait(self.seconds)

    def close(self) -> None:
        self.router.close()

    def report(self) -> dict:
        return {"zid": self.zid, "listen": self.router.listen}

    def summary(self, report: dict) -> str:
        return f"stopped (listened on {', '.join(report['listen'])})"


def wait_status(cfg: Config, role: str, timeout_s: float) -> bool:
    """Health check: True once a STATUS frame of `role` (robot cfg.robot_id) arrives within
    timeout_s; for role "router": once a session to the configured endpoint is open."""
    from bus.ids import Function, split_id
    from bus.transports import open_transport

    if role not in HEALTH_ROLES:
        raise ValueError(f"role {role!r}: allowed: {', '.join(HEALTH_ROLES)}")
    if role == "router":
        t = open_transport(cfg, "health", subscribe=())
        try:
            return t.peers() > 0
        finally:
            t.close()
    want = {"controller": Function.STATUS_CONTROLLER, "plant": Function.STATUS_PLANT,
            "supervisor": Function.STATUS_SUPERVISOR}[role]
    from common.clock import now_ns

    t = open_transport(cfg, "health", subscribe=("status",))
    try:
        deadline = now_ns() + int(timeout_s * 1e9)
        while (left := deadline - now_ns()) > 0:
            frame = t.recv(left / 1e9)
            if frame is not None and split_id(frame.can_id)[0] == want:
                return True
        return False
    finally:
        t.close()


def profile_path(name: str):
    """Path of a shipped topology profile: "peer", "client" or "router" (deploy/profiles/<name>.toml)."""
    from pathlib import Path

    p = Path(__file__).with_name("profiles") / f"{name}.toml"
    if not p.is_file():
        raise ValueError(f"profile {name!r}: allowed: peer, client, router")
    return p
