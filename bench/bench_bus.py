"""Bus latency and throughput: the project's Zenoh transport vs raw UDP on 127.0.0.1, same run.

Method (identical for every row): ping-pong between two OS processes started the same way (this
script re-run as the echo process), one frame in flight, the same 10-byte payload (2-byte LE
identifier + 8 data bytes, bus.raw.to_wire; the UDP datagrams carry exactly those bytes), each
receive with a timeout on both sides. The pinger stamps common.clock.now_ns into the data bytes; the
echo process stamps its own now_ns right after its receive call returns and sends that back.
One-way latency = echo stamp - ping stamp (one CLOCK_MONOTONIC for both processes); RTT/2 is
printed beside it. Throughput: the sender pushes a burst as fast as it can, the receiver counts
what arrived and over how long. Floors: zenoh-python alone (plain pub/sub, FIFO channel recv()
in the main thread, no project code) and python-can's `virtual` bus in one process (codec +
send + recv + decode, no socket, no process switch).

Also measures the Zenoh QoS / receive-path variants the transport chose between (see
bus/transports/zenoh.py). Pinning modes: 'free' (left to the scheduler), `0` (both processes of
every row, UDP included, on CPU 0), `0/1` (pinger on 0, echo on 1); `--modes free 0` measures
several in one run, rounds and rows interleaved, because on this 2-core shared host where the
threads run decides more than any Zenoh setting (docs/transports.md). Per mode: every row's
figures, its ratio to raw UDP and to zenoh-python alone (median of the per-round ratios, same round
and mode), and a SUMMARY line: project transport / zenoh-python alone, one-way p50 (target <= 1.2x).
Asserts nothing.

    .venv/bin/python bench/bench_bus.py --n 300 --rounds 15 --modes free 0   # both modes, all variants
    .venv/bin/python bench/bench_bus.py --n 300 --rounds 5 --cpus 0         # one mode: every row on CPU 0
    .venv/bin/python bench/bench_bus.py --n 300 --no-variants --modes free 0 --burst 0   # quicker
"""
from __future__ import annotations

import argparse
import json
import os
import random
import socket
import struct
import subprocess
import sys
import time

import numpy as np

from bus.ids import Function, make_id
from bus.raw import RawFrame
from common.clock import now_ns
from common.ports import free_port
from common.stats import Recorder, summary_us

ROBOT = 1
CMD_ID = make_id(Function.SERVO_CMD_0, ROBOT)
CMD_IDS = [make_id(Function.SERVO_CMD_0 + j, ROBOT) for j in range(3)]  # one command tick = up to 3 frames
END_ID = make_id(Function.ESTOP, ROBOT)  # tells the echo process to stop
FB_ID = make_id(Function.FEEDBACK_0, ROBOT)
STAMP = struct.Struct("<Q")
# UDP datagrams carry exactly the Zenoh payload (bus.raw.to_wire): 2-byte LE identifier + 8 data bytes
CMD_WIRE = [i.to_bytes(2, "little") for i in CMD_IDS]
FB_WIRE = FB_ID.to_bytes(2, "little")
IDLE_END_S = 1.0


# ------------------------------------------------------------------ Zenoh (project transport)
def _zenoh(endpoint: str, listen: bool, subscribe, variant: dict):
    import zenoh

    from bus.transports.zenoh import ZenohTransport

    kw = dict(express=variant["express"], receive_path=variant["path"], low_latency=variant.get("ll", False),
              congestion_control=getattr(zenoh.CongestionControl, variant["cc"]),
              priority=getattr(zenoh.Priority, variant["prio"]) if variant.get("prio") else None)
    ends = dict(listen=[endpoint]) if listen else dict(connect=[endpoint])
    return ZenohTransport(ROBOT, subscribe=subscribe, queue_size=1 << 16, **ends, **kw)


def zenoh_echo(endpoint: str, variant: dict, sink: bool) -> None:
    t = _zenoh(endpoint, listen=False, subscribe=("servo/cmd",), variant=variant)
    if not sink:
        t.wait_matched([FB_ID], 10.0)
    print("ready", flush=True)
    blocking = variant["path"] == "fifo"  # FifoChannel: only its blocking recv is fast
    if sink:
        _sink(lambda timeout: t.recv(timeout))
    else:
        last = CMD_IDS[variant.get("k", 1) - 1]
        while (f := t.recv(None if blocking else IDLE_END_S * 5)) is not None and f.can_id != END_ID:
            t1 = now_ns()
            if f.can_id == last:
                t.send(RawFrame(FB_ID, STAMP.pack(t1)))
    t.close()


def _sink(recv) -> None:
    n, first, last = 0, 0, 0
    while recv(IDLE_END_S if n else 10.0) is not None:
        last = now_ns()
        first = first or last
        n += 1
    print(json.dumps({"n": n, "first_ns": first, "last_ns": last}), flush=True)


ECHO_CPUS = ""  # --cpus after '/': the echo process's CPUs ("" = as this process)


def _cpu_set(text: str) -> set[int]:
    return {int(c) for c in text.split(",")}


def _spawn(args: list[str]) -> subprocess.Popen:
    pin = ["--cpus", ECHO_CPUS] if ECHO_CPUS else []
    p = subprocess.Popen([sys.executable, __file__, *args, *pin], stdout=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    line = p.stdout.readline().strip()
    if line != "ready":
        p.kill()
        raise RuntimeError(f"echo process did not start: {line!r}")
    return p


def _finish(p: subprocess.Popen) -> dict | None:
    try:
        out, _ = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        out, _ = p.communicate()
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    return json.loads(lines[-1]) if lines else None


def zenoh_pingpong(n: int, variant: dict) -> dict:
    ep = f"tcp/127.0.0.1:{free_port()}"
    t = _zenoh(ep, listen=True, subscribe=("servo/state",), variant=variant)
    p = _spawn(["--echo", "zenoh", "--endpoint", ep, "--variant", json.dumps(variant)])
    timeout = None if variant["path"] == "fifo" else 1.0
    try:
        t.wait_matched(CMD_IDS + [END_ID], 10.0)
        one, rtt, lost = _pingpong(lambda j, b: t.send(RawFrame(CMD_IDS[j], b)), lambda: t.recv(timeout), n,
                                   variant.get("k", 1))
        t.send(RawFrame(END_ID, b"end"))
    finally:
        _finish(p)
        t.close()
    return _stats(one, rtt, lost)


def zenoh_throughput(n: int, variant: dict) -> dict:
    ep = f"tcp/127.0.0.1:{free_port()}"
    t = _zenoh(ep, listen=True, subscribe=(), variant=variant)
    p = _spawn(["--echo", "zenoh", "--endpoint", ep, "--variant", json.dumps(variant), "--sink"])
    try:
        t.wait_matched([CMD_ID], 10.0)
        t0 = now_ns()
        for _ in range(n):
            t.send(RawFrame(CMD_ID, STAMP.pack(now_ns())))
        send_s = (now_ns() - t0) / 1e9
        r = _finish(p)
    finally:
        t.close()
    return _tput(n, send_s, r)


# ------------------------------------------------------------------ zenoh-python floor (no project code)
def _raw_session(endpoint: str, listen: bool):
    import zenoh

    from bus.transports.zenoh import session_config

    s = zenoh.open(session_config(listen=[endpoint] if listen else [], connect=[] if listen else [endpoint]))
    return zenoh, s


def raw_echo(endpoint: str, k: int = 1) -> None:
    """Same ping-pong with plain zenoh-python: FIFO channel recv() in the main thread, no Transport."""
    zenoh, s = _raw_session(endpoint, listen=False)
    pub = s.declare_publisher("redbot/1/servo/state", congestion_control=zenoh.CongestionControl.BLOCK)
    sub = s.declare_subscriber("redbot/1/servo/cmd", zenoh.handlers.FifoChannel(1024))
    while not _matching(pub):
        time.sleep(0.005)
    print("ready", flush=True)
    while (b := sub.handler.recv().payload.to_bytes())[:2] != END_ID.to_bytes(2, "little"):
        t1 = now_ns()
        if b[:2] == CMD_WIRE[k - 1]:
            pub.put(FB_WIRE + STAMP.pack(t1))
    s.close()


def stamp_echo(endpoint: str, indirect: bool) -> None:
    """Breakdown echo: the zenoh callback stamps when Python first sees the sample (in Zenoh's
    receive thread, or in zenoh-python's callback thread if `indirect`), the reading thread stamps
    when it gets it from a bus.inbox.Inbox (the project transport's hand-off); both stamps go back."""
    zenoh, s = _raw_session(endpoint, listen=False)
    pub = s.declare_publisher("redbot/1/servo/state", congestion_control=zenoh.CongestionControl.BLOCK)
    from bus.inbox import Inbox

    q = Inbox()
    cb = zenoh.handlers.Callback(lambda smp: q.put((now_ns(), smp.payload.to_bytes())), indirect=indirect)
    sub = s.declare_subscriber("redbot/1/servo/cmd", cb)
    while not _matching(pub):
        time.sleep(0.005)
    print("ready", flush=True)
    end = END_ID.to_bytes(2, "little")
    while (item := q.get(IDLE_END_S * 5)) is not None and item[1][:2] != end:
        t_read = now_ns()
        pub.put(FB_WIRE + STAMP.pack(item[0]) + STAMP.pack(t_read))
    del sub
    s.close()


def breakdown_pingpong(n: int, indirect: bool) -> dict:
    """Where the one-way time goes with zenoh-python: send call, until the receiver's first Python
    instruction, until its reading thread has the sample (medians, microseconds)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    zenoh, s = _raw_session(ep, listen=True)
    pub = s.declare_publisher("redbot/1/servo/cmd", congestion_control=zenoh.CongestionControl.BLOCK)
    sub = s.declare_subscriber("redbot/1/servo/state", zenoh.handlers.FifoChannel(1024))
    p = _spawn(["--echo", "zenoh-stamps-indirect" if indirect else "zenoh-stamps", "--endpoint", ep])
    parts = []
    try:
        while not _matching(pub):
            time.sleep(0.005)
        for k in range(n + n // 10):
            t0 = now_ns()
            pub.put(CMD_WIRE[0] + STAMP.pack(t0))
            ts = now_ns()
            b = sub.handler.recv().payload.to_bytes()
            t_cb, t_read = STAMP.unpack(b[2:10])[0], STAMP.unpack(b[10:18])[0]
            if k >= n // 10:
                parts.append((ts - t0, t_cb - t0, t_read - t_cb, t_read - t0))
        pub.put(END_ID.to_bytes(2, "little"))
    finally:
        _finish(p)
        s.close()
    m = np.median(np.asarray(parts), axis=0) / 1e3
    return {"send": m[0], "to_python": m[1], "to_reader": m[2], "one_way": m[3]}


def breakdown(n: int, rounds: int) -> None:
    rows: dict[str, list[dict]] = {"udp": [], "direct": [], "indirect": []}
    rng = random.Random(1)
    for _ in range(rounds):
        jobs = list(rows)
        rng.shuffle(jobs)
        for j in jobs:
            if j == "udp":
                r = udp_pingpong(n)
                rows[j].append({"send": r["send_p50"], "to_python": r["p50"], "to_reader": 0.0, "one_way": r["p50"]})
            else:
                rows[j].append(breakdown_pingpong(n, indirect=j == "indirect"))
    names = {"udp": "raw UDP (recvfrom returns = first Python)",
             "direct": "zenoh-python, callback in Zenoh's thread -> Inbox",
             "indirect": "zenoh-python, callback thread (indirect) -> Inbox"}
    print(f"\nbreakdown, {rounds} rounds x {n}, medians, microseconds")
    print(f"{'path':58s} {'send call':>9s} {'t0 -> first Python':>19s} {'-> reader thread':>17s} {'one-way':>8s}")
    for j, rs in rows.items():
        med = {k: float(np.median([r[k] for r in rs])) for k in rs[0]}
        print(f"{names[j]:58s} {med['send']:9.1f} {med['to_python']:19.1f} {med['to_reader']:17.1f} {med['one_way']:8.1f}")


def _matching(pub) -> bool:
    status = pub.matching_status
    return bool(getattr(status, "matching", status))


def raw_pingpong(n: int, k: int = 1) -> dict:
    ep = f"tcp/127.0.0.1:{free_port()}"
    zenoh, s = _raw_session(ep, listen=True)
    pub = s.declare_publisher("redbot/1/servo/cmd", congestion_control=zenoh.CongestionControl.BLOCK)
    sub = s.declare_subscriber("redbot/1/servo/state", zenoh.handlers.FifoChannel(1024))
    p = _spawn(["--echo", "zenoh-raw", "--endpoint", ep, "--k", str(k)])
    try:
        while not _matching(pub):
            time.sleep(0.005)
        one, rtt, lost = _pingpong(lambda j, b: pub.put(CMD_WIRE[j] + b),
                                   lambda: RawFrame(FB_ID, sub.handler.recv().payload.to_bytes()[2:]), n, k)
        pub.put(END_ID.to_bytes(2, "little"))
    finally:
        _finish(p)
        s.close()
    return _stats(one, rtt, lost)


# ------------------------------------------------------------------ raw UDP baseline
def udp_echo(port: int, sink: bool, k: int = 1) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.sendto(b"hello", ("127.0.0.1", port))
    print("ready", flush=True)

    def recv(timeout):
        s.settimeout(timeout)
        try:
            return s.recvfrom(64)
        except socket.timeout:
            return None

    if sink:
        _sink(recv)
    else:
        last = CMD_IDS[k - 1].to_bytes(2, "little")
        while (r := recv(IDLE_END_S * 5)) is not None:
            t1 = now_ns()
            if r[0][:2] == last:
                s.sendto(FB_WIRE + STAMP.pack(t1), r[1])
    s.close()


def _udp_server() -> tuple[socket.socket, int]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    return s, s.getsockname()[1]


def udp_pingpong(n: int, k: int = 1) -> dict:
    s, port = _udp_server()
    p = _spawn(["--echo", "udp", "--port", str(port), "--k", str(k)])
    s.settimeout(5.0)
    _, peer = s.recvfrom(64)
    s.settimeout(1.0)

    def recv():
        try:
            data, _ = s.recvfrom(64)
            return RawFrame(FB_ID, data[2:])
        except socket.timeout:
            return None

    try:
        one, rtt, lost = _pingpong(lambda j, b: s.sendto(CMD_WIRE[j] + b, peer), recv, n, k)
    finally:
        s.close()
        _finish(p)
    return _stats(one, rtt, lost)


def udp_throughput(n: int) -> dict:
    s, port = _udp_server()
    p = _spawn(["--echo", "udp", "--port", str(port), "--sink"])
    s.settimeout(5.0)
    _, peer = s.recvfrom(64)
    t0 = now_ns()
    for _ in range(n):
        s.sendto(CMD_WIRE[0] + STAMP.pack(now_ns()), peer)
    send_s = (now_ns() - t0) / 1e9
    r = _finish(p)
    s.close()
    return _tput(n, send_s, r)


# ------------------------------------------------------------------ python-can virtual floor
def virtual_floor(n: int) -> dict:
    from bus import codec
    from bus.transports.can import CanTransport

    a = CanTransport(ROBOT, channel="bench", interface="virtual", subscribe=())
    b = CanTransport(ROBOT, channel="bench", interface="virtual", subscribe=("servo/cmd",))
    one = []
    try:
        for k in range(n):
            t0 = now_ns()
            for raw in codec.encode_command(ROBOT, [1500.0, 1500.0], True, k % 256, stamp_us=0):
                a.send(raw)
                got = b.recv(1.0)
                codec.decode(got)
            one.append(now_ns() - t0)
    finally:
        a.close()
        b.close()
    _SEND_NS[:] = []
    return _stats(one, one, 0)


# ------------------------------------------------------------------ shared
def _pingpong(send, recv, n: int, frames: int = 1):
    """n ping-pongs of `frames` frames each (one command tick); latency to the last frame's arrival."""
    one, rtt, lost, sent = [], [], 0, []
    for k in range(n + n // 10):  # the first 10 % warm up and are not counted
        t0 = now_ns()
        stamp = STAMP.pack(t0)
        for j in range(frames):
            send(j, stamp)
        ts = now_ns()
        f = recv()
        t2 = now_ns()
        if f is None:
            lost += 1
            continue
        t1 = STAMP.unpack(f.data)[0]
        if k >= n // 10:
            one.append(t1 - t0)
            rtt.append(t2 - t0)
            sent.append(ts - t0)
    _SEND_NS[:] = sent
    return one, rtt, lost


_SEND_NS: list[int] = []  # duration of the send calls of the last _pingpong (read by _stats)


def _us(values_ns) -> dict:
    """common.stats.summary_us of durations in ns: the percentile rule every report of the project uses."""
    r = Recorder(len(values_ns) + 1)
    r.record_many_ns(values_ns)
    return summary_us(r)


def _stats(one: list[int], rtt: list[int], lost: int) -> dict:
    o, h = _us(one), _us([x // 2 for x in rtt])
    return {"n": o["count"], "lost": lost, "p50": o["p50"], "p99": o["p99"], "max": o["max"],
            "half_rtt_p50": h["p50"], "send_p50": _us(_SEND_NS or [0])["p50"]}


def _tput(n: int, send_s: float, r: dict | None) -> dict:
    if not r or r["n"] < 2:
        return {"sent": n, "received": 0, "send_fps": n / send_s, "recv_fps": 0.0}
    return {"sent": n, "received": r["n"], "send_fps": n / send_s,
            "recv_fps": (r["n"] - 1) / ((r["last_ns"] - r["first_ns"]) / 1e9)}


CHOSEN = {"express": False, "path": "direct", "cc": "BLOCK", "prio": None, "ll": False}
VARIANTS = {
    "chosen: batched, direct callback -> counted queue, BLOCK": CHOSEN,
    "callback in zenoh-python's thread (indirect, the old default)": {**CHOSEN, "path": "thread"},
    "express=True (no batching)": {**CHOSEN, "express": True},
    "FifoChannel + blocking recv (no timeout)": {**CHOSEN, "path": "fifo"},
    "RingChannel + busy try_recv": {**CHOSEN, "path": "ring"},
    "priority DATA for commands": {**CHOSEN, "prio": "DATA"},
    "congestion DROP": {**CHOSEN, "cc": "DROP"},
    "low-latency transport (no QoS)": {**CHOSEN, "ll": True},
    "low-latency + FifoChannel blocking recv": {**CHOSEN, "ll": True, "path": "fifo"},
}
TARGET_X_ALONE = 1.2  # the project transport's one-way p50 / zenoh-python alone's, same mode and round


def _merge(rounds: list[dict], udp: list[dict], alone: list[dict]) -> dict:
    """Median over rounds of each figure (max: the largest); ratios: medians of the per-round ratios to the
    UDP row and to the zenoh-python-alone row of the same round and mode."""
    def med(k):
        return float(np.median([r[k] for r in rounds]))

    def ratio(base, k="p50"):
        return float(np.median([r[k] / b[k] for r, b in zip(rounds, base)]))

    return {"n": sum(r["n"] for r in rounds), "lost": sum(r["lost"] for r in rounds), "p50": med("p50"),
            "p99": med("p99"), "max": max(r["max"] for r in rounds), "half_rtt_p50": med("half_rtt_p50"),
            "send_p50": med("send_p50"), "x_udp": ratio(udp), "x_alone": ratio(alone), "x_alone_p99": ratio(alone, "p99")}


ALL_CPUS: set[int] = set()  # the CPUs this process may use when started (mode "free")


def _pin(mode: str) -> None:
    """Put every thread of this process (Zenoh's included) on the mode's pinging CPUs; the echo processes
    get the part after '/' (none: they inherit this process's). Mode "free": all CPUs, no pinning."""
    global ECHO_CPUS
    mine, _, ECHO_CPUS = ("", "", "") if mode == "free" else mode.partition("/")
    cpus = _cpu_set(mine) if mine else ALL_CPUS
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except (ProcessLookupError, PermissionError):
            pass  # a thread that ended meanwhile


def _mode_label(mode: str) -> str:
    if mode == "free":
        return "free (unpinned)"
    mine, _, echo = mode.partition("/")
    return f"pinned --cpus {mode} (pinger on {mine}, echo on {echo or mine})"


def _print_mode(mode: str, rows: list[tuple[str, dict]]) -> None:
    print(f"\n== {_mode_label(mode)}")
    print(f"{'path':62s} {'p50':>7s} {'p99':>7s} {'max':>8s} {'RTT/2':>7s} {'send':>5s} {'lost':>4s} "
          f"{'x UDP':>6s} {'x alone':>7s} {'p99 x alone':>11s}")
    for name, r in rows:
        print(f"{name:62s} {r['p50']:7.1f} {r['p99']:7.1f} {r['max']:8.1f} {r['half_rtt_p50']:7.1f} {r['send_p50']:5.1f} "
              f"{r['lost']:4d} {r['x_udp']:6.2f} {r['x_alone']:7.2f} {r['x_alone_p99']:11.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="ping-pongs per row and round")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (the host is shared: medians over rounds)")
    ap.add_argument("--burst", type=int, default=20000, help="frames per throughput burst (0: none)")
    ap.add_argument("--echo", choices=("zenoh", "udp", "zenoh-raw", "zenoh-stamps", "zenoh-stamps-indirect"),
                    help=argparse.SUPPRESS)
    ap.add_argument("--breakdown", action="store_true",
                    help="only print where zenoh-python's one-way time goes (send call, to Python, to the reader)")
    ap.add_argument("--cpus", help="pin every row (UDP too) to CPUs: '0' both processes on CPU 0, '0/1' the pinging "
                    "process on 0 and the echo process on 1")
    ap.add_argument("--modes", nargs="+", metavar="MODE",
                    help="pinning modes measured in the same run, rounds interleaved: 'free' (unpinned) and/or --cpus "
                    "values, e.g. --modes free 0")
    ap.add_argument("--endpoint", help=argparse.SUPPRESS)
    ap.add_argument("--port", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--variant", help=argparse.SUPPRESS)
    ap.add_argument("--sink", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--k", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--frames-per-tick", type=int, default=1, choices=(1, 2, 3),
                    help="frames per ping (a 6-servo command tick is 3); latency is to the last one")
    ap.add_argument("--variants", action=argparse.BooleanOptionalAction, default=True,
                    help="also measure the QoS and receive-path variants (without: the chosen path and the old default)")
    ap.add_argument("--json", metavar="FILE", help="write every round's figures of every mode and row to FILE")
    a = ap.parse_args(argv)
    if a.cpus and not a.echo and not a.breakdown and not a.modes:
        a.modes = [a.cpus]
    if a.cpus and (a.echo or a.breakdown):  # before any Zenoh thread exists; the echo processes get the part after '/'
        global ECHO_CPUS
        mine, _, ECHO_CPUS = a.cpus.partition("/")
        os.sched_setaffinity(0, _cpu_set(mine))
    if a.echo == "zenoh-raw":
        raw_echo(a.endpoint, a.k)
        return 0
    if a.echo in ("zenoh-stamps", "zenoh-stamps-indirect"):
        stamp_echo(a.endpoint, indirect=a.echo.endswith("indirect"))
        return 0
    if a.echo == "zenoh":
        zenoh_echo(a.endpoint, json.loads(a.variant), a.sink)
        return 0
    if a.echo == "udp":
        udp_echo(a.port, a.sink, a.k)
        return 0

    ALL_CPUS.update(os.sched_getaffinity(0))
    modes = a.modes or ["free"]
    print(f"bench_bus: {a.rounds} interleaved rounds x {a.n} ping-pongs per row, {a.frames_per_tick} frame(s) per ping, "
          f"one-way by shared CLOCK_MONOTONIC, microseconds; figures = median over rounds")
    print(f"host: {os.cpu_count()} cpus (this process may use {sorted(ALL_CPUS)}), load {os.getloadavg()[0]:.2f} "
          f"(shared with other work: expect noise); pinning modes, interleaved: {', '.join(_mode_label(m) for m in modes)}")
    if a.breakdown:
        breakdown(a.n, a.rounds)
        return 0
    variants = VARIANTS if a.variants else {k: VARIANTS[k] for k in list(VARIANTS)[:2]}
    res = {m: {"udp": [], "virtual": [], "raw": [], **{k: [] for k in variants}} for m in modes}
    rng = random.Random(0)
    for _ in range(a.rounds):  # rows (and modes) in a new random order each round, so no row always runs first
        jobs = [(m, name) for m in modes for name in res[m]]
        rng.shuffle(jobs)
        for mode, name in jobs:
            _pin(mode)
            if name == "udp":
                r = udp_pingpong(a.n, a.frames_per_tick)
            elif name == "virtual":
                r = virtual_floor(a.n)
            elif name == "raw":
                r = raw_pingpong(a.n, a.frames_per_tick)
            else:
                r = zenoh_pingpong(a.n, {**variants[name], "k": a.frames_per_tick})
            res[mode][name].append(r)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"args": vars(a), "rounds": res}, fh, indent=1)
    summary = []
    for mode in modes:
        rs = res[mode]
        names = [("raw UDP 127.0.0.1 (baseline)", "udp"), *((f"Zenoh {k}", k) for k in variants),
                 ("zenoh-python alone: FIFO recv, no project code (floor)", "raw"),
                 ("python-can virtual + codec, 1 process (floor)", "virtual")]
        rows = [(label, _merge(rs[k], rs["udp"], rs["raw"])) for label, k in names]
        _print_mode(mode, rows)
        summary.append((mode, rows[1][1], rows[-2][1]))
    print("(send: p50 of the time the sending call itself takes; x alone: median over rounds of the row's one-way "
          "p50 / zenoh-python alone's in the same round and mode)")
    print(f"load at the end {os.getloadavg()[0]:.2f}")
    for mode, chosen, alone in summary:
        ok = "met" if chosen["x_alone"] <= TARGET_X_ALONE else "NOT met"
        print(f"SUMMARY {_mode_label(mode)}: project transport {chosen['p50']:.1f} us / zenoh-python alone "
              f"{alone['p50']:.1f} us one-way p50 = {chosen['x_alone']:.2f}x (target <= {TARGET_X_ALONE}x: {ok}); "
              f"p99 {chosen['x_alone_p99']:.2f}x; x raw UDP {chosen['x_udp']:.2f}")

    if a.burst:
        _pin(modes[0])
        print(f"\nthroughput ({_mode_label(modes[0])}): burst of {a.burst} command frames, frames/s")
        tu = udp_throughput(a.burst)
        tz = zenoh_throughput(a.burst, CHOSEN)
        tt = zenoh_throughput(a.burst, VARIANTS["callback in zenoh-python's thread (indirect, the old default)"])
        td = zenoh_throughput(a.burst, VARIANTS["congestion DROP"])
        tb = zenoh_throughput(a.burst, VARIANTS["express=True (no batching)"])
        for name, r in (("raw UDP", tu), ("Zenoh transport", tz), ("Zenoh, old thread", tt), ("Zenoh, DROP", td),
                        ("Zenoh, express", tb)):
            print(f"{name:17s} sent {r['sent']:6d} at {r['send_fps']:9.0f}/s, received {r['received']:6d} at "
                  f"{r['recv_fps']:9.0f}/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
