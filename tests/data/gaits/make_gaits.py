"""Writes the gait curves beside this file (python tests/data/gaits/make_gaits.py): test profiles of other
shapes than the bundled human curve, for the reference re-simulation of evolved networks (tests/test_reference_ifa.py).

    human_warped.csv      the human curve with other amplitudes (hip x 1.3, knee x 0.75) and peak timings
                          (time-warped so the knee's swing peak moves from 74 % to 64 % of the cycle)
    flat_knee_stance.csv  human hip; knee flat at 3 deg through stance (0-55 %), one smooth swing peak of 60 deg
    square_knee_swing.csv sinusoidal hip (10..45 deg); knee 0 deg, then a square-ish swing of 55 deg (60-88 %)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
HUMAN = HERE.parents[2] / "controller" / "data" / "human_gait_sagittal.csv"


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def write(name: str, pct: np.ndarray, hip: np.ndarray, knee: np.ndarray) -> None:
    lines = ["gait_cycle_percent,hip_flexion_deg,knee_flexion_deg"]
    lines += [f"{p:g},{h:.4f},{k:.4f}" for p, h, k in zip(pct, hip, knee)]
    (HERE / name).write_text("\n".join(lines) + "\n")


def main() -> None:
    d = np.genfromtxt(HUMAN, delimiter=",", names=True)
    pct, hip, knee = d["gait_cycle_percent"], d["hip_flexion_deg"], d["knee_flexion_deg"]
    # time warp: a piecewise-linear map of the cycle that takes 74 % to 64 % (0 and 100 % fixed)
    src = np.interp(pct, [0.0, 64.0, 100.0], [0.0, 74.0, 100.0])
    hw = np.interp(src, pct, hip)
    kw = np.interp(src, pct, knee)
    write("human_warped.csv", pct, hw.mean() + 1.3 * (hw - hw.mean()), kw.min() + 0.75 * (kw - kw.min()))
    x = pct / 100.0
    flat = 3.0 + 57.0 * np.exp(-0.5 * ((x - 0.75) / 0.075) ** 2) * (x > 0.55)
    flat = np.where(x > 0.55, np.maximum(flat, 3.0), 3.0)
    write("flat_knee_stance.csv", pct, hip, flat)
    square = 55.0 * smoothstep((x - 0.60) / 0.04) * (1.0 - smoothstep((x - 0.84) / 0.04))
    write("square_knee_swing.csv", pct, 27.5 + 17.5 * np.cos(2 * np.pi * (x - 0.85)), square)


if __name__ == "__main__":
    main()
