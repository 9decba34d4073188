"""The transports by name, and the one way to open one (python-can's interface table).

    TRANSPORTS                         name -> implementation, its config section and its preflight;
                                       `--transport` lists these names
    open_transport(cfg, role, ...)     the transport cfg.transport.kind names, opened for `role`

Adding a transport is one module with a `Transport` subclass (bus/transport.py) whose
`from_config` reads its own section of the config, plus one `TRANSPORTS.register` line here.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

from bus.transport import ROLE_TOPICS, FrameSink, Transport, check_topics
from common.config import CanConfig, ZenohConfig
from common.registry import Registry

if TYPE_CHECKING:
    from common.config import Config

TRANSPORTS = Registry("transport", "transport.kind")
TRANSPORTS.register("zenoh", "bus.transports.zenoh:ZenohTransport", schema=ZenohConfig,
                    preflight="bus.transports.zenoh:preflight", help="Eclipse Zenoh (peer, client or router mode)")
TRANSPORTS.register("can", "bus.transports.can:CanTransport", schema=CanConfig,
                    preflight="bus.transports.can:preflight", help="SocketCAN through python-can (vcan0, can0)")

_DEFAULT = object()


def open_transport(
    cfg: "Config",
    role: str,
    *,
    kind: str | None = None,
    subscribe: Iterable[str] | None | object = _DEFAULT,
    any_robot: bool = False,
    queue_size: int = 4096,
    record_to: FrameSink | None = None,
) -> Transport:
    """Open the transport `kind` (default cfg.transport.kind) for `role` (a label: it sets the default
    subscription, ROLE_TOPICS, and a role's own endpoint). `subscribe`: topics to receive (None = all of
    this robot, () = send only). `any_robot`: every robot's frames (dump, record of a shared bus).
    An unknown kind is a ConfigError naming the key and the allowed names."""
    topics = check_topics(ROLE_TOPICS.get(role) if subscribe is _DEFAULT else subscribe)  # type: ignore[arg-type]
    cls = TRANSPORTS.load(kind or cfg.transport.kind)
    return cls.from_config(cfg, role, topics, any_robot=any_robot, queue_size=queue_size, record_to=record_to)
