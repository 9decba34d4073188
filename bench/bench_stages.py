"""Times the staged evolution and the raw population simulation; prints figures and ratios.

    .venv/bin/python bench/bench_stages.py [--seeds N] [--ablation] [--profiles] [--json]

* raw population simulation: 200 networks of the frequency sub-network over the 1 Hz scoring window,
  numba path vs the pure-NumPy path (baseline measured in the same run), with and without the
  refractory period;
* frequency + gait stages for each of the 13 seed A targets and N GA seeds (target: median <= 1 s per
  target): generations (seed A: frequency within 3, gait within 2), and whether every figure at the 0.1 ms
  reference step is inside the paper's tolerances (A1: frequency within 2 %, duty within 5 %; A4: phase
  within 1 deg);
* every evolved network re-measured at 0.1 ms: how much frequency and phase move;
* --profiles: the profile stages on the human curve at 1.0, 1.5 and 2.5 Hz, N seeds (target <= 10 s each);
* --ablation: claim A11, the frequency stage without the adaptation reset (and how close it still gets).
The brian2 comparison is bench/bench_ifa_brian2.py.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from controller.spiking import fitness as fit
from controller.spiking import ifa
from controller.spiking.gaitdata import load_profile
from controller.spiking.network import Network, load_topology
from controller.spiking.stages import REFERENCE_DT_S, SWEEP_FREQS_HZ, StagedEvolution, window


def best_of(fn, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_simulation(net: Network) -> dict:
    ev = StagedEvolution(net, 1.0, 45.0)
    g = ev.frequency_trial(net.default_genes)
    genes = np.repeat(g[None], 200, 0) * np.random.default_rng(0).uniform(0.5, 1.5, (200, g.size))
    pop, _ = net.population(genes, ev.t_reset_s, neurons=["cpg1", "cpg2"])
    pop0, _ = net.population(genes, ev.t_reset_s, neurons=["cpg1", "cpg2"], t_ref_s=0.0)
    _, dur = window(1.0)
    ifa.simulate(pop, dur)  # compile / load the cache
    t_numba = best_of(lambda: ifa.simulate(pop, dur))
    t_numba0 = best_of(lambda: ifa.simulate(pop0, dur))
    t_numpy = best_of(lambda: ifa.simulate(pop, dur, backend="numpy"), repeats=1)
    steps = 200 * 2 * round(dur / ifa.DEFAULTS.dt_s)
    return {"networks": 200, "neurons": 2, "duration_s": dur, "numba_s": t_numba, "numba_no_refractory_s": t_numba0,
            "numpy_s": t_numpy, "speedup_vs_numpy": t_numpy / t_numba, "ns_per_neuron_step": t_numba / steps * 1e9}


def inside(m: dict, f: float) -> bool:
    """The paper's tolerances on one measurement (StagedEvolution.measure): A1 and A4."""
    return bool(fit.within_tolerance(m["hc"], 1.0 / f) and m["frequency_fitness"] < 9e-6 and m["gait_fitness"] < 1.0)


def bench_stages(net: Network, seeds: int) -> list[dict]:
    rows = []
    for f in SWEEP_FREQS_HZ:
        per_seed = []
        for seed in range(seeds):
            ev = StagedEvolution(net, f, 45.0, seed=seed)
            t0 = time.perf_counter()
            g, r1 = ev.run_frequency(net.default_genes)
            g, r2 = ev.run_gait(g)
            wall = time.perf_counter() - t0
            m1, m2 = ev.measure(g)[0], ev.measure(g, REFERENCE_DT_S)[0]
            per_seed.append((r1, r2, wall, g, inside(m1, f) and inside(m2, f)))
        rows.append({"target_hz": f,
                     "frequency_generations": [p[0].generations for p in per_seed],
                     "frequency_converged": [p[0].converged for p in per_seed],
                     "gait_generations": [p[1].generations for p in per_seed],
                     "gait_converged": [p[1].converged for p in per_seed],
                     "inside_tolerances_both_steps": [p[4] for p in per_seed],
                     "wall_s": [p[2] for p in per_seed], "genes_seed0": per_seed[0][3],
                     "genes": [p[3] for p in per_seed]})
    return rows


def dt_spread(net: Network, rows: list[dict]) -> dict:
    """Every evolved network re-measured at 0.1 ms: worst and median frequency and phase change."""
    df, dp = [], []
    for r in rows:
        for g in r["genes"]:
            ev = StagedEvolution(net, r["target_hz"], 45.0)
            m1, m2 = ev.measure(g)[0], ev.measure(g, REFERENCE_DT_S)[0]
            if m1["hc"].oscillates and m2["hc"].oscillates:
                df.append(abs(m2["hc"].frequency_hz / m1["hc"].frequency_hz - 1.0))
                dp.append(abs(m2["phase_deg"] - m1["phase_deg"]))
            else:
                df.append(float("inf"))
                dp.append(float("inf"))
    return {"n": len(df), "freq_rel_median": statistics.median(df), "freq_rel_max": max(df),
            "freq_rel_over_2pct": sum(x > 0.02 for x in df), "phase_median_deg": statistics.median(dp),
            "phase_max_deg": max(dp)}


def bench_profiles(net: Network, seeds: int, curves: list[str]) -> list[dict]:
    """The profile stages (knee, then hip) on each gait curve after the frequency and gait stages."""
    rows = []
    for curve, f, seed in ((c, f, s) for c in curves for f in (1.0, 1.5, 2.5) for s in range(seeds)):
        hip_ref, knee_ref = load_profile(curve).resample(fit.N_PROFILE)
        ev = StagedEvolution(net, f, 45.0, seed=seed)
        g, _ = ev.run_frequency(net.default_genes)
        g, _ = ev.run_gait(g)
        t0 = time.perf_counter()
        g, rs, info = ev.run_profile(g, hip_ref, knee_ref)
        wall = time.perf_counter() - t0
        ref = ev.figures(g, REFERENCE_DT_S, hip_ref, knee_ref, info["shift"])
        rows.append({"curve": curve, "target_hz": f, "seed": seed, "wall_s": wall,
                     "generations": [r.generations for r in rs],
                     "mse_hip_deg2": info["mse_hip_deg2"], "mse_knee_deg2": info["mse_knee_deg2"],
                     "mse_hip_deg2_at_reference_dt": ref["mse_hip_deg2"],
                     "mse_knee_deg2_at_reference_dt": ref["mse_knee_deg2"]})
    return rows


def ablation_no_reset(net: Network) -> list[dict]:
    """Claim A11: the frequency stage with the adaptation reset disabled (t_reset = 1000 s)."""
    rows = []
    for f in SWEEP_FREQS_HZ:
        out = {"target_hz": f}
        for label, reset in (("with_reset", True), ("no_reset", False)):
            ev = StagedEvolution(net, f, 45.0, seed=0, adaptation_reset=reset)
            g, r = ev.run_frequency(net.default_genes)
            hc = ev.measure(g)[0]["hc"]
            out[label] = {"converged": r.converged, "generations": r.generations, "fitness": r.fitness,
                          "frequency_error": abs(hc.frequency_hz / f - 1.0) if hc.oscillates else None}
        rows.append(out)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1, help="GA seeds per target (seed A claim A2 uses 5)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--ablation", action="store_true", help="also run the no-adaptation-reset ablation (A11)")
    ap.add_argument("--profiles", nargs="*", metavar="CURVE",
                    help="also time the profile stages at 1, 1.5 and 2.5 Hz on these gait curves ('human' or CSV "
                         "files; none given: human)")
    args = ap.parse_args()
    net = Network(load_topology("redbot"))
    sim = bench_simulation(net)
    print(f"population simulation, 200 networks x 2 neurons x {sim['duration_s']:.1f} s at 1 ms: "
          f"numba {sim['numba_s'] * 1e3:.1f} ms ({sim['numba_no_refractory_s'] * 1e3:.1f} ms without the refractory "
          f"period), numpy {sim['numpy_s'] * 1e3:.0f} ms, ratio {sim['speedup_vs_numpy']:.0f}x "
          f"({sim['ns_per_neuron_step']:.0f} ns per neuron-step)")
    rows = bench_stages(net, args.seeds)
    print(f"\nfrequency + gait stages, phase 45 deg, {args.seeds} seed(s); target <= 1 s wall per target")
    print(" f_Hz  freq_gens        gait_gens        inside at 1 ms and 0.1 ms   wall_s (per seed)")
    for r in rows:
        print(f"{r['target_hz']:5.2f}  {str(r['frequency_generations']):<16} {str(r['gait_generations']):<16} "
              f"{sum(r['inside_tolerances_both_steps'])}/{len(r['wall_s'])}{'':24}"
              + " ".join(f"{w:.2f}" for w in r["wall_s"]))
    walls = [w for r in rows for w in r["wall_s"]]
    fg = [g for r in rows for g in r["frequency_generations"]]
    gg = [g for r in rows for g in r["gait_generations"]]
    conv_f = sum(c for r in rows for c in r["frequency_converged"])
    conv_g = sum(c for r in rows for c in r["gait_converged"])
    both = sum(c for r in rows for c in r["inside_tolerances_both_steps"])
    print(f"wall: median {statistics.median(walls):.2f} s, max {max(walls):.2f} s, "
          f"{sum(w <= 1.0 for w in walls)}/{len(walls)} runs <= 1 s")
    print(f"frequency generations: median {statistics.median(fg)}, max {max(fg)}; converged {conv_f}/{len(fg)}")
    print(f"gait generations: median {statistics.median(gg)}, max {max(gg)}; converged {conv_g}/{len(gg)}")
    print(f"inside the paper's tolerances at both steps: {both}/{len(fg)}")
    spread = dt_spread(net, rows)
    print(f"all {spread['n']} evolved networks at 0.1 ms: frequency change median {spread['freq_rel_median']:.2%}, "
          f"max {spread['freq_rel_max']:.2%} ({spread['freq_rel_over_2pct']} over 2 %); phase change median "
          f"{spread['phase_median_deg']:.2f} deg, max {spread['phase_max_deg']:.2f} deg")
    prof = None
    if args.profiles is not None:
        prof = bench_profiles(net, args.seeds, args.profiles or ["human"])
        print("\nprofile stages (knee, then hip), 45 deg; target <= 10 s per target")
        for p in prof:
            print(f"{p['curve'][-24:]:>24} {p['target_hz']:4.2f} Hz seed {p['seed']}: {p['wall_s']:5.2f} s, "
                  f"generations {p['generations']}, "
                  f"MSE hip {p['mse_hip_deg2']:.2f} / {p['mse_hip_deg2_at_reference_dt']:.2f}, knee "
                  f"{p['mse_knee_deg2']:.2f} / {p['mse_knee_deg2_at_reference_dt']:.2f} deg^2 (1 ms / 0.1 ms)")
        pw = [p["wall_s"] for p in prof]
        ok = sum(max(p["mse_hip_deg2"], p["mse_knee_deg2"], p["mse_hip_deg2_at_reference_dt"] or 99,
                     p["mse_knee_deg2_at_reference_dt"] or 99) < 7.5 for p in prof)
        gen0 = sum(p["generations"] == [0, 0] for p in prof)
        print(f"profile wall: median {statistics.median(pw):.2f} s, max {max(pw):.2f} s, "
              f"{sum(w <= 10.0 for w in pw)}/{len(pw)} <= 10 s; both MSEs < 7.5 at both steps {ok}/{len(prof)}; "
              f"met at generation 0 in both stages {gen0}/{len(prof)}")
    abl = None
    if args.ablation:
        abl = ablation_no_reset(net)
        print("\nA11 ablation, frequency stage, seed 0: converged (generations, onset frequency error)")
        for a in abl:
            w, n = a["with_reset"], a["no_reset"]
            fe = "-" if n["frequency_error"] is None else f"{n['frequency_error']:.1%}"
            print(f"{a['target_hz']:5.2f} Hz: with {w['converged']!s:5} ({w['generations']:2})  "
                  f"without {n['converged']!s:5} ({n['generations']:2}, best {n['fitness']:.2g} s^2, f off by {fe})")
        print(f"converged: with reset {sum(a['with_reset']['converged'] for a in abl)}/13, "
              f"without {sum(a['no_reset']['converged'] for a in abl)}/13")
    if args.json:
        for r in rows:
            r.pop("genes_seed0")
            r.pop("genes")
        print(json.dumps({"simulation": sim, "stages": rows, "dt_spread": spread, "profiles": prof,
                          "ablation_no_reset": abl}))


if __name__ == "__main__":
    main()
