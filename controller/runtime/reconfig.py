"""Live re-configuration: re-evolve the network for a new gait beside the tick loop and swap it in smoothly.

Request: a GAIT_SET frame (`redbot-hil set`) outside what the network reaches (controller.spiking.stages.
check_targets: 0.5..3.5 Hz, knee lag 1..175 deg) is answered REJECTED and counted. A good one goes to
a worker process (multiprocessing spawn context, SCHED_IDLE, raised to SCHED_BATCH nice 19 when an
evolution takes longer than ESCALATE_S: `lower_priority`; started and warmed up before the controller
says READY); the tick loop only polls a queue, so the evolution never delays a tick.

Nothing heavy on a tick (measured in the controller on the bus, bench/bench_reconfig.py --verbose:
before these were moved, a change cost 12-20 missed ticks at the request and 4-7 when the cross-fade
began): controller.spiking.stages is imported in start() (the first check_request imported it on the tick:
12-13 ms), the GAIT_SET answer publisher is declared by controller.runtime.process at start, the request
queue's feeder thread is started then, and the worker's ready message carries a pickled stepper of
the current network that start() unpickles and steps, because the first step of the first unpickled
stepper in a process loads another numba specialisation (5.5 ms, on the tick the cross-fade began).
A result is taken off the queue on one tick and unpickled and offered on the next; the params object
is built from the worker's dict only when asked for (Reconfigurator.params).

Evolution (`evolve_stepper`): the frequency and gait stages of StagedEvolution with the current
network as the trial; if its frequency fit stops above FREQ_FITNESS_GOOD_S2 the stages' time-scaled
trial is run too and the better kept (bundled 1.5 Hz -> 2 Hz: current trial 3.6e-6, 1.988 Hz; scaled
9.5e-7, 2.000 Hz; from a 1 Hz network the current trial ran at 2.05 Hz). When the params were fitted
to a joint profile (target.profile), the hip and knee profile stages run as well: without them the
pools keep gains fitted to the old period (at 2 Hz: hip -36..74 deg, 47 deg per command; with them
-3..43 deg, <= 10 deg). GA population POP_SIZE = 64 (CLI: 200): 0.5-0.7 s instead of 1.7-2.5 s, long-run
frequency within 0.4 %, profile MSE <= 4 deg^2 (measured 1 and 1.5 Hz -> 2 and 3 Hz; 32 gave 2.05 Hz
once). The result is stepped through its start-up (2 periods) to its next phase mark and sent back
pickled.

Swap (`BlendedSource`): the phase mark is the left hip angle rising through the middle of its last
cycle's range (`RisingCrossing`). The offered network waits at its mark; on the tick the running
network passes its own mark both are at the same phase, and from the next tick both are stepped and
the joint angles cross-faded, (1 - w) old + w new, w a raised cosine over blend_s (0.3 s); then the
new network runs alone. tests/test_reconfig.py checks that no per-command change across the swap
exceeds what either network does alone (and that an unmatched cut does).

API:
    check_request(freq_hz, phase_deg) -> str | None          why a target is rejected, or None
    evolve_stepper(params, freq_hz, phase_deg, seed=0, pop_size=64) -> Evolved   (the worker's job)
    BlendedSource(stepper, period_s, blend_s=0.3)  .step() -> angles rad, .offer(stepper, period_s, tag)
    Reconfigurator(params, source, robot_id, answer)  .start(), .on_gait_set(frame), .poll(), .close(),
                                                      .report(); answers ACCEPTED/REJECTED/SWAPPED/FAILED;
                                                      .worker_sched, .warmed (also in report())
    lower_priority(policy="idle", pid=0) -> {'policy', 'nice'}  a process's scheduling (the worker's)
    request_gait(transport, robot_id, freq_hz, phase_deg, request_id, wait_s=0) -> (matched, answers)
"""
from __future__ import annotations

import math
import multiprocessing as mp
import os
import pickle
import queue
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from common.clock import now_ns
from bus.frames import GaitSetFrame, GaitSetState, stamp_us_from_ns

BLEND_S = 0.3               # cross-fade length (measured: tests/test_reconfig.py)
FREQ_FITNESS_GOOD_S2 = 1e-6  # frequency fitness (period error^2) below which the current-network trial is kept
POP_SIZE = 64               # GA population of the live evolution (measured, module docstring)
ESCALATE_S = 1.0            # an evolution still running after this long: the worker goes SCHED_IDLE -> SCHED_BATCH
WARMUP_PERIODS = 2          # start-up transient of a fresh network, as controller.spiking.stages discards


def check_request(freq_hz: float, phase_deg: float) -> str | None:
    """Why the network cannot be evolved for this target (one line), or None when it can."""
    from controller.spiking.stages import check_targets

    try:
        check_targets(float(freq_hz), float(phase_deg))
    except ValueError as e:
        return str(e)
    return None


def period_of(params) -> float:
    """Walking period (s) the params were evolved for (achieved frequency, else target, else 1 Hz)."""
    for d in (params.achieved or {}, params.target or {}):
        f = d.get("frequency_hz")
        if f:
            return 1.0 / float(f)
    return 1.0


class RisingCrossing:
    """True on the tick a joint angle rises through the middle of its last cycle's range (the phase mark).

    The middle and a hysteresis of a quarter of the range come from the previous cycle (min and max
    between two marks); the first `learn_ticks` only learn them, and a cycle without a mark for
    2 * learn_ticks (the range came from a start-up transient) is learnt again. The same rule on both networks
    marks the same phase of their cycles, whatever their periods and profile shifts.
    """

    def __init__(self, joint: int, learn_ticks: int):
        self.joint = joint
        self.learn_ticks = max(1, learn_ticks)
        self.n = 0
        self.mid = self.hyst = None
        self.lo = math.inf
        self.hi = -math.inf
        self.armed = False
        self._since = 0

    def update(self, angles) -> bool:
        a = float(angles[self.joint])
        self.n += 1
        self._since += 1
        self.lo, self.hi = min(self.lo, a), max(self.hi, a)
        if self.mid is None or self._since >= 2 * self.learn_ticks:
            if self._since >= self.learn_ticks:
                self._new_cycle()
            return False
        if a < self.mid - self.hyst:
            self.armed = True
        elif self.armed and a >= self.mid:
            self._new_cycle()
            return True
        return False

    def _new_cycle(self) -> None:
        self.mid, self.hyst = 0.5 * (self.lo + self.hi), 0.25 * (self.hi - self.lo)
        self.lo, self.hi, self.armed, self._since = math.inf, -math.inf, False, 0


def mark_joint(joint_names) -> int:
    """The joint whose phase is matched: the left hip when there is one."""
    names = list(joint_names)
    return names.index("left_hip") if "left_hip" in names else 0


@dataclass
class Evolved:
    """What the worker sends back: the new network, warmed up to just after its phase mark."""

    stepper_pickle: bytes
    params_dict: dict
    period_s: float
    frequency_hz: float
    phase_deg: float
    wall_s: float


def evolve_stepper(params, freq_hz: float, phase_deg: float, seed: int = 0, pop_size: int = POP_SIZE) -> Evolved:
    """Frequency + gait stages from the current network, then a warmed-up stepper of the result.

    Raises controller.spiking.stages.EvolutionError when no network oscillates or the knee does not lag."""
    import time

    from controller.spiking import fitness as fit
    from controller.spiking.params import NetworkParams
    from controller.spiking.stepper import NetworkStepper
    from controller.spiking.stages import EvolutionError, StagedEvolution

    t0 = time.perf_counter()
    ev = StagedEvolution(params.network, freq_hz, phase_deg, seed=seed, pop_size=pop_size, dt_s=params.dt_s)
    g, r_freq = ev.run_frequency(params.genes, trial=params.genes)
    if r_freq.fitness > FREQ_FITNESS_GOOD_S2:   # also try the time-scaled trial; the better one wins
        g2, r2 = ev.run_frequency(params.genes)
        if r2.fitness < r_freq.fitness:
            g, r_freq = g2, r2
    if r_freq.fitness >= fit.NO_OSCILLATION_S2:
        raise EvolutionError(f"no network oscillates at {freq_hz} Hz (best fitness {r_freq.fitness:.3g})")
    g, r_gait = ev.run_gait(g)
    if r_gait.fitness >= fit.KNEE_LEADS_DEG2:
        raise EvolutionError(f"no network has a knee burst that lags the hip (best gait fitness {r_gait.fitness:.3g})")
    stages = [r_freq.to_dict(), r_gait.to_dict()]
    mse = {"mse_hip_deg2": None, "mse_knee_deg2": None}
    target = {"frequency_hz": float(freq_hz), "phase_deg": float(phase_deg), "profile": None}
    profile = _profile_of(params)
    if profile is not None:   # without the profile stages the pools keep gains fitted at the old period
        hip_ref, knee_ref = profile.resample(fit.N_PROFILE)
        g, rs, info = ev.run_profile(g, hip_ref, knee_ref)
        stages += [r.to_dict() for r in rs]
        mse = {"mse_hip_deg2": info["mse_hip_deg2"], "mse_knee_deg2": info["mse_knee_deg2"]}
        target.update(profile=profile.source, profile_shift_samples=info["shift"])
    m = ev.measure(g)[0]
    new = NetworkParams(topology=params.topology, genes=g, t_reset_s=ev.t_reset_s, tau_s=params.tau_s, c=params.c,
                        dt_s=params.dt_s, topology_ref=params.topology_ref,
                        target=target,
                        achieved={"frequency_hz": m["hc"].frequency_hz,
                                  "frequency_paper_hz": m["hc"].frequency_paper_hz, "phase_deg": m["phase_deg"], **mse},
                        servo_map=params.servo_map, stages=stages, seed=seed)
    period_s = 1.0 / m["hc"].frequency_hz if m["hc"].frequency_hz else 1.0 / freq_hz
    st = NetworkStepper(new)
    per = int(round(period_s / st.dt_s))
    mark = RisingCrossing(mark_joint(st.joint_names), per)
    warm = WARMUP_PERIODS * per
    for k in range(warm + 4 * per):
        a = st.step()
        if k >= per and mark.update(a) and k >= warm:   # the first period (start-up transient) is not learnt
            break
    else:
        raise EvolutionError("the evolved network's hip angle does not cycle after its warm-up")
    return Evolved(pickle.dumps(st), new.to_dict(), period_s, float(m["hc"].frequency_hz), float(m["phase_deg"]),
                   time.perf_counter() - t0)


def _profile_of(params):
    """The joint profile the params were evolved to (target.profile: 'human' or a CSV), if it still loads."""
    from controller.spiking.gaitdata import GaitDataError, load_profile

    name = (params.target or {}).get("profile")
    if not name:
        return None
    try:
        return load_profile(name)
    except (GaitDataError, OSError):
        return None


class BlendedSource:
    """The controller's angle source: one network, or two cross-faded while a new one is swapped in."""

    def __init__(self, stepper, period_s: float, blend_s: float = BLEND_S):
        self.current = stepper
        self.joint_names = list(stepper.joint_names)
        self.blend_s = blend_s
        self.dt_s = stepper.dt_s
        self._mark = RisingCrossing(mark_joint(self.joint_names), int(round(period_s / self.dt_s)))
        self._offer = None        # (stepper, period_s, tag) waiting for the phase-matched tick
        self._next = None         # (stepper, period_s, tag) being faded in
        self._k = 0
        self._n = max(1, int(round(blend_s / self.dt_s)))
        self.ticks = 0
        self.swaps: list[dict] = []   # {tag, offered_tick, blend_start_tick, done_tick}
        self.on_swapped: Callable[[object], None] | None = None
        self._offered_tick = 0

    @property
    def busy(self) -> bool:
        return self._offer is not None or self._next is not None

    def offer(self, stepper, period_s: float, tag=None) -> None:
        """Swap `stepper` in (it must sit just after its phase mark); replaces an earlier offer."""
        if list(stepper.joint_names) != self.joint_names:
            raise ValueError(f"new network drives joints {stepper.joint_names}, not {self.joint_names}")
        self._offer = (stepper, period_s, tag)
        self._offered_tick = self.ticks

    def step(self) -> np.ndarray:
        self.ticks += 1
        old = self.current.step()
        mark = self._mark.update(old)
        if self._next is not None:
            new_st, period_s, tag = self._next
            new = new_st.step()
            self._k += 1
            w = 0.5 - 0.5 * math.cos(math.pi * self._k / self._n)
            out = (1.0 - w) * old + w * new
            if self._k >= self._n:
                self.current = new_st
                self._mark = RisingCrossing(self._mark.joint, int(round(period_s / self.dt_s)))
                self._next = None
                self.swaps[-1]["done_tick"] = self.ticks
                if self.on_swapped is not None:
                    self.on_swapped(tag)
            return out
        if mark and self._offer is not None:
            self._next, self._offer, self._k = self._offer, None, 0
            self.swaps.append({"tag": self._next[2], "offered_tick": self._offered_tick,
                               "blend_start_tick": self.ticks + 1, "done_tick": None})
        return old


def lower_priority(policy: str = "idle", pid: int = 0) -> dict:
    """Put a process (0: the caller) below the normal tasks; returns {'policy': taken, 'nice': n}.

    "idle": SCHED_IDLE, which only runs when no normal task wants the CPU, and any normal task that
    wakes preempts it at once (this kernel's EEVDF scheduler special-cases idle tasks; a nice-19
    task can keep a waking one waiting for its slice): the controller's SCHED_OTHER threads (Zenoh,
    and the Python threads its SCHED_FIFO tick thread may wait on for the GIL) are never held up by
    the GA. It can starve on a busy host, so the Reconfigurator raises a worker that has run
    ESCALATE_S without an answer to "batch": SCHED_BATCH at nice 19 (weight 15 against 1024 for a
    nice-0 task), which always progresses. A policy the OS refuses leaves SCHED_OTHER at nice 19."""
    names = {"batch": "SCHED_BATCH", "idle": "SCHED_IDLE"}
    try:   # Linux keeps policy and nice per thread: every thread of the process (the queue feeder too)
        tids = [int(t) for t in os.listdir(f"/proc/{pid or os.getpid()}/task")]
    except OSError:
        tids = [pid]
    want = getattr(os, names.get(policy, ""), None)
    taken = policy if want is not None else "other"
    for tid in tids:
        try:
            if want is not None:
                os.sched_setscheduler(tid, want, os.sched_param(0))
        except OSError:
            taken = "other"
        try:
            os.setpriority(os.PRIO_PROCESS, tid, 19)
        except OSError:
            pass
    try:
        if want is not None and os.sched_getscheduler(pid) != want:
            taken = "other"
        nice = os.getpriority(os.PRIO_PROCESS, pid)
    except OSError:
        nice = None
    return {"policy": taken, "nice": nice}


def _worker_main(req_q, res_q, parent_pid: int, params_dict: dict | None = None) -> None:  # pragma: no cover - runs in the worker process
    """Worker process: evolve each request; exits when told (None) or when the controller is gone.

    Its ready message carries its scheduling (lower_priority) and a pickled stepper of the controller's
    current network, built and stepped here as an evolved one is: the controller steps it once before
    its tick loop, so the numba specialisation an unpickled stepper needs (measured 5.5 ms on the first
    step of the first one) is loaded then, not on the tick the cross-fade starts."""
    sched = lower_priority()
    from controller.spiking.params import params_from_dict
    from controller.spiking.stages import EvolutionError

    warm = None
    try:  # load numba's cached kernels now, not at the first request
        from controller.spiking import ifa
        from controller.spiking.network import Network, load_topology

        net = Network(load_topology("redbot"))
        ifa.simulate(net.population(net.default_genes, 0.5)[0], 0.01)
        if params_dict is not None:
            from controller.spiking.stepper import NetworkStepper

            st = NetworkStepper(params_from_dict(params_dict, "<controller>"))
            st.step()
            warm = pickle.dumps(st)
    except Exception:
        pass
    res_q.put(("ready", None, {"sched": sched, "warm_stepper": warm}))
    while True:
        try:
            req = req_q.get(timeout=0.5)
        except queue.Empty:
            if os.getppid() != parent_pid:
                return
            continue
        except (EOFError, OSError, KeyboardInterrupt):
            return
        if req is None:
            return
        if req == "ping":
            continue
        tag, params_dict, freq_hz, phase_deg, seed = req
        try:
            res = evolve_stepper(params_from_dict(params_dict, "<controller>"), freq_hz, phase_deg, seed)
            res_q.put(("ok", tag, res))
        except EvolutionError as e:
            res_q.put(("failed", tag, str(e)))
        except Exception as e:  # any other failure is reported to the controller, never a dead worker
            res_q.put(("failed", tag, f"{type(e).__name__}: {e}"))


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
        controller.spiking.stages imported (check_request: 12 ms measured), the request queue's feeder thread
        started (0.3 ms) and the worker's pickled stepper unpickled and stepped (5.5 ms)."""
        if self._proc is not None:
            return self.worker_ready
        import controller.spiking.stages  # noqa: F401  (check_request imports it)

        self._req_q, self._res_q = self._ctx.Queue(), self._ctx.Queue()
        self._proc = self._ctx.Process(target=_worker_main,
                                       args=(self._req_q, self._res_q, os.getpid(), self._params_dict),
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
        unpickle its network and offer it (the work split over two ticks, measured 1.5-2.1 ms in one)."""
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
