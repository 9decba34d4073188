"""The live re-configuration's worker process: re-evolve the running network for a new gait target.

`evolve_stepper` runs the frequency and gait stages of controller.spiking.stages.StagedEvolution with the
current network as the trial (and the stages' time-scaled trial when that fits the frequency better),
then the hip and knee profile stages when the network was fitted to a joint profile, and steps the
result through its start-up to its next phase mark, so it can be swapped in at once. The worker runs
below every normal task (`lower_priority`), so the evolution never delays a controller tick; the
figures behind POP_SIZE and the priorities are in docs/reconfig.md.
"""
from __future__ import annotations

import os
import pickle
import queue
from dataclasses import dataclass

from controller.runtime.blend import RisingCrossing, mark_joint

FREQ_FITNESS_GOOD_S2 = 1e-6  # frequency fitness (period error^2) below which the current-network trial is kept
POP_SIZE = 64               # GA population of the live evolution (docs/reconfig.md)
WARMUP_PERIODS = 2          # start-up transient of a fresh network, as controller.spiking.stages discards


@dataclass
class Evolved:
    """What the worker sends back: the new network, warmed up to just after its phase mark."""

    stepper_pickle: bytes
    params_dict: dict
    period_s: float
    frequency_hz: float
    phase_deg: float
    wall_s: float


def evolve_stepper(params, freq_hz: float, phase_deg: float, seed: int = 0, pop_size: int = POP_SIZE,
                   substeps: int = 1) -> Evolved:
    """Frequency + gait stages from the current network, then a warmed-up stepper of the result.

    Raises controller.spiking.stages.EvolutionError when no network oscillates or the knee does not lag."""
    import time

    from controller.spiking import fitness as fit
    from controller.spiking.params import NetworkParams
    from controller.spiking.stages import EvolutionError, StagedEvolution
    from controller.spiking.stepper import NetworkStepper

    t0 = time.perf_counter()
    ev = StagedEvolution(params.network, freq_hz, phase_deg, seed=seed, pop_size=pop_size, dt_s=params.dt_s,
                         t_ref_s=params.t_ref_s)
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
                        dt_s=params.dt_s, t_ref_s=params.t_ref_s, topology_ref=params.topology_ref,
                        target=target,
                        achieved={"frequency_hz": m["hc"].frequency_hz,
                                  "frequency_paper_hz": m["hc"].frequency_paper_hz, "phase_deg": m["phase_deg"], **mse},
                        servo_map=params.servo_map, stages=stages, seed=seed,
                        feedback=params.feedback)   # a walk file keeps its reflexes and sensory pathways
    period_s = 1.0 / m["hc"].frequency_hz if m["hc"].frequency_hz else 1.0 / freq_hz
    st = NetworkStepper(new, substeps=substeps)
    per = int(round(period_s / st.tick_s))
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
    """The joint profile the params were evolved to: the resampled cycle the file holds (target.profile_hip_deg,
    profile_knee_deg), so the file alone is enough, else target.profile ('human' or a CSV) if it still loads."""
    import numpy as np

    from controller.spiking.gaitdata import GaitDataError, GaitProfile, load_profile

    target = params.target or {}
    name = target.get("profile")
    hip, knee = target.get("profile_hip_deg"), target.get("profile_knee_deg")
    if hip is not None and knee is not None and len(hip) == len(knee) >= 3:
        n = len(hip)
        return GaitProfile(np.arange(n) * 100.0 / n, np.asarray(hip, float), np.asarray(knee, float),
                           name or "<params target>")
    if not name:
        return None
    try:
        return load_profile(name)
    except (GaitDataError, OSError):
        return None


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


def _worker_main(req_q, res_q, parent_pid: int, params_dict: dict | None = None,
                 substeps: int = 1) -> None:  # pragma: no cover - runs in the worker process
    """Worker process: evolve each request; exits when told (None) or when the controller is gone.

    Its ready message carries its scheduling (lower_priority) and a pickled stepper of the controller's
    current network, built and stepped here as an evolved one is: the controller steps it once before
    its tick loop, so the numba specialisation an unpickled stepper needs on its first step is loaded
    then, not on the tick the cross-fade starts."""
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

            st = NetworkStepper(params_from_dict(params_dict, "<controller>"), substeps=substeps)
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
            res = evolve_stepper(params_from_dict(params_dict, "<controller>"), freq_hz, phase_deg, seed,
                             substeps=substeps)
            res_q.put(("ok", tag, res))
        except EvolutionError as e:
            res_q.put(("failed", tag, str(e)))
        except Exception as e:  # any other failure is reported to the controller, never a dead worker
            res_q.put(("failed", tag, f"{type(e).__name__}: {e}"))
