"""FMU plant step rate through fmpy vs the native MuJoCo plant, same run, same pulse sequence (target >= 0.5x).

Builds RedBotPlant.fmu (FMI 2 and 3) into a temp dir, then for each plant: apply a gait command and advance one
command period, or one physics step (the plant process's real-time loop advances 1 ms per call), and reports
physics steps per second (median of --repeats timed runs) and the FMU/native ratio. Also the raw fmpy path
(simulate_fmu, held inputs) for reference. Prints figures; asserts nothing.

    .venv/bin/python bench/bench_fmu_plant.py              # ~20 s
    .venv/bin/python bench/bench_fmu_plant.py --seconds 2 --repeats 3
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def gait(k: int, dt_s: float) -> np.ndarray:
    ph = 2 * math.pi * 1.5 * k * dt_s
    hip, knee = 200 * math.sin(ph), 300 + 250 * math.sin(ph - 1.2)
    return np.array([1500 + hip, 1500 - hip, 1500 + knee, 1500 + 550 - knee])


def steps_per_s(plant, seconds: float, period_s: float, repeats: int) -> float:
    """Median physics steps per wall second over `repeats` runs of `seconds` plant time."""
    n_cmd = round(seconds / period_s)
    steps = round(period_s / plant.physics_dt_s) * n_cmd
    rates = []
    for _ in range(repeats):
        plant.reset()
        t0 = time.perf_counter()
        for k in range(n_cmd):
            plant.apply_pulses(gait(k, period_s))
            plant.advance(period_s)
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="plant seconds per timed run (default 5)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per case; the median is reported (default 5)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()

    from fmpy import simulate_fmu

    from fmu.plant.build import build_plant_fmu
    from plant.fmu_plant import FmuPlant
    from plant.mujoco_plant import MujocoPlant

    out: dict = {"seconds": args.seconds, "repeats": args.repeats, "cases": []}
    with tempfile.TemporaryDirectory(prefix="bench-fmu-") as tmp:
        fmus = {v: build_plant_fmu(Path(tmp) / f"fmi{v}", v) for v in (2, 3)}
        native = MujocoPlant()
        for period_s, label in ((0.02, "command period 20 ms"), (0.001, "physics step 1 ms (real-time loop)")):
            secs = args.seconds if period_s >= 0.02 else args.seconds / 5
            base = steps_per_s(native, secs, period_s, args.repeats)
            row = {"advance": label, "native_steps_per_s": base}
            for v, path in fmus.items():
                fp = FmuPlant(path)
                try:
                    rate = steps_per_s(fp, secs, period_s, args.repeats)
                finally:
                    fp.close()
                row[f"fmi{v}_steps_per_s"] = rate
                row[f"fmi{v}_ratio"] = rate / base
            out["cases"].append(row)
        for v, path in fmus.items():
            t0 = time.perf_counter()
            simulate_fmu(str(path), stop_time=args.seconds, step_size=0.02, output_interval=0.02, output=["x_m"])
            out[f"simulate_fmu_fmi{v}_steps_per_s"] = round(args.seconds / 0.001) / (time.perf_counter() - t0)

    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"RedBotPlant.fmu through fmpy (FmuPlant) vs MujocoPlant, boom five-link, physics step 1 ms, "
          f"{args.seconds:g} s plant time, median of {args.repeats}")
    for row in out["cases"]:
        print(f"  advance by {row['advance']}:")
        print(f"    native MujocoPlant   {row['native_steps_per_s']:>10.0f} steps/s")
        for v in (2, 3):
            print(f"    FmuPlant FMI {v}.0     {row[f'fmi{v}_steps_per_s']:>10.0f} steps/s   "
                  f"ratio {row[f'fmi{v}_ratio']:.2f}x (target >= 0.5x)")
    for v in (2, 3):
        print(f"  fmpy.simulate_fmu FMI {v}.0 (held inputs, 20 ms steps, incl. setup): "
              f"{out[f'simulate_fmu_fmi{v}_steps_per_s']:.0f} steps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
