"""Third-party checks of SpikingCPG.fmu and RedBotPlant.fmu: fmutool -check (fmu-manipulation-toolbox),
OSP libcosim (libcosimpy, FMI 2.0) and Vico (ecospy, FMI 2.0 and 3.0) import and run each FMU, and the closed
loop SpikingCPG -> RedBotPlant in libcosim and Vico walks as far as our own lock-step run.

Each master runs in a child process (this file run as a script), so a crash inside a master's native library
fails one test instead of killing the session; the child is waited for (or killed on timeout) by
subprocess.run. A master that does not install or load here skips, naming the package, its version and why.
"""
from __future__ import annotations

import functools
import importlib.metadata
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

SERVOS = ("left_hip", "right_hip", "left_knee", "right_knee")
STEP_S = 0.02                 # one command period (the controller's 50 Hz commands)
RUN_S = 5.0
LOOP_S = 10.0
CHILD_TIMEOUT_S = 180


# ----------------------------------------------------------------------------- masters (run in the child)

def _libcosim(spec: dict) -> dict:
    """Run spec's FMUs in libcosim with a fixed step; returns the last values of spec['read'] and the time."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(step_size=int(round(spec["step_s"] * 1e9)))
    idx, var = {}, {}
    for name, path in spec["fmus"].items():
        idx[name] = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=path, instance_name=name))
        if idx[name] < 0:
            raise RuntimeError(f"libcosim could not load {path}")
        var[name] = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(idx[name])}
    for src, dst in spec.get("connect", []):
        (si, sv), (di, dv) = src.split("::"), dst.split("::")
        if ex.connect_real_variables(idx[si], var[si][sv][0], idx[di], var[di][dv][0]) != 0:
            raise RuntimeError(f"libcosim refused the connection {src} -> {dst}")
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    if not ex.simulate_until(target_time=int(round(spec["seconds"] * 1e9))):
        raise RuntimeError(f"libcosim simulate_until failed: {ex.status()}")
    out = {"time_s": ex.status().current_time * 1e-9}
    for key in spec["read"]:
        inst, name = key.split("::")
        ref, vtype = var[inst][name]
        if vtype == CosimVariableType.INTEGER.value:
            out[key] = obs.last_integer_values(idx[inst], [ref])[0]
        else:
            out[key] = obs.last_real_values(idx[inst], [ref])[0]
    return out


def _ecos(spec: dict) -> dict:
    """The same in Vico's ecos (ecospy)."""
    from ecospy import EcosSimulation, EcosSimulationStructure

    n_steps = int(round(spec["seconds"] / spec["step_s"]))
    with EcosSimulationStructure() as ss:
        for name, path in spec["fmus"].items():
            ss.add_model(name, path)
        for src, dst in spec.get("connect", []):
            ss.make_real_connection(src, dst)
        with EcosSimulation(structure=ss, step_size=spec["step_s"]) as sim:
            sim.init()
            sim.step(n_steps)
            out = {"time_s": sim.get_time()}
            for key in spec["read"]:
                out[key] = sim.get_integer(key) if key.endswith("_count") else sim.get_real(key)
            sim.terminate()
    return out


MASTERS = {"libcosim": _libcosim, "ecos": _ecos}


def _child_main(argv: list[str]) -> int:
    spec = json.loads(argv[1])
    out = MASTERS[spec["master"]](spec)
    print("RESULT " + json.dumps(out), flush=True)
    return 0


# ----------------------------------------------------------------------------- test side

@functools.lru_cache(maxsize=None)
def _missing(dist: str, module: str) -> str | None:
    """Why a master package cannot be used here (package, version, reason), or None if it imports."""
    try:
        version = importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return f"{dist} is not installed (pip install '{dist}'; it is in the 'test' extra)"
    proc = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return (f"{dist} {version} is installed but 'import {module}' fails here: {last}"
                + (" (Debian package libtbb12 provides libtbb.so.12)" if "libtbb" in last else ""))
    return None


def _package(dist: str, module: str) -> None:
    """Skip, naming package, version and why, unless the master package imports in a child process."""
    why = _missing(dist, module)
    if why:
        pytest.skip(why)


def run_master(master: str, fmus: dict[str, Path], seconds: float, read: list[str], connect=()) -> tuple[dict, str]:
    """Run one master in a child process; returns (values read, the child's stderr)."""
    spec = {"master": master, "fmus": {k: str(v) for k, v in fmus.items()}, "seconds": seconds, "step_s": STEP_S,
            "read": read, "connect": [list(c) for c in connect]}
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    proc = subprocess.run([sys.executable, __file__, json.dumps(spec)], capture_output=True, text=True,
                          timeout=CHILD_TIMEOUT_S, env=env)
    assert proc.returncode == 0, f"{master} child exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert line, f"{master} child printed no result:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
    return json.loads(line[-1][len("RESULT "):]), proc.stderr


@pytest.fixture(scope="session")
def fmus(cpg_fmus, plant_fmu_builder):
    """{("cpg"|"plant", 2|3): path}, the session's builds (tests/conftest.py)."""
    return {**{("cpg", v): cpg_fmus[v] for v in (2, 3)}, **{("plant", v): plant_fmu_builder(v) for v in (2, 3)}}


@pytest.fixture(scope="session")
def lockstep_distance_m():
    """Forward distance at 10 s of our own lock-step closed loop (three processes over Zenoh)."""
    exe = shutil.which("redbot-hil") or str(Path(sys.executable).with_name("redbot-hil"))
    proc = subprocess.run([exe, "run", "--mode", "lockstep", "--seconds", str(LOOP_S), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert report["fell"] is False
    return float(report["distance_m"])


@functools.lru_cache(maxsize=None)
def _fmpy_reference(path: Path, names: tuple[str, ...], seconds: float = RUN_S) -> dict:
    """The last values of `names` when fmpy runs the FMU alone with the same step."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(path), stop_time=seconds, output_interval=STEP_S, step_size=STEP_S, output=list(names))
    return {n: float(res[n][-1]) for n in names}


FMU_IDS = [("cpg", 2), ("cpg", 3), ("plant", 2), ("plant", 3)]


@pytest.mark.parametrize("kind,version", FMU_IDS, ids=[f"{k}-fmi{v}" for k, v in FMU_IDS])
def test_fmutool_check_passes(fmus, kind, version):
    _package("fmu-manipulation-toolbox", "fmu_manipulation_toolbox")
    exe = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    proc = subprocess.run([exe, "-input", str(fmus[kind, version]), "-check"], capture_output=True, text=True,
                          timeout=120)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    errors = [ln for ln in text.splitlines() if ln.startswith(("ERROR", "CRITICAL"))]
    assert not errors, text
    assert f"This FMU seems to be compliant with FMI-{version}.0" in text, text
    assert f"No semantic error against the FMI-{version} standard" in text, text


CPG_READ = ["servo.left_hip.pulse_us", "servo.right_knee.pulse_us", "neuron.cpg1.spike_count",
            "neuron.cpg4.spike_count"]
PLANT_READ = ["x_m", "torso_height_m", "left_hip_angle_rad"]


def _check_alone(master: str, fmus, kind: str, version: int):
    names = CPG_READ if kind == "cpg" else PLANT_READ
    got, err = run_master(master, {kind: fmus[kind, version]}, RUN_S, [f"{kind}::{n}" for n in names])
    assert math.isclose(got["time_s"], RUN_S, abs_tol=1e-6)
    ref = _fmpy_reference(fmus[kind, version], tuple(names))
    for n in names:                   # the same binary, the same steps: the same values as through fmpy
        assert got[f"{kind}::{n}"] == pytest.approx(ref[n], abs=1e-9), n
    if kind == "cpg":
        assert got["cpg::neuron.cpg1.spike_count"] > 100
    return err


@pytest.mark.parametrize("kind", ["cpg", "plant"])
def test_libcosimpy_imports_and_runs_each_fmu(fmus, kind):
    _package("libcosimpy", "libcosimpy.CosimExecution")
    err = _check_alone("libcosim", fmus, kind, 2)
    assert "[error]" not in err, err[-3000:]       # FMI Library found nothing to complain about


@pytest.mark.parametrize("kind,version", FMU_IDS, ids=[f"{k}-fmi{v}" for k, v in FMU_IDS])
def test_ecospy_imports_and_runs_each_fmu(fmus, kind, version):
    _package("ecospy", "ecospy")
    _check_alone("ecos", fmus, kind, version)


LOOP = [(f"cpg::servo.{s}.pulse_us", f"plant::{s}_pulse_us") for s in SERVOS]


def _closed_loop(master, fmus, version, reference_m):
    got, _ = run_master(master, {"cpg": fmus["cpg", version], "plant": fmus["plant", version]}, LOOP_S,
                        ["plant::x_m", "plant::torso_height_m"], connect=LOOP)
    x = got["plant::x_m"]
    print(f"{master} FMI {version}: x at {LOOP_S:g} s = {x:.3f} m; lock-step run: {reference_m:.3f} m")
    assert reference_m > 1.0                        # our own loop walks
    assert abs(x - reference_m) <= 0.10 * reference_m
    assert got["plant::torso_height_m"] > 0.08      # not fallen (supervisor's fall height)


def test_closed_loop_in_libcosimpy_walks_like_lockstep(fmus, lockstep_distance_m):
    _package("libcosimpy", "libcosimpy.CosimExecution")
    _closed_loop("libcosim", fmus, 2, lockstep_distance_m)


@pytest.mark.parametrize("version", [2, 3])
def test_closed_loop_in_ecospy_walks_like_lockstep(fmus, lockstep_distance_m, version):
    _package("ecospy", "ecospy")
    _closed_loop("ecos", fmus, version, lockstep_distance_m)


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv))
