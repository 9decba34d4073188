"""RedBotPlant.fmu in use: FmuPlant from a config, bad input (step size, NaN, out-of-range pulse, missing or broken
resources, calls out of FMI order) answered with an error status and a logged reason, a clean venv without mujoco,
repeated instantiate/reset/free without memory growth, and two instances that share no state. The FMU against the
MuJoCo plant it re-implements: tests/parity/test_plant_fmu_vs_mujoco.py.
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_slave import Slave
from parity.test_plant_fmu_vs_mujoco import gait

from common.config import load_config
from plant.fmu_plant import FmuError, FmuPlant, servo_params_for
from plant.mujoco_plant import servo_params_from_config

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

VR_PULSE0, VR_TORSO_HEIGHT, VR_PULSES_REJECTED, VR_INPUTS_REJECTED = 10, 140, 143, 144
VR_PHYSICS_DT, VR_ROOT, VR_MIN_US0 = 200, 201, 330


def test_fmu_plant_from_config_and_its_constants_match_the_native_ones(fmu2) -> None:
    cfg = load_config(overrides=['plant.kind="fmu"', f"plant.fmu_path={json.dumps(str(fmu2))}", "plant.pwm_hz=200.0",
                                 'plant.safe_state="hold"', "plant.physics_dt_s=0.002"])
    assert servo_params_for(cfg) == servo_params_from_config(cfg)
    fp = FmuPlant.from_config(cfg)
    try:
        assert fp.physics_dt_s == 0.002
        assert fp.state().servo_status == ("hold",) * 4
        with pytest.raises(ValueError, match="whole multiple"):
            fp.advance(0.003)
        with pytest.raises(ValueError, match="current time"):
            fp.apply_pulses(np.full(4, 1500.0), now_s=1.0)
    finally:
        fp.close()
    fp.close()  # twice is fine


@pytest.mark.parametrize("make, match", [
    (lambda d: d / "missing.fmu", "no such file"),
    (lambda d: (d / "x.fmu").write_text("not a zip") and d / "x.fmu", "not a zip"),
    (lambda d: _zip(d / "empty.fmu", {"readme.txt": b"x"}) and d / "empty.fmu", "modelDescription"),
])
def test_a_broken_fmu_path_is_one_clear_error(tmp_path, make, match) -> None:
    with pytest.raises(FmuError, match=match):
        FmuPlant(make(tmp_path))


def _zip(path: Path, files: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for k, v in files.items():
            zf.writestr(k, v)
    return path


# --- the plant process ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("spec", ["fmu:/nonexistent/RedBotPlant.fmu", "fmu:{bad}"])
def test_python_m_plant_with_a_broken_fmu_exits_2_with_one_line(spec, tmp_path) -> None:
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"garbage")
    proc = subprocess.run([sys.executable, "-m", "plant", "--plant", spec.format(bad=bad), "--seconds", "1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "fmu" in lines[0] and "Traceback" not in proc.stderr
    assert ("does not exist" in lines[0]) or ("not a zip" in lines[0])


# --- bad input through the FMI API, with the logger captured --------------------------------------------------------

class RawFmu:
    """One FMU instance through fmpy's FMI wrappers, with the FMU's log messages captured."""

    def __init__(self, fmu: Path, version: int, unzip: Path, guid: str | None = None):
        from fmpy import extract, read_model_description

        self.version, self.log = version, []
        if not (unzip / "modelDescription.xml").is_file():
            extract(str(fmu), unzipdir=str(unzip))
        md = read_model_description(str(fmu))
        kw = dict(guid=guid or md.guid, unzipDirectory=str(unzip), modelIdentifier="RedBotPlant", instanceName="t")
        if version == 2:
            from fmpy import fmi2
            from fmpy.logging import addLoggerProxy

            self.f = fmi2.FMU2Slave(**kw)
            cb = fmi2.fmi2CallbackFunctions()
            cb.logger = fmi2.fmi2CallbackLoggerTYPE(lambda env, name, st, cat, msg: self.log.append((st, msg.decode())))
            cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
            cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
            addLoggerProxy(ctypes.byref(cb))
            self._cb = cb
        else:
            from fmpy import fmi3

            self.f = fmi3.FMU3Slave(**kw)
            self._cb = lambda env, st, cat, msg: self.log.append((st, msg.decode()))

    def instantiate(self) -> None:
        if self.version == 2:
            self.f.instantiate(callbacks=self._cb)
        else:
            self.f.instantiate(logMessage=self._cb)

    def init(self) -> None:
        if self.version == 2:
            self.f.setupExperiment(startTime=0.0)
            self.f.enterInitializationMode()
        else:
            self.f.enterInitializationMode(startTime=0.0)
        self.f.exitInitializationMode()

    def enter_init(self) -> None:
        if self.version == 2:
            self.f.enterInitializationMode()
        else:
            self.f.enterInitializationMode(startTime=0.0)

    def set_real(self, vr: int, x: float) -> None:
        (self.f.setReal if self.version == 2 else self.f.setFloat64)([vr], [x])

    def get_real(self, vr: int) -> float:
        return (self.f.getReal if self.version == 2 else self.f.getFloat64)([vr])[0]

    def set_int(self, vr: int, x: int) -> None:
        (self.f.setInteger if self.version == 2 else self.f.setInt32)([vr], [x])

    def get_int(self, vr: int) -> int:
        return (self.f.getInteger if self.version == 2 else self.f.getInt32)([vr])[0]

    def do_step(self, t: float, h: float) -> None:
        self.f.doStep(t, h)

    def free(self) -> None:
        (self.f.fmi2FreeInstance if self.version == 2 else self.f.fmi3FreeInstance)(self.f.component)

    def error_logged(self, text: str) -> bool:
        return any(st == 3 and text in msg for st, msg in self.log)


def _fails(call, *args) -> int:
    """The FMI status of a call fmpy refused (it raises for status > warning)."""
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException) as e:
        call(*args)
    return e.value.status


@pytest.fixture
def raw(plant_fmu, tmp_path):
    version, fmu = plant_fmu
    r = RawFmu(fmu, version, tmp_path / "x")
    r.instantiate()
    yield r
    r.free()


def test_bad_step_size_is_an_error_with_the_reason_and_the_instance_goes_on(raw) -> None:
    raw.init()
    assert _fails(raw.do_step, 0.0, 0.0015) == 3 and raw.error_logged("whole multiple of the physics step")
    assert _fails(raw.do_step, 0.0, -0.02) == 3
    assert _fails(raw.do_step, 0.5, 0.02) == 3 and raw.error_logged("currentCommunicationPoint")
    raw.do_step(0.0, 0.002)                                   # a good step still works
    assert raw.get_real(0 if raw.version == 3 else VR_TORSO_HEIGHT) > 0.0


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 2600.0, 100.0])
def test_nan_or_out_of_range_pulse_is_refused_counted_and_never_applied(raw, value) -> None:
    raw.init()
    raw.set_real(VR_PULSE0, 1600.0)
    assert _fails(raw.set_real, VR_PULSE0, value) == 3 and raw.error_logged("left_hip_pulse_us")
    assert raw.error_logged("[500, 2500]")                   # the declared range, which the setter enforces
    assert raw.get_real(VR_PULSE0) == 1600.0                 # the last valid value stays
    assert raw.get_int(VR_INPUTS_REJECTED) == 1
    raw.do_step(0.0, 0.02)


def test_a_pulse_outside_the_calibration_is_held_and_the_servo_ignores_it(raw) -> None:
    """Inside the declared envelope but outside [min_us, max_us] (700..2300 by default): the setter stores it, the
    servo model refuses it as a pulse (pulses_rejected, once per change of the held input), no FMI error."""
    raw.init()
    raw.set_real(VR_PULSE0, 2400.0)
    for k in range(5):
        raw.do_step(k * 0.02, 0.02)
    assert raw.get_real(VR_PULSE0) == 2400.0 and raw.get_int(VR_INPUTS_REJECTED) == 0
    assert raw.get_int(VR_PULSES_REJECTED) == 1


def test_calls_out_of_fmi_order_are_errors_with_the_state_named(raw) -> None:
    assert _fails(raw.do_step, 0.0, 0.02) == 3 and raw.error_logged("not allowed in state instantiated")
    assert _fails(raw.get_real, VR_TORSO_HEIGHT) == 3
    assert _fails(raw.f.exitInitializationMode) == 3
    raw.enter_init()
    assert _fails(raw.enter_init) == 3 and raw.error_logged("not allowed in state initializationMode")
    raw.f.exitInitializationMode()
    assert _fails(raw.set_real, VR_PHYSICS_DT, 0.002) == 3 and raw.error_logged("fixed parameter")
    raw.f.terminate()
    assert _fails(raw.do_step, 0.0, 0.02) == 3 and raw.error_logged("not allowed in state terminated")
    raw.f.reset()                                             # reset is allowed from anywhere: back to start values
    raw.init()
    raw.do_step(0.0, 0.02)


def test_bad_parameters_are_refused_at_set_or_at_initialization(raw) -> None:
    assert _fails(raw.set_int, VR_ROOT, 5) == 3 and raw.error_logged("root = 5")
    assert _fails(raw.set_real, VR_PHYSICS_DT, 0.02) == 3 and raw.error_logged("physics_dt_s = 0.02")
    raw.set_real(VR_MIN_US0, 2400.0)                           # in its range, but above max_us: found at the exit
    raw.enter_init()
    assert raw.get_real(VR_PHYSICS_DT) == 0.001                 # refused at the set: nothing stored
    assert _fails(raw.f.exitInitializationMode) == 3 and raw.error_logged("min_us = 2400")


@pytest.mark.parametrize("damage, message", [
    (lambda res: shutil.rmtree(res), "cannot read MJCF"),
    (lambda res: (res / "redbot.xml").write_text("<mujoco><worldbody><body"), "cannot load MJCF"),
    (lambda res: (res / "redbot.xml").write_text(
        (Path(__file__).parents[1] / "plant/models/redbot.xml").read_text().replace('name="root_pitch"', 'name="rp"')),
     "no joint named 'root_pitch'"),
])
def test_missing_or_broken_resources_are_an_error_with_the_reason(plant_fmu, tmp_path, damage, message) -> None:
    version, fmu = plant_fmu
    r = RawFmu(fmu, version, tmp_path / "x")
    damage(tmp_path / "x" / "resources")
    r.instantiate()
    try:
        r.enter_init()
        assert _fails(r.f.exitInitializationMode) == 3 and r.error_logged(message), r.log
        assert _fails(r.do_step, 0.0, 0.02) == 3             # still no crash afterwards
    finally:
        r.free()


def test_wrong_token_does_not_instantiate_and_says_why(plant_fmu, tmp_path) -> None:
    version, fmu = plant_fmu
    r = RawFmu(fmu, version, tmp_path / "x", guid="{00000000-0000-0000-0000-000000000000}")
    with pytest.raises(Exception, match="instantiate"):
        r.instantiate()
    assert r.error_logged("does not match")


def test_two_instances_in_one_process_share_no_state(plant_fmu, tmp_path) -> None:
    """Two instances of one loaded binary, driven differently and interleaved, each give its solo trajectory."""
    version, fmu = plant_fmu
    unzip = tmp_path / "x"

    def trajectory(instances: list[RawFmu], drive: list[bool]) -> list[list[float]]:
        out = [[] for _ in instances]
        for r in instances:
            r.instantiate()
            r.init()
        for k in range(100):
            for i, r in enumerate(instances):
                if drive[i]:
                    for j, p in enumerate(gait(k)):
                        r.set_real(VR_PULSE0 + j, float(p))
                r.do_step(k * 0.02, 0.02)
                out[i].append(r.get_real(100))               # left_hip_angle_rad
        for r in instances:
            r.free()
        return out

    a_solo = trajectory([RawFmu(fmu, version, unzip)], [True])[0]
    b_solo = trajectory([RawFmu(fmu, version, unzip)], [False])[0]
    a, b = trajectory([RawFmu(fmu, version, unzip), RawFmu(fmu, version, unzip)], [True, False])
    assert a == a_solo and b == b_solo and a != b


LEAK_SCRIPT = textwrap.dedent("""
    import json, os, sys
    sys.path.insert(0, sys.argv[3])
    from test_fmu_plant import RawFmu
    from pathlib import Path

    def rss():
        return int(open('/proc/self/statm').read().split()[1]) * os.sysconf('SC_PAGE_SIZE')

    fmu, version, unzip = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[4])
    def cycle(r):
        r.instantiate(); r.init(); r.do_step(0.0, 0.02)
        r.f.reset(); r.init(); r.do_step(0.0, 0.02)
        r.f.terminate(); r.free()
    r = RawFmu(fmu, version, unzip)
    for _ in range(10):
        cycle(r)
    before = rss()
    for _ in range(100):
        cycle(r)
    after = rss()
    live = [RawFmu(fmu, version, unzip) for _ in range(20)]
    base = rss()
    for x in live:
        x.instantiate(); x.init(); x.do_step(0.0, 0.02)
    per_instance = (rss() - base) / 20
    print(json.dumps({"growth": after - before, "per_instance": per_instance}))
""")


def test_100_instantiate_reset_free_cycles_do_not_grow_memory(plant_fmu, tmp_path) -> None:
    version, fmu = plant_fmu
    proc = subprocess.run([sys.executable, "-c", LEAK_SCRIPT, str(fmu), str(version), str(Path(__file__).parent),
                           str(tmp_path / "x")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    # a leaked model or data per cycle would grow RSS by ~100 instances' worth; allow a few pages of allocator noise
    assert r["per_instance"] > 50_000, r
    assert r["growth"] < 2 * r["per_instance"], r


# --- a clean environment: no mujoco, no repo ------------------------------------------------------------------------

@pytest.fixture(scope="session")
def clean_venv(tmp_path_factory) -> Path:
    """A venv with only fmpy (and its import needs) and numpy: no mujoco, no redbot-hil."""
    import importlib.metadata as md

    d = tmp_path_factory.mktemp("clean-venv") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d)], check=True, timeout=120)
    py = d / "bin" / "python"
    pkgs = [f"{p}=={md.version(p)}" for p in ("fmpy", "numpy", "attrs", "lxml")]
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", *pkgs],
                          capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        pytest.skip(f"cannot create the clean venv: pip could not install {pkgs}: {proc.stderr.strip()[-300:]}")
    return py


CLEAN_SCRIPT = textwrap.dedent("""
    import importlib.util, json, sys
    assert importlib.util.find_spec("mujoco") is None, "mujoco is installed in the clean venv"
    assert importlib.util.find_spec("plant") is None and importlib.util.find_spec("fmu") is None
    from fmpy import simulate_fmu
    out = {}
    for path in sys.argv[1:]:
        r = simulate_fmu(path, stop_time=1.0, step_size=0.02, output=["x_m", "torso_height_m", "left_knee_angle_rad"])
        out[path] = [float(r[-1][k]) for k in ("x_m", "torso_height_m", "left_knee_angle_rad")]
    print(json.dumps(out))
""")


def test_the_fmu_runs_in_a_clean_venv_without_mujoco(clean_venv, plant_fmu_builder, tmp_path) -> None:
    from fmpy import simulate_fmu

    fmus = [str(plant_fmu_builder(v)) for v in (2, 3)]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_LIBRARY_PATH", "VIRTUAL_ENV")}
    proc = subprocess.run([str(clean_venv), "-c", CLEAN_SCRIPT, *fmus], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    for path in fmus:
        r = simulate_fmu(path, stop_time=1.0, step_size=0.02, output=["x_m", "torso_height_m", "left_knee_angle_rad"])
        assert got[path] == [float(r[-1][k]) for k in ("x_m", "torso_height_m", "left_knee_angle_rad")]
        assert got[path][1] > 0.19


# --- held inputs (command_mode 0, the start value) ------------------------------------------------------------------

SERVOS = ("left_hip", "right_hip", "left_knee", "right_knee")


def _pulses(t: float) -> dict:
    return {f"{s}_pulse_us": float(p) for s, p in zip(SERVOS, gait(int(round(t / 0.02))))}


def test_standing_through_half_second_steps_keeps_the_servos_powered(plant_fmu) -> None:
    """Inputs are held between communication points: no step length makes a servo time out."""
    _, fmu = plant_fmu
    s = Slave(fmu).start()
    for k in range(10):
        s.step(k * 0.5, 0.5)
        height, timed_out, *status = s.get(["torso_height_m", "servos_timed_out", *(f"{n}_status" for n in SERVOS)])
        assert height > 0.19 and timed_out == 0 and status == [0] * 4, (k, height, status)
    s.free()


def test_long_steps_give_the_motion_of_short_steps_with_the_same_held_inputs(plant_fmu) -> None:
    """A gait whose inputs change every 0.1 s, stepped at 0.1 s and at 0.02 s: the same trajectory, bit for bit."""
    _, fmu = plant_fmu
    out = {}
    for h in (0.1, 0.02):
        s = Slave(fmu, name=f"h{h}").start()
        per, rows = int(round(0.1 / h)), []
        for k in range(int(round(5.0 / h))):
            if k % per == 0:
                s.set(_pulses((k // per) * 0.1))
            s.step(k * h, h)
            if (k + 1) % per == 0:
                rows.append(s.outputs())
        out[h] = rows
        s.free()
    assert out[0.1] == out[0.02]
    assert abs(out[0.1][-1][0] - out[0.1][0][0]) > 0.1          # it walked (first output: left_hip_angle_rad)


def test_a_configured_timeout_counts_from_the_last_input_change_and_is_reported(plant_fmu) -> None:
    _, fmu = plant_fmu
    s = Slave(fmu).start({"timeout_s": 0.1})
    for k in range(20):                                          # inputs changing every 0.05 s: never stale
        s.set(_pulses(k * 0.05))
        s.step(k * 0.05, 0.05)
    assert s.get(["servos_timed_out"]) == [0]
    s.step(1.0, 0.3)                                             # held unchanged for 0.3 s
    assert s.get(["servos_timed_out", *(f"{n}_status" for n in SERVOS)]) == [4, 1, 1, 1, 1]
    warnings = [m for st, m in s.log if st == 1]
    assert len(warnings) == 4 and all("input unchanged" in m and "timeout_s = 0.1" in m for m in warnings), warnings
    s.set({"left_hip_pulse_us": 1501.0})                         # a change: that servo gets a pulse again
    s.step(1.3, 0.04)
    assert s.get(["servos_timed_out", "left_hip_status", "right_hip_status"]) == [3, 0, 1]
    s.free()


def test_force_safe_then_the_held_inputs_again(plant_fmu) -> None:
    _, fmu = plant_fmu
    s = Slave(fmu).start()
    s.step(0.0, 0.1)
    s.set({"force_safe": 2})
    s.step(0.1, 0.1)
    assert s.get([f"{n}_status" for n in SERVOS] + ["servos_timed_out"]) == [1, 1, 1, 1, 0]  # forced, not timed out
    s.set({"force_safe": 0})                                     # unchanged inputs: every servo gets its pulse again
    s.step(0.2, 0.1)
    assert s.get([f"{n}_status" for n in SERVOS]) == [0] * 4
    s.free()
