"""Live re-configuration in the controller process: a GAIT_SET request in, a new network cross-faded in.

A request outside what the network reaches (controller.spiking.stages.check_targets: 0.5..3.5 Hz, knee lag
1..175 deg) is answered REJECTED and counted. A good one goes to the worker process
(controller.runtime.worker; multiprocessing spawn context, started and warmed up before the controller
says READY); the tick loop only polls a queue. Nothing heavy happens on a tick: what would be done once
on the first request or the first swap (an import, the queue's feeder thread, the first step of an
unpickled stepper) is done in start(), and a result is taken on one tick and unpickled and offered on
the next (docs/reconfig.md measures each).

    check_request(freq_hz, phase_deg) -> str | None     why a target is rejected, or None
    Reconfigurator(params, source, robot_id, answer)    .start(), .on_gait_set(frame), .poll(), .close(),
                                                        .report(); answers ACCEPTED/REJECTED/SWAPPED/FAILED
    request_gait(transport, robot_id, freq_hz, phase_deg, request_id, wait_s=0) -> (matched, answers)
"""
from __future__ import annotations

import gc
import multiprocessing as mp
import os
import pickle
import queue
from dataclasses import dataclass, field
from typing import Callable

from bus.frames import GaitSetFrame, GaitSetState, stamp_us_from_ns
from common.clock import now_ns
from controller.runtime.blend import BlendedSource
from controller.runtime.worker import _worker_main, lower_priority
from controller.spiking.params import period_of

ESCALATE_S = 1.0            # an evolution still running after this long: the worker goes SCHED_IDLE -> SCHED_BATCH


def check_request(freq_hz: float, phase_deg: float) -> str | None:
    """Why the network cannot be evolved for this target (one line), or None when it can."""
    from controller.spiking.stages import check_targets

    try:
        check_targets(float(freq_hz), float(phase_deg))
    except ValueError as e:
        return str(e)
    return None


@dataclass
class ReconfigCounters:
    requests: int = 0
    rejected: int = 0
    accepted: int = 0
    superseded: int = 0
    swapped: int = 0
    failed: int = 0
    escalated: int = 0            # evolutions that ran ESCALATE_S and were raised from SCHED_IDLE to SCHED_BATCH
    last_request_id: int | None = None
    last_swapped_id: int | None = None
    events: list[dict] = field(default_factory=list)


class Reconfigurator:
    """GAIT_SET handling in the controller process: validate, evolve in a worker, offer to the BlendedSource.

    `answer(GaitSetFrame)` sends the controller's answers (ACCEPTED, REJECTED, SWAPPED, FAILED, same
    request id and target). One evolution runs at a time; a request arriving meanwhile waits, and a
    newer one supersedes a waiting one (answered REJECTED, counted `superseded`).
    """

    def __init__(self, params, source: BlendedSource, robot_id: int, answer: Callable[[GaitSetFrame], None],
                 seed: int = 0, clock_ns: Callable[[], int] = now_ns, start: bool = True):
        self._params = params
        self._params_dict = params.to_dict()    # what a request sends; kept as the worker's dict after a swap
        self.source = source
        self.robot_id = robot_id
        self.answer = answer
        self.seed = seed
        self.clock_ns = clock_ns
        self.counters = ReconfigCounters()
        self._ctx = mp.get_context("spawn")
        self._req_q = self._res_q = self._proc = None
        self._running = None      # request being evolved
        self._waiting = None      # next request
        self._swapping = None     # request whose network is offered / fading in
        self._arrived = None      # (request, Evolved) taken from the queue, unpickled and offered on the next poll
        self.worker_ready = False
        self.worker_sched: dict | None = None   # the worker's scheduling (lower_priority), from its ready message
        self.warmed = False       # an unpickled stepper was stepped before the tick loop
        self._escalated = False   # the worker was raised to SCHED_BATCH for the running evolution
        self._dispatched_ns = 0
        source.on_swapped = self._swapped
        if start:
            self.start()

    @property
    def params(self):
        """The running network's params (built from the worker's dict on first use, not on a tick)."""
        if self._params is None:
            from controller.spiking.params import params_from_dict

            self._params = params_from_dict(self._params_dict, "<evolved>")
        return self._params

    def start(self, wait_ready_s: float = 60.0, cancel: Callable[[], bool] = lambda: False) -> bool:
        """Start the worker and wait until it has imported and warmed up (so its start-up CPU burst
        is over before the tick loop runs); True when it said so in time. Everything a request, a
        result or the first step of a new network would otherwise do once on a tick is done here:
        controller.spiking.stages imported (check_request needs it), the request queue's feeder thread
        started and the worker's pickled stepper unpickled and stepped (docs/reconfig.md has the costs)."""
        if self._proc is not None:
            return self.worker_ready
        import controller.spiking.stages  # noqa: F401  (check_request imports it)

        self._req_q, self._res_q = self._ctx.Queue(), self._ctx.Queue()
        self._proc = self._ctx.Process(target=_worker_main,
                                       args=(self._req_q, self._res_q, os.getpid(), self._params_dict,
                                             getattr(self.source.current, "substeps", 1)),
                                       name="redbot-reconfig", daemon=True)
        self._proc.start()
        end = now_ns() + int(wait_ready_s * 1e9)
        while not self.worker_ready and self._proc.is_alive() and now_ns() < end and not cancel():
            try:
                msg = self._res_q.get(timeout=0.1)
            except queue.Empty:
                continue
            if msg[0] == "ready":
                self._on_ready(msg[2])
        if self.worker_ready:
            self._req_q.put("ping")   # starts the queue's feeder thread now, not on the first request's tick
        return self.worker_ready

    def _on_ready(self, info) -> None:
        self.worker_ready = True
        info = info or {}
        self.worker_sched = info.get("sched")
        if info.get("warm_stepper"):
            try:
                st = pickle.loads(info["warm_stepper"])
                st.step()
                st.step()
                self.warmed = True
            except Exception:
                self.warmed = False

    def _reply(self, req: GaitSetFrame, state: GaitSetState) -> None:
        f = GaitSetFrame(self.robot_id, min(max(req.freq_hz, 0.0), 65.535), min(max(req.phase_deg, 0.0), 360.0),
                         req.request_id, stamp_us_from_ns(self.clock_ns()), state)
        self.counters.events.append({"request_id": req.request_id, "state": state.name, "t_ns": self.clock_ns(),
                                     "freq_hz": req.freq_hz, "phase_deg": req.phase_deg})
        try:
            self.answer(f)
        except Exception:
            pass

    def on_gait_set(self, frame: GaitSetFrame) -> None:
        c = self.counters
        c.requests += 1
        c.last_request_id = frame.request_id
        if check_request(frame.freq_hz, frame.phase_deg) is not None:
            c.rejected += 1
            self._reply(frame, GaitSetState.REJECTED)
            return
        if self._running is None:
            self._dispatch(frame)
        else:
            if self._waiting is not None:
                c.superseded += 1
                self._reply(self._waiting, GaitSetState.REJECTED)
            self._waiting = frame

    def _dispatch(self, frame: GaitSetFrame) -> None:
        if self._escalated and self._proc is not None:   # back below every normal task for the next evolution
            self.worker_sched = lower_priority("idle", self._proc.pid)
            self._escalated = False
        self._running = frame
        self._dispatched_ns = self.clock_ns()
        self.counters.accepted += 1
        self._req_q.put((frame.request_id, self._params_dict, frame.freq_hz, frame.phase_deg, self.seed))
        self._reply(frame, GaitSetState.ACCEPTED)

    def poll(self) -> None:
        """Once per tick, never blocking: take a finished evolution from the queue; on the next poll
        unpickle its network and offer it (the work split over two ticks: docs/reconfig.md)."""
        if self._arrived is not None:
            req, payload = self._arrived
            self._arrived = None
            st = pickle.loads(payload.stepper_pickle)
            self._swapping = (req, payload)
            self.source.offer(st, payload.period_s, tag=req.request_id)
            return
        if self._running is None or self._res_q is None:
            return
        try:
            status, tag, payload = self._res_q.get_nowait()
        except queue.Empty:
            if not self._escalated and self.clock_ns() - self._dispatched_ns > ESCALATE_S * 1e9:
                self._escalate()
            return
        if status == "ready":
            self._on_ready(payload)
            return
        req, self._running = self._running, None
        if status == "ok":
            self._arrived = (req, payload)
            self._params, self._params_dict = None, payload.params_dict   # a waiting request starts from it
        else:
            self.counters.failed += 1
            self.counters.events.append({"request_id": req.request_id, "error": payload})
            self._reply(req, GaitSetState.FAILED)
        if self._waiting is not None:
            nxt, self._waiting = self._waiting, None
            self._dispatch(nxt)

    def _escalate(self) -> None:
        """The evolution is starved (SCHED_IDLE on a busy host): let it progress at SCHED_BATCH nice 19."""
        self._escalated = True
        self.counters.escalated += 1
        if self._proc is not None:
            self.worker_sched = lower_priority("batch", self._proc.pid)

    def _swapped(self, tag) -> None:
        if self._swapping is None:
            return
        req, payload = self._swapping
        self._swapping = None
        self.counters.swapped += 1
        self.counters.last_swapped_id = req.request_id
        self._reply(req, GaitSetState.SWAPPED)
        self.counters.events[-1].update(achieved_hz=payload.frequency_hz, achieved_phase_deg=payload.phase_deg,
                                        evolve_wall_s=round(payload.wall_s, 3))

    @property
    def worker_pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def close(self, timeout_s: float = 0.5) -> None:
        """Stop the worker (asked first, then terminated, then killed): no process is left behind."""
        p, self._proc = self._proc, None
        if p is None:
            return
        try:
            self._req_q.put(None)
        except (OSError, ValueError):
            pass
        p.join(timeout_s / 2)
        if p.is_alive():
            p.terminate()
            p.join(timeout_s / 2)
        if p.is_alive():
            p.kill()
            p.join(0.2)
        for q in (self._req_q, self._res_q):
            q.cancel_join_thread()
            q.close()
            q.join_thread()
        # dropped now, so their semaphores are unlinked here and not left to the resource tracker at exit
        self._req_q = self._res_q = None
        gc.collect()

    def report(self) -> dict:
        c = self.counters
        return {"requests": c.requests, "rejected": c.rejected, "accepted": c.accepted, "superseded": c.superseded,
                "swapped": c.swapped, "failed": c.failed, "escalated": c.escalated, "last_request_id": c.last_request_id,
                "worker_sched": self.worker_sched, "warmed": self.warmed,
                "last_swapped_id": c.last_swapped_id, "swaps": self.source.swaps, "events": c.events,
                "frequency_hz": 1.0 / period_of(self.params)}


def request_gait(transport, robot_id: int, freq_hz: float, phase_deg: float, request_id: int,
                 wait_s: float = 0.0, match_timeout_s: float = 2.0) -> tuple[bool, list[GaitSetFrame]]:
    """Send one GAIT_SET request (what `redbot-hil set` does); with wait_s > 0 collect the controller's
    answers to it until SWAPPED, REJECTED or FAILED or until wait_s passes.

    Returns (a subscriber was there when it was sent, the answers). Zenoh: sent after a subscriber
    matches or match_timeout_s; CAN: at once."""
    from bus.codec import Decoder, encode
    from bus.ids import Function, make_id

    frame = GaitSetFrame(robot_id, freq_hz, phase_deg, request_id, stamp_us_from_ns(now_ns()))
    raw = encode(frame)
    matched = transport.wait_matched([make_id(Function.GAIT_SET, robot_id)], match_timeout_s)
    transport.send(raw)
    answers: list[GaitSetFrame] = []
    if wait_s <= 0:
        return matched, answers
    dec = Decoder(robot_id=robot_id)
    end = now_ns() + int(wait_s * 1e9)
    final = (GaitSetState.SWAPPED, GaitSetState.REJECTED, GaitSetState.FAILED)
    while (left := end - now_ns()) > 0:
        got = transport.recv(min(left / 1e9, 0.1))
        f = None if got is None else dec.decode(got)
        if isinstance(f, GaitSetFrame) and f.request_id == request_id and f.state != GaitSetState.REQUEST:
            answers.append(f)
            if f.state in final:
                break
    return matched, answers
