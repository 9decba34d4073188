"""Zenoh implementation of bus.transport.Transport.

Session: peer mode by default, multicast scouting OFF, explicit endpoints (`listen` and/or
`connect`, e.g. tcp/127.0.0.1:PORT; `peers` of a run, see `endpoints`); client mode to a router.
Key expression of a frame: `redbot/<robot id of its identifier>/<topic of its function>` (bus.ids,
bus.transport.topic_of); payload: bus.raw.to_wire (2-byte LE identifier + the CAN data bytes), so a
bridge is a copy.

The publisher QoS and the receive path were chosen by measurement (bench/bench_bus.py; the tables
and the variants tried are in docs/transports.md):
- Zenoh's batching stays on (express=False): express was no faster and halves burst throughput;
- congestion control BLOCK, reliability RELIABLE: DROP was no faster and lost frames of large bursts
  on a loaded host; a link blocked for WAIT_BEFORE_CLOSE_US is closed, so a send never blocks longer;
  lease LEASE_MS, so a vanished peer is noticed quickly;
- priority REAL_TIME for servo/cmd (ESTOP included), INTERACTIVE_HIGH for servo/state, DATA for the
  rest, so commands overtake status frames on a congested link;
- receive path: a callback in Zenoh's own receive thread (indirect=False) stamps the arrival, decodes
  and appends to a bounded bus.inbox.Inbox read with get(timeout): a receive with a timeout and counted drops
  with one thread wake-up per frame, as a FIFO channel has (a FIFO channel blocks Zenoh's receive
  thread when full and has no timeout; a ring channel drops silently and needs polling; zenoh-python's
  own callback thread costs one more wake-up). That thread keeps its Python thread state after its
  first callback (_keep_thread_state), else each frame would create and destroy one;
- send: after an identifier's first frame, its publisher and wire prefix are cached and a send with
  no fault injector and no recorder skips the general path (same checks, counters and errors);
- low_latency (config transport.zenoh.low_latency, off): Zenoh's low-latency transport has no
  priority lanes, must be set on every peer and router, and can block a sender on a stuck receiver.

A process never receives its own puts (publisher allowed_destination and subscriber allowed_origin
are REMOTE), as a CAN socket does not, so a bridge cannot loop. A peer that disappears leaves a
session that keeps running (recv times out, puts go nowhere). close() returns within CLOSE_WAIT_S:
Zenoh's own close can wait for a stuck peer's lease, so it runs in a thread the process exit waits
for at most common.lifecycle.EXIT_WAIT_S.
"""
from __future__ import annotations

import ctypes
import json
import re
import threading
import time
from typing import Iterable, NoReturn

import zenoh

from bus.ids import Function, key_expr, split_id, topic_of
from bus.inbox import Inbox
from bus.raw import MAX_DLC, MAX_STD_ID, RawFrame, from_wire, to_wire
from bus.transport import ALL_TOPICS, FrameSink, Transport, TransportError, check_robot_id, check_topics
from common import lifecycle
from common.clock import now_ns

KEY_PREFIX = "redbot"

_PRIORITY_BY_TOPIC = {
    "servo/cmd": zenoh.Priority.REAL_TIME,
    "servo/state": zenoh.Priority.INTERACTIVE_HIGH,
    "status": zenoh.Priority.DATA,
}

TX_QUEUE_BATCHES = 16        # per priority lane (default 2: with express, 2 frames)
WAIT_BEFORE_DROP_US = 20_000  # DROP publishers (benchmark variant): wait this long for space (default 1 ms)
WAIT_BEFORE_CLOSE_US = 1_000_000  # BLOCK: a link blocked this long is closed, so a sender never blocks longer
LEASE_MS = 2_000  # a silent peer is declared gone after this (default 10 s)
# Reconnection to a lost router/peer endpoint: first retry after 100 ms, at most every 1 s
# (Zenoh's default 1 s doubling to 4 s); a restarted router is rejoined within about 1 s.
CONNECT_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}
CLOSE_WAIT_S = 0.5  # close() waits this long for the session to finish closing, then lets it finish alone
RECEIVE_PATHS = ("direct", "thread", "fifo", "ring")  # first: the default (see module docstring)
_STOP = object()  # queued by close() to wake a blocked recv


def _zerr(e: Exception) -> str:
    """A ZError's text without the Rust source locations."""
    return re.sub(r"\s*at \S+\.rs:\d+\.?", "", str(e)).strip()


def _frame_maker():
    """RawFrame(can_id, data, timestamp_ns) without the frozen dataclass's __init__ (three
    object.__setattr__ calls): the slots are filled through their descriptors. Falls back to the
    constructor if RawFrame is not (or no longer) a slots class."""
    try:
        set_id, set_data, set_ts = (RawFrame.__dict__[k].__set__ for k in ("can_id", "data", "timestamp_ns"))
    except (KeyError, AttributeError):
        return RawFrame
    new = object.__new__

    def make(can_id: int, data: bytes, timestamp_ns: int) -> RawFrame:
        f = new(RawFrame)
        set_id(f, can_id)
        set_data(f, data)
        set_ts(f, timestamp_ns)
        return f

    probe = (0x123, b"\x01\x02", 7)
    return make if make(*probe) == RawFrame(*probe) else RawFrame


_make_frame = _frame_maker()


_thread_kept = threading.local()  # empty in a Python thread state made for one callback only


def _keep_thread_state() -> None:
    """Called by a direct callback in a Zenoh thread whose Python thread state is new: one
    PyGILState_Ensure without its Release keeps that thread state for good. Without it every callback
    creates and destroys a thread state and maps a new frame stack (an mmap/munmap pair per frame)."""
    try:
        ctypes.pythonapi.PyGILState_Ensure()
    except AttributeError:  # not CPython: callbacks still work, only slower
        pass
    _thread_kept.yes = True


def frame_key(can_id: int) -> str:
    """Key expression a frame is published on, e.g. redbot/1/servo/cmd."""
    _, robot_id = split_id(can_id)
    return key_expr(robot_id, topic_of(can_id))


def subscription_keys(robot_id: int, topics: Iterable[str] | None, any_robot: bool = False) -> list[str]:
    """Key expressions a receiver of `topics` (None: all) declares subscribers on."""
    who = "*" if any_robot else str(robot_id)
    if topics is None:
        return [f"{KEY_PREFIX}/{who}/**"]
    return [f"{KEY_PREFIX}/{who}/{t}" for t in dict.fromkeys(topics)]


def session_config(mode: str = "peer", connect: Iterable[str] = (), listen: Iterable[str] = (),
                   multicast_scouting: bool = False, low_latency: bool = False,
                   zenoh_config: str | None = None) -> zenoh.Config:
    """Zenoh config with explicit endpoints only (no multicast scouting unless asked for).

    `low_latency` selects Zenoh's low-latency unicast transport (no QoS lanes, so no
    priorities); every peer and router it talks to must use it too. `zenoh_config`: a native
    Zenoh JSON5 file (TLS, authentication, access control; deploy/certs.py) read first, the
    settings here applied on top of it."""
    if mode not in ("peer", "client", "router"):
        raise TransportError(f"zenoh mode {mode!r}: allowed: peer, client, router")
    connect, listen = list(connect), list(listen)
    if mode == "client" and not connect:
        raise TransportError("zenoh client mode needs a router endpoint: --connect tcp/127.0.0.1:7447")
    if zenoh_config is None:
        cfg = zenoh.Config()
    else:
        try:
            cfg = zenoh.Config.from_file(str(zenoh_config))
        except (zenoh.ZError, OSError, ValueError) as e:
            raise TransportError(f"transport.zenoh.zenoh_config {str(zenoh_config)!r}: {_zerr(e)}") from None
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    for lane in ("real_time", "interactive_high", "data"):
        cfg.insert_json5(f"transport/link/tx/queue/size/{lane}", str(TX_QUEUE_BATCHES))
    cfg.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop", str(WAIT_BEFORE_DROP_US))
    cfg.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close", str(WAIT_BEFORE_CLOSE_US))
    cfg.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    if low_latency:
        cfg.insert_json5("transport/unicast/lowlatency", "true")
        cfg.insert_json5("transport/unicast/qos/enabled", "false")
    return cfg


def _matching(pub: zenoh.Publisher) -> bool:
    """Whether a remote subscriber matches (the property is a MatchingStatus object, not a bool)."""
    status = pub.matching_status
    return bool(getattr(status, "matching", status))


class ZenohTransport(Transport):
    """RawFrames over a Zenoh session; see the module docstring for QoS and receive path."""

    kind = "zenoh"

    def __init__(
        self,
        robot_id: int,
        *,
        mode: str = "peer",
        connect: Iterable[str] = (),
        listen: Iterable[str] = (),
        multicast_scouting: bool = False,
        subscribe: Iterable[str] | None = None,
        any_robot: bool = False,
        queue_size: int = 4096,
        record_to: FrameSink | None = None,
        express: bool = False,
        congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.BLOCK,
        priority: zenoh.Priority | None = None,
        receive_path: str = "direct",
        low_latency: bool = False,
        zenoh_config: str | None = None,
    ):
        super().__init__(record_to)
        self.robot_id = check_robot_id(robot_id)
        self.topics = check_topics(subscribe)
        if queue_size < 1:
            raise ValueError(f"queue_size {queue_size} must be >= 1")
        if receive_path not in RECEIVE_PATHS:
            raise ValueError(f"receive_path {receive_path!r}: allowed: {', '.join(RECEIVE_PATHS)}")
        self.queue_size = queue_size
        self.receive_path = receive_path
        self._express = express
        self._congestion = congestion_control
        self._priority = priority
        self.config = session_config(mode, connect, listen, multicast_scouting, low_latency, zenoh_config)
        self.endpoints = {"mode": mode, "connect": list(connect), "listen": list(listen)}
        try:
            self.session = zenoh.open(self.config)
        except zenoh.ZError as e:
            raise TransportError(f"cannot open zenoh {mode} session (connect={list(connect)}, listen={list(listen)}): {_zerr(e)}") from None
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._wire_by_id: dict[int, tuple[zenoh.Publisher, bytes]] = {}  # publisher and wire prefix per identifier
        self._pub_lock = threading.Lock()
        self._queue = Inbox()
        self._handlers: list = []  # fifo/ring handlers, polled by _recv
        self._subscribers = []
        keys = [] if self.topics == () else subscription_keys(self.robot_id, self.topics, any_robot)
        try:
            for key in keys:
                if receive_path in ("direct", "thread"):
                    cb = zenoh.handlers.Callback(self._sample_callback(receive_path == "direct"),
                                                 indirect=receive_path == "thread")
                    sub = self.session.declare_subscriber(key, cb, allowed_origin=zenoh.Locality.REMOTE)
                else:
                    channel = zenoh.handlers.FifoChannel(queue_size) if receive_path == "fifo" else zenoh.handlers.RingChannel(queue_size)
                    sub = self.session.declare_subscriber(key, channel, allowed_origin=zenoh.Locality.REMOTE)
                    self._handlers.append(sub)
                self._subscribers.append(sub)
        except zenoh.ZError as e:
            self.session.close()
            raise TransportError(f"cannot subscribe to {keys}: {_zerr(e)}") from None

    # -- receive ---------------------------------------------------------------------------
    def _sample_callback(self, direct: bool):
        """The Zenoh callback: stamp, decode and queue the frame, or count why not.

        direct: it runs in Zenoh's own receive thread (one wake-up per frame, as a FIFO channel's
        recv has), which keeps its Python thread state after the first frame (_keep_thread_state).
        Everything it needs is bound here, so a frame costs no attribute lookups."""
        counters, put, qsize, limit = self.counters, self._queue.put, self._queue.__len__, self.queue_size
        stamp, make, max_len, max_id = time.monotonic_ns, _make_frame, 2 + MAX_DLC, MAX_STD_ID
        kept = _thread_kept

        def on_sample(sample: zenoh.Sample) -> None:
            t = stamp()  # common.clock.now_ns's clock, without its Python call
            if direct and not getattr(kept, "yes", False):
                _keep_thread_state()
            p = sample.payload.to_bytes()
            if 2 <= len(p) <= max_len and (can_id := p[0] | p[1] << 8) <= max_id:
                if qsize() < limit:
                    put(make(can_id, p[2:], t))
                else:
                    counters.dropped += 1
            else:
                counters.wire_errors += 1

        return on_sample

    def _recv(self, timeout_s: float | None) -> RawFrame | None:
        if self._handlers:
            return self._recv_polled(timeout_s)
        item = self._queue.get(timeout_s)
        return None if item is _STOP else item

    def _recv_polled(self, timeout_s: float | None) -> RawFrame | None:
        """FIFO/ring channel path (kept for the benchmark): single subscriber blocking recv, else poll."""
        deadline = None if timeout_s is None else now_ns() + int(timeout_s * 1e9)
        while not self._closed:
            if len(self._handlers) == 1 and self.receive_path == "fifo" and timeout_s is None:
                try:
                    sample = self._handlers[0].recv()
                except zenoh.ZError:
                    return None
            else:
                sample = None
                for h in self._handlers:
                    sample = h.try_recv()
                    if sample is not None:
                        break
            if sample is not None:
                try:
                    return from_wire(sample.payload.to_bytes(), now_ns())
                except ValueError:
                    self.counters.wire_errors += 1
                    continue
            if deadline is not None and now_ns() >= deadline:
                return None
        return None

    # -- send ------------------------------------------------------------------------------
    def _publisher(self, key: str) -> zenoh.Publisher:
        pub = self._publishers.get(key)
        if pub is None:
            with self._pub_lock:
                pub = self._publishers.get(key)
                if pub is None:
                    topic = key.split("/", 2)[2]
                    prio = self._priority or _PRIORITY_BY_TOPIC.get(topic, zenoh.Priority.DATA)
                    pub = self.session.declare_publisher(
                        key, express=self._express, priority=prio, congestion_control=self._congestion,
                        reliability=zenoh.Reliability.RELIABLE, allowed_destination=zenoh.Locality.REMOTE,
                    )
                    self._publishers[key] = pub
        return pub

    def send(self, frame: RawFrame) -> None:
        """Transport.send; a frame of an identifier sent before, with no fault injector and no recorder,
        goes straight to its cached publisher (the same checks, counters and errors)."""
        entry = self._wire_by_id.get(frame.can_id)
        if entry is None or self._faults or self.recorder is not None or self._closed or len(frame.data) > MAX_DLC:
            return super().send(frame)
        try:
            wire = entry[1] + frame.data
        except TypeError:  # data that is not bytes-like: the general path says what is wrong
            return super().send(frame)
        try:
            entry[0].put(wire)
        except zenoh.ZError as e:
            self._put_failed(frame.can_id, e)
        self.counters.sent += 1

    def _send(self, frame: RawFrame) -> None:
        entry = self._wire_by_id.get(frame.can_id)
        if entry is None:  # the key lookup once per identifier; the cache also serves send()'s fast path
            try:
                pub = self._publisher(frame_key(frame.can_id))
            except zenoh.ZError as e:
                self.counters.send_errors += 1
                raise TransportError(f"zenoh publisher for frame 0x{frame.can_id:03X}: {_zerr(e)}") from None
            entry = self._wire_by_id.setdefault(frame.can_id, (pub, frame.can_id.to_bytes(2, "little")))
        try:
            entry[0].put(to_wire(frame))
        except zenoh.ZError as e:
            self._put_failed(frame.can_id, e)

    def _put_failed(self, can_id: int, e: zenoh.ZError) -> NoReturn:
        self.counters.send_errors += 1
        raise TransportError(f"zenoh put of frame 0x{can_id:03X} failed: {_zerr(e)}") from None

    def wait_matched(self, can_ids: Iterable[int], timeout_s: float) -> bool:
        """True once every key the identifiers publish on has a matching remote subscriber."""
        pubs = [self._publisher(k) for k in dict.fromkeys(frame_key(i) for i in can_ids)]
        deadline = now_ns() + int(timeout_s * 1e9)
        stop = threading.Event()
        while not self._closed:
            if all(_matching(p) for p in pubs):
                return True
            if now_ns() >= deadline:
                return False
            stop.wait(0.005)
        return False

    def peers(self) -> int:
        """How many peers and routers this session is connected to now."""
        info = self.session.info
        return len(info.peers_zid()) + len(info.routers_zid())

    @classmethod
    def from_config(cls, cfg, role, topics, *, any_robot=False, queue_size=4096, record_to=None) -> "ZenohTransport":
        """transport.zenoh of the config; a role named in `peers` listens on its own endpoint there and
        connects to the others (one config file for all roles of a run)."""
        z = cfg.transport.zenoh
        listen, connect = endpoints(z, role)
        return cls(robot_id=cfg.robot_id, mode=z.mode, connect=connect, listen=listen,
                   multicast_scouting=z.multicast_scouting, low_latency=z.low_latency, zenoh_config=z.zenoh_config,
                   subscribe=topics, any_robot=any_robot, queue_size=queue_size, record_to=record_to,
                   receive_path=RECEIVE_PATHS[0])

    def announce_clock(self, role: str):
        from bus import hosts

        return hosts.announce(self.session, self.robot_id, role)

    def watch_clocks(self):
        from bus import hosts

        return hosts.ClockWatcher(self.session, self.robot_id)

    # -- close -----------------------------------------------------------------------------
    def _close(self) -> None:
        self._queue.put(_STOP)
        closer = threading.Thread(target=self._close_session, name="zenoh-close")  # not daemon: exit waits for it
        _closing.add(closer)
        closer.start()
        closer.join(CLOSE_WAIT_S)  # a stuck peer can hold session.close() until its lease ends

    def _close_session(self) -> None:
        try:
            self.session.close()
        except zenoh.ZError:
            pass
        finally:
            _closing.discard(threading.current_thread())


_closing: set[threading.Thread] = set()  # sessions still closing after close() returned


def wait_all_closed(timeout_s: float) -> bool:
    """Wait until every session given to close() has finished closing; False on timeout
    (a role then exits anyway: common.lifecycle.leave)."""
    deadline = now_ns() + int(timeout_s * 1e9)
    for t in list(_closing):
        t.join(max(0.0, (deadline - now_ns()) / 1e9))
    return not any(t.is_alive() for t in list(_closing))


lifecycle.on_exit(wait_all_closed)


def endpoints(z, role: str) -> tuple[list[str], list[str]]:
    """(listen, connect) of `role` from a ZenohConfig: its own endpoints plus, where `peers` names the
    roles of a run, its own peer endpoint to listen on and every other one to connect to."""
    listen, connect = list(z.listen), list(z.connect)
    for r, ep in z.peers.items():
        (listen if r == role else connect).append(ep)
    return list(dict.fromkeys(listen)), list(dict.fromkeys(connect))


def preflight(cfg) -> None:
    """Zenoh needs nothing of the host beyond what the config model checks (endpoint syntax)."""


def multicast_scouting_enabled(transport: ZenohTransport) -> bool:
    """What the session config says about multicast scouting (tests check it is off)."""
    return bool(json.loads(transport.config.get_json("scouting/multicast/enabled")))


__all__ = ["ZenohTransport", "frame_key", "subscription_keys", "session_config", "multicast_scouting_enabled",
           "KEY_PREFIX", "ALL_TOPICS", "Function"]
