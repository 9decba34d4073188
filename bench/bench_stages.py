"""Times the staged evolution and the raw population simulation; prints figures and ratios.

    .venv/bin/python bench/bench_stages.py [--seeds N] [--ablation] [--json]

* raw population simulation: 200 networks of the frequency sub-network over the 1 Hz scoring window,
  numba path vs the pure-NumPy path (baseline measured in the same run);
* frequency + gait stage wall time for each of the 13 seed A targets (target: <= 1 s together);
* generations per target over N GA seeds (seed A: frequency within 3, gait within 2);
* dt = 1 ms (GA) against the 0.1 ms reference for evolved networks: frequency, phase, spike counts;
* --ablation: claim A11, the frequency stage without the adaptation reset.
The brian2 comparison is bench/bench_ifa_brian2.py.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from controller.spiking import ifa
from controller.spiking.network import Network, load_topology
from controller.spiking.stages import SWEEP_FREQS_HZ, StagedEvolution, window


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
    _, dur = window(1.0)
    ifa.simulate(pop, dur)  # compile / load the cache
    t_numba = best_of(lambda: ifa.simulate(pop, dur))
    t_numpy = best_of(lambda: ifa.simulate(pop, dur, backend="numpy"), repeats=1)
    steps = 200 * 2 * round(dur / ifa.DEFAULTS.dt_s)
    return {"networks": 200, "neurons": 2, "duration_s": dur, "numba_s": t_numba, "numpy_s": t_numpy,
            "speedup_vs_numpy": t_numpy / t_numba, "ns_per_neuron_step": t_numba / steps * 1e9}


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
            per_seed.append((r1, r2, wall, g))
        rows.append({"target_hz": f,
                     "frequency_generations": [p[0].generations for p in per_seed],
                     "frequency_converged": [p[0].converged for p in per_seed],
                     "gait_generations": [p[1].generations for p in per_seed],
                     "gait_converged": [p[1].converged for p in per_seed],
                     "wall_s": [p[2] for p in per_seed], "genes_seed0": per_seed[0][3],
                     "genes": [p[3] for p in per_seed]})
    return rows


def dt_spread(net: Network, rows: list[dict]) -> dict:
    """Every evolved network re-measured at 0.1 ms: worst and median frequency and phase change."""
    df, dp = [], []
    for r in rows:
        for g in r["genes"]:
            m1 = StagedEvolution(net, r["target_hz"], 45.0).measure(g)[0]
            m2 = StagedEvolution(net, r["target_hz"], 45.0, dt_s=1e-4).measure(g)[0]
            if m1["hc"].oscillates and m2["hc"].oscillates:
                df.append(abs(m2["hc"].frequency_hz / m1["hc"].frequency_hz - 1.0))
                dp.append(abs(m2["phase_deg"] - m1["phase_deg"]))
            else:
                df.append(float("inf"))
                dp.append(float("inf"))
    return {"n": len(df), "freq_rel_median": statistics.median(df), "freq_rel_max": max(df),
            "freq_rel_over_2pct": sum(x > 0.02 for x in df), "phase_median_deg": statistics.median(dp),
            "phase_max_deg": max(dp)}


def dt_check(net: Network, rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        f = r["target_hz"]
        if f not in (0.5, 1.0, 2.0, 3.5):
            continue
        vals = {}
        for dt in (1e-3, 1e-4):
            ev = StagedEvolution(net, f, 45.0, dt_s=dt)
            m = ev.measure(r["genes_seed0"])[0]
            sp, names = ev.simulate(r["genes_seed0"][None], ["cpg1", "cpg2"])
            vals[dt] = (m["hc"].frequency_hz if m["hc"].oscillates else float("nan"), m["phase_deg"],
                        int(sp.counts[0, 0]), m["frequency_fitness"], m["gait_fitness"])
        out.append({"target_hz": f, "freq_1ms": vals[1e-3][0], "freq_0.1ms": vals[1e-4][0],
                    "phase_1ms": vals[1e-3][1], "phase_0.1ms": vals[1e-4][1],
                    "cpg1_spikes_1ms": vals[1e-3][2], "cpg1_spikes_0.1ms": vals[1e-4][2],
                    "freq_fitness_0.1ms": vals[1e-4][3], "gait_fitness_0.1ms": vals[1e-4][4]})
    return out


def ablation_no_reset(net: Network) -> list[dict]:
    """Claim A11: the frequency stage with the adaptation reset disabled (t_reset = 1000 s)."""
    rows = []
    for f in SWEEP_FREQS_HZ:
        out = {"target_hz": f}
        for label, t_reset in (("with_reset", None), ("no_reset", 1000.0)):
            ev = StagedEvolution(net, f, 45.0, seed=0)
            if t_reset is not None:
                ev.t_reset_s = t_reset
            _, r = ev.run_frequency(net.default_genes)
            out[label] = {"converged": r.converged, "generations": r.generations, "fitness": r.fitness}
        rows.append(out)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1, help="GA seeds per target (seed A claim A2 uses 5)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--ablation", action="store_true", help="also run the no-adaptation-reset ablation (A11)")
    args = ap.parse_args()
    net = Network(load_topology("redbot"))
    sim = bench_simulation(net)
    print(f"population simulation, 200 networks x 2 neurons x {sim['duration_s']:.1f} s at 1 ms: "
          f"numba {sim['numba_s'] * 1e3:.1f} ms, numpy {sim['numpy_s'] * 1e3:.0f} ms, "
          f"ratio {sim['speedup_vs_numpy']:.0f}x ({sim['ns_per_neuron_step']:.0f} ns per neuron-step)")
    rows = bench_stages(net, args.seeds)
    print(f"\nfrequency + gait stages, phase 45 deg, {args.seeds} seed(s); target <= 1 s wall per target")
    print(" f_Hz  freq_gens        gait_gens        wall_s (per seed)")
    for r in rows:
        print(f"{r['target_hz']:5.2f}  {str(r['frequency_generations']):<16} {str(r['gait_generations']):<16} "
              + " ".join(f"{w:.2f}" for w in r["wall_s"]))
    walls = [w for r in rows for w in r["wall_s"]]
    fg = [g for r in rows for g in r["frequency_generations"]]
    gg = [g for r in rows for g in r["gait_generations"]]
    conv_f = sum(c for r in rows for c in r["frequency_converged"])
    conv_g = sum(c for r in rows for c in r["gait_converged"])
    print(f"wall: median {statistics.median(walls):.2f} s, max {max(walls):.2f} s, "
          f"{sum(w <= 1.0 for w in walls)}/{len(walls)} runs <= 1 s")
    print(f"frequency generations: median {statistics.median(fg)}, max {max(fg)}; converged {conv_f}/{len(fg)}")
    print(f"gait generations: median {statistics.median(gg)}, max {max(gg)}; converged {conv_g}/{len(gg)}")
    dts = dt_check(net, rows)
    print("\ndt check: networks evolved at 1 ms, re-simulated at 0.1 ms")
    for d in dts:
        print(f"{d['target_hz']:4.2f} Hz: freq {d['freq_1ms']:.4f} vs {d['freq_0.1ms']:.4f} Hz, phase "
              f"{d['phase_1ms']:.2f} vs {d['phase_0.1ms']:.2f} deg, CPG1 spikes {d['cpg1_spikes_1ms']} vs "
              f"{d['cpg1_spikes_0.1ms']}")
    abl = None
    if args.ablation:
        abl = ablation_no_reset(net)
        print("\nA11 ablation, frequency stage, seed 0: converged (generations) with / without the g reset")
        for a in abl:
            w, n = a["with_reset"], a["no_reset"]
            print(f"{a['target_hz']:5.2f} Hz: with {w['converged']!s:5} ({w['generations']:2})  "
                  f"without {n['converged']!s:5} ({n['generations']:2}, best {n['fitness']:.2g})")
        print(f"converged: with reset {sum(a['with_reset']['converged'] for a in abl)}/13, "
              f"without {sum(a['no_reset']['converged'] for a in abl)}/13")
    spread = dt_spread(net, rows)
    print(f"all {spread['n']} evolved networks at 0.1 ms: frequency change median {spread['freq_rel_median']:.1%}, "
          f"max {spread['freq_rel_max']:.1%} ({spread['freq_rel_over_2pct']} over 2 %); phase change median "
          f"{spread['phase_median_deg']:.2f} deg, max {spread['phase_max_deg']:.2f} deg")
    if args.json:
        for r in rows:
            r.pop("genes_seed0")
            r.pop("genes")
        print(json.dumps({"simulation": sim, "stages": rows, "dt_check": dts, "dt_spread": spread,
                          "ablation_no_reset": abl}))


if __name__ == "__main__":
    main()
