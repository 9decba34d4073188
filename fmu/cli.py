"""`redbot-hil fmu build [--out DIR] [--params FILE] [--config FILE] [--fmi 2|3] [--ssp] [--json]`.

Builds RedBotPlant.fmu (fmu/plant/) and, when fmu/cpg/ provides `build_cpg_fmu`, SpikingCPG.fmu, with the system
gcc, into DIR/fmi2/ and DIR/fmi3/ (both versions unless --fmi says one). After each build it checks the archive:
fmpy's validation of modelDescription.xml and that every shared library the binary needs is inside the FMU or the
C runtime (so it loads without Python, MuJoCo or this repo). --ssp also writes DIR/fmi<v>/RedBotLoop.ssp, the SSP
1.0 file of the closed loop (fmu/ssp.py). Prints one line per file, or with --json one object
{"ok": bool, "fmus": [{"name", "fmi_version", "path", "bytes", "problems", "unresolved", "ok"}]} (the SSP files are
entries too). Exit code 0 when every file was built and passed its checks, 1 when one failed, 2 for bad arguments.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
from pathlib import Path

from common.errors import UsageError

DEFAULT_OUT = "build/fmu"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `fmu` subcommand (with its `build` action)."""
    p = sub.add_parser("fmu", help="build the co-simulation FMUs (RedBotPlant, SpikingCPG)",
                       description="FMU export: RedBotPlant.fmu and SpikingCPG.fmu for FMI 2.0 / 3.0 co-simulation.")
    actions = p.add_subparsers(dest="fmu_action", required=True, metavar="ACTION")
    b = actions.add_parser("build", help="build the FMUs with the system C compiler and check them",
                           description="Build the FMUs with gcc and check them (fmpy validation, bundled libraries).")
    b.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT}); "
                   "FMUs go to DIR/fmi2/ and DIR/fmi3/")
    b.add_argument("--params", metavar="FILE", help="CPG parameter file for SpikingCPG.fmu (default: the bundled gait)")
    b.add_argument("--config", metavar="FILE", help="config TOML whose servo calibration and plant settings become "
                   "the plant FMU's start values (default: the default config)")
    b.add_argument("--fmi", choices=("2", "3"), help="FMI version to build (default: both)")
    b.add_argument("--ssp", action="store_true", help="also write DIR/fmi<v>/RedBotLoop.ssp: the closed loop "
                   "SpikingCPG -> RedBotPlant as an SSP 1.0 file (both FMUs inside, a lock-step parameter set)")
    b.add_argument("--json", action="store_true", help="print paths and checks as one JSON object")
    b.set_defaults(func=run_build)




def cpg_builder():
    """fmu.cpg.build.build_cpg_fmu if fmu/cpg/ provides it, else None."""
    if importlib.util.find_spec("fmu.cpg") is None or importlib.util.find_spec("fmu.cpg.build") is None:
        return None
    return getattr(importlib.import_module("fmu.cpg.build"), "build_cpg_fmu", None)


def check_fmu(path: Path) -> dict:
    """The checks `fmu build` reports for one FMU."""
    from fmu.build import unresolved_libraries, validate

    problems = validate(path)
    unresolved = unresolved_libraries(path)
    return {"path": str(path), "bytes": path.stat().st_size, "problems": problems, "unresolved": unresolved,
            "ok": not problems and not unresolved}


def write_ssp(d: Path) -> Path:
    """DIR/fmi<v>/RedBotLoop.ssp from the two FMUs just built there."""
    from fmu.ssp import write_closed_loop_ssp

    return write_closed_loop_ssp(d / "SpikingCPG.fmu", d / "RedBotPlant.fmu", d / "RedBotLoop.ssp")


def check_ssp(path: Path) -> dict:
    """The SSP's entry: it was written (its FMUs were checked on their own)."""
    return {"path": str(path), "bytes": path.stat().st_size, "problems": [], "unresolved": [], "ok": True}


def run_build(args: argparse.Namespace) -> int:
    from common.config import load_config
    from fmu.build import BuildError
    from fmu.plant.build import build_plant_fmu

    if args.params is not None and not Path(args.params).is_file():
        raise UsageError(f"--params {args.params!r}: no such file")
    if args.config is not None and not Path(args.config).is_file():
        raise UsageError(f"--config {args.config!r}: no such file")
    config = load_config(args.config) if args.config else None
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out {args.out!r}: {e.strerror or e}") from None
    versions = (int(args.fmi),) if args.fmi else (2, 3)
    build_cpg = cpg_builder()
    if args.ssp and build_cpg is None:
        raise UsageError("--ssp: needs SpikingCPG.fmu, and fmu/cpg/build.py with build_cpg_fmu is not present")
    jobs = []
    for v in versions:
        d = out / f"fmi{v}"
        jobs.append(("RedBotPlant", v, lambda v=v, d=d: build_plant_fmu(d, v, config), check_fmu))
        if build_cpg is not None:
            jobs.append(("SpikingCPG", v, lambda v=v, d=d: build_cpg(args.params, fmi_version=v, out_dir=d), check_fmu))
        if args.ssp:
            jobs.append(("RedBotLoop.ssp", v, lambda d=d: write_ssp(d), check_ssp))
    results = []
    for name, v, build, check in jobs:
        entry = {"name": name, "fmi_version": v}
        try:
            entry.update(check(Path(build())))
        except (BuildError, ValueError, OSError) as e:
            entry.update({"path": None, "problems": [f"build failed: {e}"], "unresolved": [], "ok": False})
        results.append(entry)
        if not args.json:
            status = "ok" if entry["ok"] else "FAILED: " + "; ".join(entry["problems"] + entry["unresolved"])
            print(f"{name} FMI {v}.0: {entry['path']} ({status})", file=sys.stdout if entry["ok"] else sys.stderr)
    ok = all(r["ok"] for r in results)
    if args.json:
        print(json.dumps({"ok": ok, "cpg_built": build_cpg is not None, "fmus": results}, indent=2))
    elif build_cpg is None:
        print("SpikingCPG: not built (fmu/cpg/build.py with build_cpg_fmu not present)")
    return 0 if ok else 1
