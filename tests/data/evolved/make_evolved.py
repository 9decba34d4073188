"""Evolves the parameter files beside this file, one `redbot-hil evolve` per entry of TARGETS (the exact
commands: `python tests/data/evolved/make_evolved.py --list`); tests/test_reference_ifa.py re-simulates them with an
independent integrator and, marked integration, checks that a fresh evolve of each gives the same file.

    .venv/bin/python tests/data/evolved/make_evolved.py [--list] [NAME ...]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
GAITS = "tests/data/gaits"
# name: (frequency Hz, phase deg, seed, profile or None); spread over 0.5-3.5 Hz and 15-90 deg, the issue's
# drifting targets (1.3 Hz / 90 deg seed 7, 3.2 Hz / 90 deg seed 3, 0.7 Hz / 20 deg seed 3) among them
TARGETS = {
    "0p5hz_15deg_s0": (0.5, 15, 0, None),
    "0p7hz_20deg_s3": (0.7, 20, 3, None),
    "1hz_30deg_s1": (1.0, 30, 1, None),
    "1hz_75deg_s1": (1.0, 75, 1, None),
    "1p3hz_90deg_s7": (1.3, 90, 7, None),
    "1p75hz_45deg_s2": (1.75, 45, 2, None),
    "2p25hz_60deg_s4": (2.25, 60, 4, None),
    "2p75hz_75deg_s0": (2.75, 75, 0, None),
    "3p2hz_90deg_s3": (3.2, 90, 3, None),
    "3p5hz_15deg_s1": (3.5, 15, 1, None),
    "1hz_45deg_s0_human": (1.0, 45, 0, "human"),
    "2p5hz_45deg_s1_human": (2.5, 45, 1, "human"),
    "1hz_45deg_s2_human_warped": (1.0, 45, 2, f"{GAITS}/human_warped.csv"),
    "1p5hz_30deg_s1_flat_knee_stance": (1.5, 30, 1, f"{GAITS}/flat_knee_stance.csv"),
    "2p5hz_60deg_s0_square_knee_swing": (2.5, 60, 0, f"{GAITS}/square_knee_swing.csv"),
}


def command(name: str, out: Path | None = None) -> list[str]:
    f, ph, seed, prof = TARGETS[name]
    cmd = ["redbot-hil", "evolve", "--freq", f"{f:g}", "--phase", f"{ph:g}", "--seed", str(seed)]
    if prof:
        cmd += ["--profile", prof]
    return cmd + ["--out", str(out if out is not None else f"tests/data/evolved/{name}.json"), "--json"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="print the commands only")
    ap.add_argument("names", nargs="*", help="only these entries")
    args = ap.parse_args()
    root = HERE.parents[2]
    for name in args.names or TARGETS:
        cmd = command(name)
        print(" ".join(cmd), flush=True)
        if not args.list:
            exe = str(Path(sys.executable).with_name("redbot-hil"))
            subprocess.run([exe, *cmd[1:]], cwd=root, check=True, stdout=subprocess.DEVNULL)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
