"""The hand-off from a transport's receive callback to its reader: a FIFO whose timed get returns in time.

    Inbox()
        .put(item)                 any thread (the Zenoh callback); never blocks
        .get(timeout_s) -> item    the oldest item, or None after timeout_s (None: wait; 0: do not wait)
        len(inbox)                 items waiting

Why not queue.SimpleQueue: on CPython 3.11 its get(True, timeout) blocks until the next put once a
signal handler has run inside it and the deadline passed meanwhile (the remaining time goes negative,
which its lock wait takes for "forever"). A role's receive after SIGTERM, with its peers already gone,
never returned. Inbox waits on a threading.Lock, whose timed acquire stops at the deadline after a
handler. One reader; None cannot be an item.
"""
from __future__ import annotations

import threading
import time
from collections import deque


class Inbox:
    def __init__(self) -> None:
        self._items: deque = deque()
        self._news = threading.Lock()   # held: nothing put since the reader last waited
        self._news.acquire()

    def put(self, item) -> None:
        self._items.append(item)
        if self._news.locked():
            try:
                self._news.release()
            except RuntimeError:        # another put released it in between
                pass

    def get(self, timeout_s: float | None = None):
        items = self._items
        if items:
            return items.popleft()
        if timeout_s is not None and timeout_s <= 0:
            return None
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            if deadline is None:
                self._news.acquire()
            elif not self._news.acquire(True, max(0.0, deadline - time.monotonic())):
                return items.popleft() if items else None
            if items:
                return items.popleft()

    def __len__(self) -> int:
        return len(self._items)
