"""Third-party checks of SpikingCPG.fmu and RedBotPlant.fmu: fmutool -check (fmu-manipulation-toolbox),
OSP libcosim (libcosimpy, FMI 2.0) and Vico (ecospy, FMI 2.0 and 3.0) import and run each FMU, and the closed
loop SpikingCPG -> RedBotPlant in libcosim and Vico walks as far as our own lock-step run. The SSP of the closed
loop (`redbot-hil fmu build --ssp`), run from the SSP file alone by ecospy (FMI 2.0, 3.0) and libcosimpy (FMI 2.0),
walks within 0.5 % of the lock-step figure.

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
    return {"time_s": ex.status().current_time * 1e-9, **_libcosim_read(ex, obs, spec["read"])}


def _libcosim_read(ex, obs, keys: list[str]) -> dict:
    """The last values of "instance::variable" keys from a libcosim execution's last-value observer."""
    from libcosimpy.CosimEnums import CosimVariableType

    out = {}
    for key in keys:
        inst, name = key.split("::")
        idx = ex.slave_index_from_instance_name(inst)
        ref, vtype = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(idx)}[name]
        if vtype == CosimVariableType.INTEGER.value:
            out[key] = obs.last_integer_values(idx, [ref])[0]
        else:
            out[key] = obs.last_real_values(idx, [ref])[0]
    return out


def _ssp_experiment(path: str) -> dict:
    """What the SSP itself says: its stop time, fixed step (the OSP annotation) and parameter set's name."""
    import xml.etree.ElementTree as ET
    import zipfile

    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        binding = root.find(".//ssd:ParameterBinding", ns).get("source")
        set_name = ET.fromstring(z.read(binding)).get("name")
    return {"stop_s": float(root.find("ssd:DefaultExperiment", ns).get("stopTime")),
            "step_s": float(root.find(".//osp:FixedStepAlgorithm", ns).get("baseStepSize")), "parameter_set": set_name}


def _ecos_ssp(spec: dict) -> dict:
    """Vico's ecos runs the SSP file: its step, stop time and parameter set, nothing else."""
    from ecospy import EcosSimulation

    ex = _ssp_experiment(spec["ssp"])
    with EcosSimulation(ssp_path=spec["ssp"], step_size=ex["step_s"]) as sim:
        sim.init(parameter_set=ex["parameter_set"])
        sim.step(int(round(ex["stop_s"] / ex["step_s"])))
        out = {"time_s": sim.get_time(), **{k: sim.get_real(k) for k in spec["read"]}}
        sim.terminate()
    return out


def _libcosim_ssp(spec: dict) -> dict:
    """OSP libcosim runs the SSP file: its fixed-step annotation and (libcosim's default) its first parameter set."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    stop_ns = int(round(_ssp_experiment(spec["ssp"])["stop_s"] * 1e9))
    ex = CosimExecution.from_ssp_file(spec["ssp"])
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    if not ex.simulate_until(target_time=stop_ns):
        raise RuntimeError(f"libcosim simulate_until failed: {ex.status()}")
    return {"time_s": ex.status().current_time * 1e-9, **_libcosim_read(ex, obs, spec["read"])}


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


MASTERS = {"libcosim": _libcosim, "ecos": _ecos, "libcosim_ssp": _libcosim_ssp, "ecos_ssp": _ecos_ssp}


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
    return run_child({"master": master, "fmus": {k: str(v) for k, v in fmus.items()}, "seconds": seconds,
                      "step_s": STEP_S, "read": read, "connect": [list(c) for c in connect]})


def run_child(spec: dict) -> tuple[dict, str]:
    """Run spec's master (MASTERS) in a child process; returns (values read, the child's stderr)."""
    master = spec["master"]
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


# ----------------------------------------------------------------------------- the SSP of the closed loop

SSP_TOLERANCE = 0.005    # the bound: within 0.5 % of the lock-step distance


@pytest.fixture(scope="module")
def ssp_files(tmp_path_factory) -> dict[int, Path]:
    """{2: path, 3: path} of RedBotLoop.ssp from `redbot-hil fmu build --ssp`."""
    out = tmp_path_factory.mktemp("ssp")
    proc = subprocess.run([sys.executable, "-m", "redbot_hil", "fmu", "build", "--ssp", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    return {f["fmi_version"]: Path(f["path"]) for f in report["fmus"] if f["name"] == "RedBotLoop.ssp"}


def test_fmu_build_ssp_writes_an_ssp_1_0_of_the_closed_loop(ssp_files):
    import xml.etree.ElementTree as ET
    import zipfile

    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    for version, path in ssp_files.items():
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            root = ET.fromstring(z.read("SystemStructure.ssd"))
            for fmu in ("SpikingCPG.fmu", "RedBotPlant.fmu"):      # the FMUs built beside it, byte for byte
                assert z.read(f"resources/{fmu}") == (path.parent / fmu).read_bytes()
            cpg_set = ET.fromstring(z.read("resources/cpg.ssv"))
        assert {"SystemStructure.ssd", "resources/cpg.ssv", "resources/plant.ssv"} <= names
        assert root.get("version") == "1.0"
        links = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                 for c in root.iter(f"{{{ns['ssd']}}}Connection")}
        assert links == {("cpg", f"servo.{s}.pulse_us", "plant", f"{s}_pulse_us") for s in SERVOS}, version
        lead = cpg_set.find(".//ssv:Parameter[@name='lead_s']/ssv:Real", ns)
        assert cpg_set.get("name") == "lockstep" and float(lead.get("value")) == STEP_S


def _ssp_distance(master: str, path: Path, reference_m: float) -> float:
    got, _ = run_child({"master": master, "ssp": str(path), "read": ["plant::x_m", "plant::torso_height_m"]})
    x = got["plant::x_m"]
    print(f"{master} {path.parent.name}: x at {got['time_s']:.3f} s = {x:.4f} m; lock-step run: {reference_m:.3f} m")
    assert math.isclose(got["time_s"], LOOP_S, abs_tol=1e-6)
    assert reference_m > 1.0 and got["plant::torso_height_m"] > 0.08
    return abs(x - reference_m) / reference_m


@pytest.mark.parametrize("version", [2, 3])
def test_ecospy_runs_the_ssp_alone_within_half_a_percent_of_lockstep(ssp_files, lockstep_distance_m, version):
    _package("ecospy", "ecospy")
    assert _ssp_distance("ecos_ssp", ssp_files[version], lockstep_distance_m) <= SSP_TOLERANCE


def test_libcosimpy_runs_the_ssp_alone_within_half_a_percent_of_lockstep(ssp_files, lockstep_distance_m):
    """FMI 2.0 only: libcosim 0.0.6 crashes on FMI 3.0 FMUs."""
    _package("libcosimpy", "libcosimpy.CosimExecution")
    assert _ssp_distance("libcosim_ssp", ssp_files[2], lockstep_distance_m) <= SSP_TOLERANCE


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv))
