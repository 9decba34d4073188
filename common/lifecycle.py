"""How every long-running role lives and ends: one lifecycle for controller, plant, supervisor, router,
bridge and recorder.

    run_role(role, report_path)   start -> `READY <name>` on stdout -> loop until stopped -> close ->
                                  the report (one JSON object, written to report_path) -> a summary line
                                  on stderr -> the role's exit code; the report says when READY was
                                  printed (ready_ns, common.clock), the instant a reader of stdout sees late
    Role                          what a role implements: start, loop, close, report, summary
    Stop                          set by SIGTERM or SIGINT; a stop that has not finished STUCK_DUMP_S
                                  later prints every thread's stack, so a hang says where it is
    a role still in its loop or close STOP_REPORT_S after the stop (or after its loop ended) is not
    waited for: its report is written then, with `stuck_at_stop` (the phase, the main thread's stack),
    and the process leaves; a hang in a library's teardown loses no report
    on_exit(waiter)               background work the exit waits for, bounded (Zenoh sessions closing)
    leave(rc)                     flush, wait for the waiters at most EXIT_WAIT_S, then os._exit(rc):
                                  interpreter finalization never holds a role that has said its last word
    write_report(path, report)    one JSON object, NaN and inf written as null

A role's start() raises common.errors.UsageError for input it cannot use (the CLI prints one line
and exits 2); nothing has been announced as READY then.
"""
from __future__ import annotations

import faulthandler
import json
import logging
import math
import os
import signal
import sys
import threading
import traceback
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, Callable

from common.clock import now_ns
from common.errors import UsageError

STUCK_DUMP_S = 5.0   # still running this long after SIGTERM: print every thread's stack
STOP_REPORT_S = 4.0  # still in loop or close this long after the stop: write the report without waiting
EXIT_WAIT_S = 3.0    # at exit: wait this long for background work (Zenoh sessions closing), then leave anyway

log = logging.getLogger(__name__)
_waiters: list[Callable[[float], bool]] = []


class Stop:
    """Set by SIGTERM or SIGINT (install()) or by set(); loops poll it or wait on it with short timeouts.

    The signal handler takes no lock: it runs in the main thread between two bytecodes, possibly while that
    thread holds the lock of this very Event (inside stop.wait()), and Event.set() there never returns. It
    marks the stop and writes to a pipe; a relay thread sets the Event and runs the hooks."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal: int | None = None
        self.hooks: list[Callable[[], None]] = []   # called once the stop is set (run_role's end watch)
        self._wake_fd: int | None = None

    def install(self) -> "Stop":
        r, w = os.pipe()
        os.set_blocking(w, False)
        self._wake_fd = w
        threading.Thread(target=self._relay, args=(r,), name="stop-relay", daemon=True).start()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        if self.signal is None and not self.event.is_set():
            faulthandler.dump_traceback_later(STUCK_DUMP_S, exit=False)
        self.signal = signum
        try:
            os.write(self._wake_fd, b"\0")
        except OSError:   # the pipe is full: the relay has a stop to pass on already
            pass

    def _relay(self, fd: int) -> None:
        while os.read(fd, 64):
            self.set()

    def set(self) -> None:
        self.event.set()
        for hook in self.hooks:
            hook()

    def is_set(self) -> bool:
        return self.signal is not None or self.event.is_set()

    def wait(self, timeout_s: float | None = None) -> bool:
        return self.event.wait(timeout_s)

    def __bool__(self) -> bool:
        return self.is_set()


def on_exit(waiter: Callable[[float], bool]) -> None:
    """Register `waiter(timeout_s) -> done`: leave() gives it at most EXIT_WAIT_S in all."""
    if waiter not in _waiters:
        _waiters.append(waiter)


def leave(rc: int) -> None:
    """The role is done and has said so: wait (bounded) for background work, then exit now with rc."""
    for waiter in list(_waiters):
        if not waiter(EXIT_WAIT_S):
            log.warning("background work did not finish in %g s; exiting anyway", EXIT_WAIT_S)
            break
    faulthandler.cancel_dump_traceback_later()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def json_safe(v: Any) -> Any:
    """JSON-ready: NaN and inf -> None, numpy scalars -> Python numbers, tuples -> lists."""
    if isinstance(v, dict):
        return {k: json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if hasattr(v, "item") and callable(v.item) and getattr(v, "ndim", None) == 0:   # numpy scalar
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_report(path: str | Path, report: dict) -> None:
    """Write one role report as a JSON object (NaN and inf as null)."""
    Path(path).write_text(json.dumps(json_safe(report), allow_nan=False) + "\n")


def check_report_path(path: str | None, flag: str = "--report") -> None:
    """A report path whose folder does not exist is refused before the role starts."""
    if path is not None and not Path(path).resolve().parent.is_dir():
        raise UsageError(f"{flag} {path!r}: directory {str(Path(path).resolve().parent)!r} does not exist")


class Role(ABC):
    """One long-running role; run_role() drives it through the lifecycle."""

    name: str = "role"
    exit_code: int = 0
    stop: Stop | None = None    # set by run_role before start(), so a long start-up can be cancelled

    def start(self) -> None:
        """Open what the role needs (transport, model, files); after it the role is READY."""

    @abstractmethod
    def loop(self, stop: Stop) -> None:
        """Run until `stop` is set or the role's own end (e.g. --seconds) comes."""

    def close(self) -> None:
        """Release everything start() opened; called once, also after a failed start."""

    @abstractmethod
    def report(self) -> dict:
        """What the role did, as a JSON-able dict."""

    def summary(self, report: dict) -> str:
        """One line for stderr at exit."""
        return "stopped"


class _End:
    """Watches the end of one run_role: the first of the main thread and this watch to reach the report
    writes it. The watch starts at the stop or when loop() returns; after STOP_REPORT_S still in loop
    or close, it writes the report (marked stuck_at_stop) and leaves the process."""

    def __init__(self, role: Role, emit: Callable[[dict], int], deadline_s: float = STOP_REPORT_S):
        self.role, self.emit, self.deadline_s = role, emit, deadline_s
        self.phase = "loop"
        self.lock = threading.Lock()
        self.taken = False          # the report is being written (by whichever side came first)
        self.reporting = threading.Event()
        self._begun = threading.Event()
        self._main = threading.get_ident()
        threading.Thread(target=self._watch, name="role-end-watch", daemon=True).start()

    def begin(self) -> None:
        self._begun.set()

    def take(self, phase: str = "report") -> bool:
        """The main thread's turn to write the report (or, phase "error", to let an exception end the role);
        False: the watch has written it."""
        with self.lock:
            if self.taken:
                return False
            self.taken = True
            self.phase = phase
        self.reporting.set()
        return True

    def _watch(self) -> None:
        self._begun.wait()
        if self.reporting.wait(self.deadline_s):
            return
        with self.lock:
            if self.taken:
                return
            self.taken = True
        frame = sys._current_frames().get(self._main)
        stack = [ln.strip() for ln in traceback.format_stack(frame)[-8:]] if frame is not None else []
        log.error("%s still in %s %g s after the stop; writing its report without waiting (stack of every "
                  "thread follows)", self.role.name, self.phase, self.deadline_s)
        faulthandler.dump_traceback(all_threads=True)
        try:
            report = self.role.report()
        except Exception as e:  # noqa: BLE001 - the report of a role stuck in teardown: what it can give
            report = {"report_error": f"{type(e).__name__}: {e}"}
        report["stuck_at_stop"] = {"phase": self.phase, "after_s": self.deadline_s, "stack": stack}
        leave(self.emit(report) or 1)


def run_role(role: Role, report_path: str | None = None, *, json_out: bool = False, out=None,
             stop: Stop | None = None, exit_now: bool = True) -> int:
    """The lifecycle of `role` (see the module docstring); returns its exit code, or with exit_now leaves
    the process with it (leave()) once the report is out. json_out: the report also as one JSON line on
    stdout, after everything else the role printed."""
    out = out or sys.stdout
    stop = stop or Stop().install()
    check_report_path(report_path)
    role.stop = stop
    try:
        role.start()
    except BaseException:
        role.close()
        raise
    ready_ns = now_ns()
    print(f"READY {role.name}", file=out, flush=True)

    def emit(body: dict) -> int:
        report = {"role": role.name, "ready_ns": ready_ns, **body}
        rc = role.exit_code
        if report_path is not None:
            try:
                write_report(report_path, report)
            except OSError as e:
                log.error("--report %s: %s", report_path, e.strerror or e)
                rc = rc or 2
        log.info("%s", role.summary(report))
        if json_out:
            print(json.dumps(json_safe(report), allow_nan=False), file=out, flush=True)
        return rc

    end = _End(role, emit)
    stop.hooks.append(end.begin)
    try:
        try:
            role.loop(stop)
        finally:
            end.begin()
            end.phase = "close"
            role.close()
    except BaseException:
        if not end.take("error"):     # loop or close raised: the error is the role's end, not a hang
            threading.Event().wait()
        raise
    if not end.take():        # the watch wrote the report and is leaving the process
        threading.Event().wait()
    rc = emit(role.report())
    if exit_now:
        leave(rc)
    return rc
