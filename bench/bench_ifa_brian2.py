"""Benchmark: one GA generation of RedBot IFA networks in brian2 against controller.spiking.ifa.simulate().

Why: issue 2 asks the population simulation to be >= 2x faster than brian2 on the same networks. This
script builds one population the way the GA does (trial solution + (P-1) copies with every gene scaled by
U(0, 5)), simulates it with our simulator and with brian2 (same neurons, synapses, dt and duration),
prints how well the spikes agree for a few networks, then the wall times and the ratio brian2 / ours.
It prints figures and never asserts on time.

brian2 model (SEED-NOTES 1.2 with controller.spiking.ifa's choices):

    dv/dt = I_syn + a - b v + g_eff (d - v)       exponential Euler, like ours; (unless refractory): v stays at
                                                  c for t_ref after a spike (brian2's refractory = t_ref)
    dg/dt = -g / tau ;  g_eff = g * [t - t_last <= t_reset]   (seed A's adaptation reset)
    ds/dt = -s / tau_s ;  I_syn = sum_j w_ji s_j   (summed variable of a Synapses object)
    on v > v_thresh:  v <- c, g <- g [t - t_last <= t_reset] + ginc, s <- s + 1, t_last <- t

The only intended difference: brian2 detects a spike at the end of the step and resets v to c there, while
ours solves the crossing time inside the step and integrates the rest of the step from c. So spike times
differ by up to about one dt per spike; the agreement check shows this and how it shrinks with dt.

Run: .venv/bin/python bench/bench_ifa_brian2.py [--networks 200 --freq-hz 1 --dt-s 1e-3 --device auto] (bench/README.md)
"""
from __future__ import annotations

import argparse
import importlib.abc
import importlib.machinery
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller.spiking.ifa import DEFAULTS, Population, Spikes, simulate
from controller.spiking.network import Network, load_topology
from controller.spiking.stages import StagedEvolution, window


# --------------------------------------------------------------------------------------------- brian2 import
class _PtpFixFinder(importlib.abc.MetaPathFinder):
    """brian2 2.9.0 (the newest on PyPI) reads `np.ndarray.ptp`, which NumPy >= 2.4 removed, and fails to
    import. Upstream fixed it (brian-team/brian2 PR #1705, not yet released); this applies the same
    one-line fix (`np.ptp`) to brian2.units.fundamentalunits while it is imported. Nothing is written to disk."""

    target = "brian2.units.fundamentalunits"

    class _Loader(importlib.machinery.SourceFileLoader):
        def get_code(self, fullname):
            src = self.get_data(self.path).decode("utf-8").replace("np.ndarray.ptp", "np.ptp")
            return compile(src, self.path, "exec", dont_inherit=True)

    def find_spec(self, fullname, path, target=None):
        if fullname != self.target:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is not None and spec.origin:
            spec.loader = self._Loader(fullname, spec.origin)
        return spec


def import_brian2():
    """Import brian2 (with the NumPy >= 2.4 fix if needed); None if it is not installed."""
    if not hasattr(np.ndarray, "ptp"):
        sys.meta_path.insert(0, _PtpFixFinder())
    try:
        import brian2
    except ImportError:
        return None
    return brian2


# ------------------------------------------------------------------------------------------------ networks
def staged_trial(network: Network, freq_hz: float, phase_deg: float) -> np.ndarray:
    """The stages' trial solutions applied in turn (half-centre at freq_hz, knee at phase_deg, staircase pools
    on every joint), so that every neuron of the trial network is active, as in the profile stage."""
    evo = StagedEvolution(network, freq_hz, phase_deg)
    genes = evo.gait_trial(evo.frequency_trial(network.default_genes))
    for joint in network.topology.joints:
        genes = evo.profile_trial(genes, joint.name)
    return genes


def ga_generation(network: Network, trial: np.ndarray, n_networks: int, t_reset_s: float,
                  rng: np.random.Generator) -> Population:
    """The GA's initial population (controller.spiking.ga): row 0 = the trial genes, rows 1.. = every gene of the
    trial times U(0, 5), drawn per gene; mapped to an ifa.Population of the whole network."""
    genes = np.vstack([trial, trial * rng.uniform(0.0, 5.0, size=(n_networks - 1, trial.size))])
    pop, _ = network.population(genes, t_reset_s)
    return pop


# ----------------------------------------------------------------------------------------------- brian2 run
@dataclass
class Brian2Result:
    spikes: Spikes
    device: str
    setup_s: float     # building the brian2 objects in Python
    codegen_s: float   # code generation (standalone) / first-run codegen + compile (runtime)
    compile_s: float   # C++ compile (standalone only)
    run_s: list[float]     # simulation loop only (standalone: as reported by the binary)
    process_s: list[float]  # the whole run step (standalone: binary start, loop, writing results)


def run_brian2(b2, pop: Population, duration_s: float, dt_s: float, device: str, repeats: int,
               before_each_run: Callable[[], None] | None = None, max_rate_hz: float = 600.0) -> Brian2Result:
    """Simulate `pop` with brian2 on `device` ('cpp_standalone' or 'runtime'); spikes in Spikes layout.

    `before_each_run` is called before every timed run, so the caller can interleave its own timed runs
    (the machine is shared: interleaving exposes both simulators to the same load)."""
    P, N = pop.a.shape
    workdir = tempfile.mkdtemp(prefix="bench_brian2_")
    b2.prefs.logging.console_log_level = "WARNING"
    b2.prefs.logging.file_log = False
    b2.prefs.logging.delete_log_on_exit = True
    try:
        if device == "cpp_standalone":
            b2.set_device("cpp_standalone", directory=os.path.join(workdir, "project"), build_on_run=False)
            b2.prefs.devices.cpp_standalone.openmp_threads = 0  # one thread, like ours
        else:
            b2.set_device("runtime")
            b2.prefs.codegen.target = "cython"
            b2.prefs.codegen.runtime.cython.cache_dir = os.path.join(workdir, "cython")
        t0 = time.perf_counter()
        b2.start_scope()
        b2.defaultclock.dt = dt_s * b2.second
        eqs = """
        dv/dt = I_syn + a - b*v + g_eff*(d - v) : 1 (unless refractory)
        dg/dt = -g/tau : Hz
        ds/dt = -s/tau_s : 1
        g_eff = g*int(t - t_last <= t_reset) : Hz
        I_syn : Hz
        a : Hz (constant)
        b : Hz (constant)
        ginc : Hz (constant)
        d : 1 (constant)
        tau : second (constant)
        v_thresh : 1 (constant)
        c : 1 (constant)
        t_reset : second (constant)
        t_ref : second (constant)
        t_last : second
        """
        reset = "v = c\ng = g*int(t - t_last <= t_reset) + ginc\ns += 1\nt_last = t"
        group = b2.NeuronGroup(P * N, eqs, threshold="v > v_thresh", reset=reset, method="exponential_euler",
                               refractory="t_ref", namespace={"tau_s": pop.tau_s * b2.second})
        group.a = pop.a.ravel() * b2.Hz
        group.b = pop.b.ravel() * b2.Hz
        group.ginc = pop.ginc.ravel() * b2.Hz
        group.d = pop.d.ravel()
        group.tau = pop.tau.ravel() * b2.second
        group.v_thresh = pop.v_thresh.ravel()
        group.c = pop.c.ravel()
        group.t_reset = pop.t_reset.ravel() * b2.second
        group.t_ref = pop.t_ref.ravel() * b2.second
        group.v = pop.v0.ravel()
        syn = b2.Synapses(group, group, model="w : Hz (constant)\nI_syn_post = w*s_pre : Hz (summed)")
        offs = (np.arange(P) * N)[:, None]
        syn.connect(i=(offs + pop.pre[None, :]).ravel(), j=(offs + pop.post[None, :]).ravel())
        syn.w = pop.w.ravel() * b2.Hz
        mon = b2.SpikeMonitor(group)
        net = b2.Network(group, syn, mon)
        setup_s = time.perf_counter() - t0
        run_s, process_s = [], []
        if device == "cpp_standalone":
            net.run(duration_s * b2.second)
            dev = b2.get_device()
            t0 = time.perf_counter()
            dev.build(directory=os.path.join(workdir, "project"), compile=True, run=False, with_output=False)
            build_s = time.perf_counter() - t0
            compile_s = float(dev.timers["compile"]["make"] or 0.0) + float(dev.timers["compile"]["clean"] or 0.0)
            codegen_s = build_s - compile_s
            for _ in range(repeats):
                if before_each_run is not None:
                    before_each_run()
                t0 = time.perf_counter()
                dev.run(with_output=False)
                process_s.append(time.perf_counter() - t0)
                run_s.append(float(dev._last_run_time))
        else:
            # The first run pays for code generation and Cython compilation; time it apart from the runs after.
            t0 = time.perf_counter()
            net.store("start")
            net.run(dt_s * b2.second)
            codegen_s = time.perf_counter() - t0
            compile_s = 0.0
            for _ in range(repeats):
                if before_each_run is not None:
                    before_each_run()
                net.restore("start")
                t0 = time.perf_counter()
                net.run(duration_s * b2.second)
                run_s.append(time.perf_counter() - t0)
                process_s.append(run_s[-1])
        idx = np.asarray(mon.i[:], dtype=np.int64)
        t_spk = np.asarray(mon.t[:] / b2.second, dtype=np.float64)
    finally:
        if device == "cpp_standalone":
            b2.device.reinit()
            b2.device.activate()
            b2.set_device("runtime")
        shutil.rmtree(workdir, ignore_errors=True)
    counts = np.bincount(idx, minlength=P * N).reshape(P, N).astype(np.int64)
    K = int(np.ceil(duration_s * max_rate_hz)) + 1
    times = np.full((P, N, K), np.nan)
    order = np.lexsort((t_spk, idx))
    idx, t_spk = idx[order], t_spk[order]
    rank = np.arange(idx.size) - np.searchsorted(idx, idx)
    keep = rank < K
    times[idx[keep] // N, idx[keep] % N, rank[keep]] = t_spk[keep]
    return Brian2Result(Spikes(times, counts, duration_s), device, setup_s, codegen_s, compile_s, run_s, process_s)


# --------------------------------------------------------------------------------------------- agreement
def agreement(ours: Spikes, theirs: Spikes, nets: list[int], first_k: int = 10) -> tuple[float, float, float]:
    """(median over neurons of the relative spike-count difference, median and 90th percentile |time
    difference| of the k-th spike for the first `first_k` spikes of every neuron) over the networks `nets`.
    Spikes are paired by rank: small per-spike offsets accumulate along a train, so pairing late spikes
    would mostly measure the drift. The count difference is a per-neuron median because the neurons that
    fire fastest (up to 1 / t_ref, or 1 / dt without a refractory period) would dominate a total."""
    diffs = []
    for p in nets:
        for i in range(ours.counts.shape[1]):
            a, b = ours.train(p, i), theirs.train(p, i)
            k = min(first_k, a.size, b.size)
            diffs.extend(np.abs(a[:k] - b[:k]).tolist())
    n_a, n_b = ours.counts[nets].ravel(), theirs.counts[nets].ravel()
    active = (n_a > 0) | (n_b > 0)
    rel = float(np.median(np.abs(n_a - n_b)[active] / np.maximum(n_b[active], 1))) if active.any() else 0.0
    if not diffs:
        return rel, float("nan"), float("nan")
    return rel, float(np.median(diffs)), float(np.percentile(diffs, 90))


def print_agreement(label: str, ours: Spikes, theirs: Spikes, nets: list[int], names=("ours", "brian2")) -> None:
    print(f"  {label}")
    print(f"    {'net':>4} {'spikes ' + names[0]:>13} {names[1]:>13} {'count diff':>10} "
          f"{'first 10 spikes/neuron: median |t diff| ms':>43} {'p90':>8}")
    print(f"    {'':>4} {'':>13} {'':>13} {'(median/neuron)':>10}")
    for p in nets:
        rel, med, mx = agreement(ours, theirs, [p])
        print(f"    {p:>4} {int(ours.counts[p].sum()):>13} {int(theirs.counts[p].sum()):>13} {rel:>10.1%} "
              f"{med * 1e3:>43.3f} {mx * 1e3:>8.3f}")
    rel, med, mx = agreement(ours, theirs, nets)
    print(f"    all  count diff {rel:.1%} (median/neuron), first-10-spike |t diff| median {med * 1e3:.3f} ms, "
          f"p90 {mx * 1e3:.3f} ms")


# -------------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--networks", type=int, default=200, help="networks in the population (GA: 200)")
    ap.add_argument("--topology", default="redbot", help="built-in topology name or JSON file")
    ap.add_argument("--freq-hz", type=float, default=1.0,
                    help="target walking frequency: sets t_reset = T/2, the default duration and the trial")
    ap.add_argument("--phase-deg", type=float, default=45.0, help="hip-to-knee phase of the trial")
    ap.add_argument("--trial", choices=("staged", "default"), default="staged",
                    help="staged: the GA stages' trial solutions; default: the topology file's genes")
    ap.add_argument("--duration-s", type=float, default=None,
                    help="simulated time per network, s (default: the GA stages' window, 6 periods)")
    ap.add_argument("--dt-s", type=float, default=DEFAULTS.dt_s, help="integration step, s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per simulator (the minimum is used)")
    ap.add_argument("--device", choices=("auto", "cpp_standalone", "runtime"), default="auto",
                    help="brian2 device; auto = C++ standalone if it builds, else the runtime (Cython)")
    ap.add_argument("--check-networks", type=int, default=4, help="networks compared spike by spike")
    ap.add_argument("--fine-dt-s", type=float, nargs="*", default=[1e-4, 1e-5],
                    help="also compare the checked networks at these steps; the finest is the accuracy reference "
                         "(give none to skip)")
    ap.add_argument("--no-equal-accuracy", dest="equal_accuracy", action="store_false",
                    help="skip timing brian2 on the whole population at the step where it is as accurate as ours")
    args = ap.parse_args(argv)
    if not 0 < args.freq_hz <= 10:
        ap.error("--freq-hz must be in (0, 10]")
    period_s = 1.0 / args.freq_hz
    if args.duration_s is None:
        args.duration_s = window(period_s)[1]
    if args.networks < 1 or args.duration_s <= 0 or not 0 < args.dt_s <= 0.01 or args.repeats < 1:
        ap.error("need --networks >= 1, --duration-s > 0, 0 < --dt-s <= 0.01, --repeats >= 1")
    if any(not 0 < f <= 0.01 for f in args.fine_dt_s):
        ap.error("every --fine-dt-s must be in (0, 0.01]")

    b2 = import_brian2()
    if b2 is None:
        print("brian2 is not installed: .venv/bin/pip install -e '.[bench]'")
        return 2
    try:
        network = Network(load_topology(args.topology))
    except ValueError as exc:
        ap.error(str(exc))
    if args.trial == "staged" and not {"hip_left", "hip_right", "knee_left"} <= set(network.topology.roles):
        ap.error("--trial staged needs a topology with roles hip_left, hip_right and knee_left; use --trial default")
    trial = staged_trial(network, args.freq_hz, args.phase_deg) if args.trial == "staged" else network.default_genes
    pop = ga_generation(network, trial, args.networks, 0.5 * period_s, np.random.default_rng(args.seed))
    n_steps = int(round(args.duration_s / args.dt_s))
    print(f"population: {pop.n_networks} '{network.topology.name}' networks x {pop.n_neurons} neurons, "
          f"{pop.pre.size} synapses each; GA initial population around the {args.trial} trial; "
          f"t_reset {0.5 * period_s:g} s; {args.duration_s:g} s at dt {args.dt_s * 1e3:g} ms ({n_steps} steps)")
    print(f"brian2 {b2.__version__}, numpy {np.__version__}; both single-threaded")

    t0 = time.perf_counter()
    ours = simulate(pop, args.duration_s, args.dt_s, backend="numba")
    ours_first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours_np = simulate(pop, args.duration_s, args.dt_s, backend="numpy")
    ours_np_s = time.perf_counter() - t0
    same_net = np.array([np.array_equal(ours.counts[p], ours_np.counts[p]) and np.allclose(
        ours.times[p], ours_np.times[p], rtol=0, atol=1e-9, equal_nan=True) for p in range(pop.n_networks)])

    ours_runs: list[float] = []

    def time_ours_once() -> None:
        t0 = time.perf_counter()
        simulate(pop, args.duration_s, args.dt_s, backend="numba")
        ours_runs.append(time.perf_counter() - t0)

    devices = ["cpp_standalone", "runtime"] if args.device == "auto" else [args.device]
    res = None
    for dev in devices:
        try:
            ours_runs.clear()
            res = run_brian2(b2, pop, args.duration_s, args.dt_s, dev, args.repeats, before_each_run=time_ours_once)
            break
        except Exception as exc:  # a failed C++ build falls back to the runtime device
            print(f"brian2 device {dev} failed ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})")
    if res is None:
        return 1

    nets = list(range(min(args.check_networks, args.networks)))
    print("\nagreement, networks 0-%d (0 = the trial); brian2 records the start of the step in which v crossed:"
          % (len(nets) - 1))
    print_agreement(f"dt {args.dt_s * 1e3:g} ms (the benchmark)", ours, res.spikes, nets)
    sub = pop.take(nets)
    fine: dict[float, Spikes] = {}  # brian2 spikes of the checked networks per finer dt
    for fine_dt in sorted(args.fine_dt_s, reverse=True):
        fine_ours = simulate(sub, args.duration_s, fine_dt)
        fine[fine_dt] = run_brian2(b2, sub, args.duration_s, fine_dt, res.device, 1).spikes
        print_agreement(f"dt {fine_dt * 1e3:g} ms (same networks)", fine_ours, fine[fine_dt], nets)
    print("  (the differences shrink with dt: both integrate the same equations; brian2 resets v at the end of")
    print("   the step, ours at the crossing. Burst ends and onsets are sensitive, so they move most.)")
    print(f"  whole population at the benchmark dt: {int(ours.counts.sum())} spikes ours, "
          f"{int(res.spikes.counts.sum())} brian2")
    print(f"  ours, numba vs numpy path: identical spike trains in {int(same_net.sum())}/{same_net.size} networks"
          + ("" if same_net.all() else f" (differing: {np.flatnonzero(~same_net)[:10].tolist()})"))

    # Accuracy against the finest brian2 run, and the coarsest brian2 step that is as accurate as ours.
    eq_dt = None
    if fine:
        ref_dt = min(fine)
        ref = fine[ref_dt]
        print(f"\naccuracy against brian2 at dt {ref_dt * 1e3:g} ms (the reference), networks 0-{len(nets) - 1}:")
        print(f"    {'simulator':<22} {'count diff (median/neuron)':>27} {'first 10 spikes: median |t diff| ms':>36}"
              f" {'p90':>8}")
        rows = [("ours", args.dt_s, ours), ("brian2", args.dt_s, res.spikes)]
        rows += [("brian2", f, fine[f]) for f in sorted(fine, reverse=True) if f != ref_dt]
        err = {}
        for who, dt, sp in rows:
            rel, med, p90 = agreement(sp, ref, nets)
            err[(who, dt)] = med
            print(f"    {who + ', dt %g ms' % (dt * 1e3):<22} {rel:>27.1%} {med * 1e3:>36.3f} {p90 * 1e3:>8.3f}")
        target = err[("ours", args.dt_s)]
        b2_dts = [dt for who, dt, _ in rows if who == "brian2"]
        good = [dt for dt in b2_dts if err[("brian2", dt)] <= target]
        if args.dt_s in good:
            print(f"  brian2 at dt {args.dt_s * 1e3:g} ms is already as accurate as ours")
        elif good:
            eq_dt = max(good)
            print(f"  brian2 needs dt {eq_dt * 1e3:g} ms to be as accurate as ours at dt {args.dt_s * 1e3:g} ms")
        elif len(b2_dts) > 1:
            eq_dt = min(b2_dts)
            print(f"  brian2 is less accurate than ours at dt {args.dt_s * 1e3:g} ms even at dt {eq_dt * 1e3:g} ms "
                  f"(the finest step checked below the reference)")
    eq_loop_s = None
    if eq_dt is not None and args.equal_accuracy:
        eq = run_brian2(b2, pop, args.duration_s, eq_dt, res.device, 1)
        eq_loop_s = min(eq.run_s)

    ours_s = min(ours_runs)
    b2_run = min(res.run_s)
    b2_proc = min(res.process_s)
    print(f"\nwall times (min of {args.repeats} interleaved runs each):")
    print(f"  ours (numba)          {ours_s * 1e3:9.1f} ms   (first call, incl. JIT or cache load: "
          f"{ours_first_s * 1e3:.1f} ms)")
    print(f"  ours (numpy path)     {ours_np_s * 1e3:9.1f} ms   (one run)")
    print(f"  brian2 [{res.device}]")
    print(f"    python setup        {res.setup_s * 1e3:9.1f} ms")
    if res.device == "cpp_standalone":
        print(f"    code generation     {res.codegen_s * 1e3:9.1f} ms")
        print(f"    C++ compile (make)  {res.compile_s * 1e3:9.1f} ms")
        print(f"    simulation loop     {b2_run * 1e3:9.1f} ms   (as reported by the binary)")
        print(f"    binary run          {b2_proc * 1e3:9.1f} ms   (process start, loop, writing spikes)")
    else:
        print(f"    codegen + compile   {res.codegen_s * 1e3:9.1f} ms   (first run, one step)")
        print(f"    simulation run      {b2_run * 1e3:9.1f} ms")
    print(f"\nratio brian2 / ours (numba), simulation loop: {b2_run / ours_s:.2f}x   (> 1: ours is faster)")
    if res.device == "cpp_standalone":
        print(f"ratio brian2 / ours (numba), binary run:      {b2_proc / ours_s:.2f}x")
    print(f"ratio brian2 / ours (numpy path):             {b2_run / ours_np_s:.2f}x")
    if eq_loop_s is not None:
        bound = "" if err[("brian2", eq_dt)] <= target else " (a lower bound: brian2 is still less accurate there)"
        print(f"ratio at equal accuracy, brian2 at dt {eq_dt * 1e3:g} ms ({eq_loop_s * 1e3:.1f} ms loop) / ours at dt "
              f"{args.dt_s * 1e3:g} ms: {eq_loop_s / ours_s:.2f}x{bound}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
