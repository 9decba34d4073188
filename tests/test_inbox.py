"""bus.inbox.Inbox: FIFO hand-off from a receive callback to the reader, whose timed get returns in time even
when a signal handler runs inside it (queue.SimpleQueue's did not on CPython 3.11: a role's receive after
SIGTERM never came back). The signal case runs in real processes with real signals, for the Inbox and for a
real Zenoh transport's recv."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bus.inbox import Inbox

ROOT = Path(__file__).resolve().parents[1]


def test_items_come_out_in_order_and_an_empty_inbox_times_out():
    box = Inbox()
    for i in range(5):
        box.put(i)
    assert len(box) == 5
    assert [box.get(0) for _ in range(5)] == [0, 1, 2, 3, 4]
    assert box.get(0) is None and len(box) == 0
    t0 = time.monotonic()
    assert box.get(0.05) is None
    assert 0.04 <= time.monotonic() - t0 < 1.0


def test_a_put_from_another_thread_wakes_a_waiting_get():
    box = Inbox()
    got = []
    reader = threading.Thread(target=lambda: got.append(box.get(5.0)))
    reader.start()
    time.sleep(0.05)
    t0 = time.monotonic()
    box.put("frame")
    reader.join(2.0)
    assert got == ["frame"] and time.monotonic() - t0 < 1.0
    box.put("a")
    box.put("b")                   # two puts before the next get: both kept
    assert box.get(None) == "a" and box.get(None) == "b" and box.get(0.01) is None


def test_many_items_across_threads_none_lost_none_twice():
    box, n = Inbox(), 20_000
    def producer(base):
        for i in range(n):
            box.put(base + i)
    threads = [threading.Thread(target=producer, args=(k * n,)) for k in range(2)]
    for t in threads:
        t.start()
    seen = []
    while len(seen) < 2 * n:
        item = box.get(2.0)
        assert item is not None, f"timed out after {len(seen)} items"
        seen.append(item)
    assert sorted(seen) == list(range(2 * n))
    assert box.get(0.01) is None


# The receiver waits in a loop of 50 ms gets; each SIGUSR1 runs a handler that outlasts the get's timeout.
WAITER = """
import signal, sys, time
kind = sys.argv[1]
if kind == "inbox":
    from bus.inbox import Inbox
    box = Inbox()
    get = lambda: box.get(0.05)
elif kind == "zenoh":
    from bus.transports.zenoh import ZenohTransport
    t = ZenohTransport(1, listen=[sys.argv[2]])
    get = lambda: t.recv(0.05)
else:
    import queue
    q = queue.SimpleQueue()
    def get():
        try:
            return q.get(True, 0.05)
        except queue.Empty:
            return None
def slow_handler(signum, frame):
    t = time.monotonic()
    while time.monotonic() - t < 0.06:
        pass
signal.signal(signal.SIGUSR1, slow_handler)
print("READY", flush=True)
while True:
    assert get() is None
    print("timeout", flush=True)
"""


def _timeouts_after_signals(kind: str, *args: str) -> tuple[int, int]:
    """(timeouts printed while signalled, timeouts in the second after): the second is 0 when a get hung."""
    p = subprocess.Popen([sys.executable, "-c", WAITER, kind, *args], cwd=ROOT, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=1)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(p.stdout.readline, "")), daemon=True).start()
    try:
        deadline = time.monotonic() + 30
        while "READY\n" not in lines:
            assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()
            time.sleep(0.02)
        for _ in range(12):
            p.send_signal(signal.SIGUSR1)
            time.sleep(0.11)
        before = len(lines)
        time.sleep(1.0)
        return before, len(lines) - before
    finally:
        p.kill()
        p.wait()


@pytest.mark.parametrize("kind", ["inbox", "zenoh"])
def test_a_signal_handler_inside_a_timed_get_does_not_make_it_wait_forever(kind, free_port):
    args = (f"tcp/127.0.0.1:{free_port}",) if kind == "zenoh" else ()
    before, after = _timeouts_after_signals(kind, *args)
    assert before > 1 and after >= 5, (kind, before, after)


@pytest.mark.skipif(sys.version_info >= (3, 12), reason="the control is for CPython 3.11, where SimpleQueue.get(True, timeout) hangs; not checked on later versions")
def test_the_control_simplequeue_hangs_there():
    """What the Inbox replaces: with the same signals, SimpleQueue.get(True, 0.05) stops returning."""
    _, after = _timeouts_after_signals("simplequeue")
    assert after == 0
