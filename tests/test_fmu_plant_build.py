"""RedBotPlant.fmu build: both FMI versions build, fmpy validates them, the archive carries its MJCF and MuJoCo's
library (found through $ORIGIN), fmpy simulates 5 s like the native plant; the C servo model agrees with
plant/servo.py step by step; the generic builder's checks; `redbot-hil fmu build`."""
from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from common.config import ServoCalibration, load_config
from fmu.build import BuildError, Variable, build_fmu, compile_shared, model_description_xml, unresolved_libraries, validate
from fmu.plant.build import HERE, plant_variables, servo_slots, vr_table
from plant import model
from plant.servo import ServoArray, ServoParams

PLATFORM = {2: "linux64", 3: "x86_64-linux"}




def test_fmpy_validate_reports_no_problems_and_every_library_is_inside(plant_fmu) -> None:
    version, fmu = plant_fmu
    assert validate(fmu) == []
    assert unresolved_libraries(fmu) == []
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    assert md.fmiVersion == f"{version}.0" and md.coSimulation.modelIdentifier == "RedBotPlant"
    assert float(md.defaultExperiment.stepSize) == 0.02


def test_archive_carries_the_same_mjcf_and_mujoco_beside_the_binary_with_origin_rpath(plant_fmu, tmp_path) -> None:
    version, fmu = plant_fmu
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        assert zf.read("resources/redbot.xml") == model.MODEL_PATH.read_bytes()  # one source of truth
        zf.extractall(tmp_path)
    so = tmp_path / "binaries" / PLATFORM[version] / "RedBotPlant.so"
    assert f"binaries/{PLATFORM[version]}/RedBotPlant.so" in names
    assert any(n.startswith(f"binaries/{PLATFORM[version]}/libmujoco.so.") for n in names)
    dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    assert "$ORIGIN" in dyn and "libmujoco.so" in dyn
    syms = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in syms.splitlines() if line.split()[1:2] == ["T"]}
    prefix = f"fmi{version}"
    assert {f"{prefix}DoStep", f"{prefix}FreeInstance", f"{prefix}Reset", f"{prefix}Terminate"} <= exported
    assert all(s.startswith(prefix) for s in exported), sorted(s for s in exported if not s.startswith(prefix))


def test_variables_follow_vr_h_and_config_start_values() -> None:
    vr = vr_table()
    assert servo_slots() == model.LEG_JOINTS_SEVEN_LINK
    cfg = load_config(overrides=['servos=[{name="left_knee", centre_us=1400.0, sign=-1}]', "plant.pwm_hz=100.0"])
    v = {x.name: x for x in plant_variables(2, cfg)}
    assert v["left_knee_centre_us"].start == 1400.0 and v["left_knee_sign"].start == -1
    assert v["left_hip_centre_us"].start == 1500.0                       # not in the config: default calibration
    assert v["left_knee_pulse_us"].start == 1400.0                        # the input starts at the centre pulse
    assert v["pwm_hz"].start == 100.0
    assert v["right_ankle_angle_rad"].value_reference == vr["VR_ANGLE_RAD"] + 5
    assert "time" not in v and plant_variables(3)[0].causality == "independent"


def test_fmpy_simulates_5_s_like_the_native_plant_with_held_centre_pulses(plant_fmu) -> None:
    """simulate_fmu holds the inputs' start values (centre pulses): the FMU must match MujocoPlant fed the same
    pulse every 20 ms, to rounding."""
    from fmpy import simulate_fmu

    from plant.mujoco_plant import MujocoPlant

    _, fmu = plant_fmu
    out = ["left_hip_angle_rad", "right_knee_angle_rad", "torso_height_m", "torso_pitch_rad", "x_m",
           "left_foot_contact", "right_foot_contact", "pulses_rejected"]
    res = simulate_fmu(str(fmu), stop_time=5.0, step_size=0.02, output_interval=0.02, output=out)
    assert len(res) == 251 and res["time"][-1] == pytest.approx(5.0)
    native = MujocoPlant()
    for k in range(1, 251):
        native.apply_pulses(np.full(4, 1500.0))
        st = native.advance(0.02)
        if k % 50 == 0:
            row = res[k]
            assert row["left_hip_angle_rad"] == pytest.approx(st.joint_angles_rad[0], abs=1e-12)
            assert row["right_knee_angle_rad"] == pytest.approx(st.joint_angles_rad[3], abs=1e-12)
            assert row["torso_height_m"] == pytest.approx(st.torso_height_m, abs=1e-12)
            assert row["x_m"] == pytest.approx(st.x_m, abs=1e-12)
            assert row["torso_pitch_rad"] == pytest.approx(st.torso_pitch_rad, abs=1e-12)
            assert bool(row["left_foot_contact"]) == st.foot_contacts[0]
    assert res["torso_height_m"][-1] > 0.19 and res["pulses_rejected"][-1] == 0   # stands on the boom


# --- the C servo model against plant/servo.py, step by step ---------------------------------------------------------

class _ParamsC(ctypes.Structure):
    _fields_ = [("pwm_hz", ctypes.c_double), ("speed_rad_s", ctypes.c_double), ("deadband_us", ctypes.c_double),
                ("delay_s", ctypes.c_double), ("timeout_s", ctypes.c_double), ("safe_state", ctypes.c_int),
                ("queue_len", ctypes.c_int)]


class _CalC(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("centre_us", "us_per_deg", "sign", "min_us", "max_us")]


N_MAX, Q_MAX = 6, 1024
D6, I6, U6, L6 = ctypes.c_double * N_MAX, ctypes.c_int * N_MAX, ctypes.c_ubyte * N_MAX, ctypes.c_longlong * N_MAX


class _ServoC(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("p", _ParamsC), ("cal", _CalC * N_MAX), ("q_t", ctypes.c_double * Q_MAX),
                ("q_pulse", D6 * Q_MAX), ("q_valid", U6 * Q_MAX), ("q_head", ctypes.c_int), ("q_count", ctypes.c_int),
                ("setpoint_rad", D6), ("target_rad", D6), ("target_us", D6), ("last_pulse_s", D6), ("status", I6),
                ("forced_limp", U6), ("accepted", L6), ("rejected", L6), ("timeouts", L6),
                ("queue_dropped", ctypes.c_longlong)]


@pytest.fixture(scope="module")
def servo_lib(tmp_path_factory):
    so = tmp_path_factory.mktemp("servo") / "servo.so"
    compile_shared([HERE / "servo.c"], so, [HERE], cflags=["-fvisibility=default"])
    lib = ctypes.CDLL(str(so))
    assert lib.servo_sizeof() == ctypes.sizeof(_ServoC)   # the ctypes mirror matches servo.h
    lib.servo_next_frame_s.restype = ctypes.c_double
    lib.servo_next_frame_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.servo_apply.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    lib.servo_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p]
    lib.servo_force_safe.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.servo_init.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_int, ctypes.c_void_p]
    lib.servo_check.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    return lib


CALS = (ServoCalibration(name="a"), ServoCalibration(name="b", centre_us=1450, us_per_deg=12.5, sign=-1, min_us=800, max_us=2100),
        ServoCalibration(name="c", centre_us=1600, us_per_deg=8.0), ServoCalibration(name="d", sign=-1, min_us=900))


def _c_servo(lib, params: ServoParams, cals, measured: np.ndarray) -> _ServoC:
    p = _ParamsC(params.pwm_hz, params.speed_rad_s, params.deadband_us, params.delay_s, params.timeout_s,
                 1 if params.safe_state == "limp" else 2, params.queue_len)
    c = (_CalC * N_MAX)(*[_CalC(x.centre_us, x.us_per_deg, float(x.sign), x.min_us, x.max_us) for x in cals])
    err = ctypes.create_string_buffer(256)
    assert lib.servo_check(ctypes.byref(p), c, len(cals), err, 256) == 1, err.value
    s = _ServoC()
    lib.servo_init(ctypes.byref(s), ctypes.byref(p), c, len(cals), (ctypes.c_double * N_MAX)(*measured))
    return s


@pytest.mark.parametrize("params", [
    ServoParams(),
    ServoParams(pwm_hz=333.0, safe_state="hold", deadband_us=10.0, delay_s=0.013, queue_len=2, timeout_s=0.03,
                speed_rad_s=2.0),
], ids=["default", "hold-short-queue"])
def test_c_servo_matches_python_servo_step_by_step(servo_lib, params: ServoParams) -> None:
    rng = np.random.default_rng(7)
    n, dt = len(CALS), 0.001
    measured = rng.uniform(-0.5, 0.5, n)
    py = ServoArray(CALS, params)
    py.reset(measured)
    c = _c_servo(servo_lib, params, CALS, measured)
    base = np.array([x.centre_us for x in CALS])
    pulses = base.copy()
    checked_limp = checked_drop = 0
    for k in range(4000):
        now = k * dt
        if k % 997 == 500:                                 # watchdog / ESTOP
            limp = bool(k % 2)
            py.force_safe(limp)
            servo_lib.servo_force_safe(ctypes.byref(c), int(limp))
        gap = (k // 400) % 3 == 2                          # every third 0.4 s: silence, so the servos time out
        if not gap and rng.random() < 0.4:
            r = rng.random()
            if r < 0.3:
                pulses = pulses + rng.uniform(-6, 6, n)    # dithers around the dead band
            else:
                pulses = base + rng.uniform(-700, 700, n)  # some outside [min_us, max_us]
            if rng.random() < 0.05:
                pulses[rng.integers(n)] = np.nan
            enabled = rng.random(n) < 0.85
            t_arrive = now + (rng.uniform(0, dt) if rng.random() < 0.3 else 0.0)
            acc_py = py.apply(pulses, t_arrive, enabled)
            acc_c = (ctypes.c_ubyte * N_MAX)()
            servo_lib.servo_apply(ctypes.byref(c), (ctypes.c_double * N_MAX)(*pulses),
                                  (ctypes.c_ubyte * N_MAX)(*enabled.astype(np.uint8)), t_arrive, acc_c)
            assert list(acc_c[:n]) == acc_py.astype(int).tolist()
        measured = measured + rng.normal(0, 0.002, n)
        sp, _ = py.step(dt, now, measured)
        servo_lib.servo_step(ctypes.byref(c), dt, now, (ctypes.c_double * N_MAX)(*measured))
        np.testing.assert_array_equal(np.array(c.setpoint_rad[:n]), sp, err_msg=f"set-point at step {k}")
        assert list(c.status[:n]) == py.status.tolist(), f"status at step {k}"
        assert list(c.rejected[:n]) == py.rejected.tolist() and list(c.accepted[:n]) == py.accepted.tolist()
        assert list(c.timeouts[:n]) == py.timeouts.tolist() and c.queue_dropped == py.queue_dropped
        checked_limp += int((py.status == 1).any())
        checked_drop = py.queue_dropped
    assert checked_limp > 100 and py.timeouts.sum() > 0 and py.rejected.sum() > 0   # the run exercised those paths
    if params.queue_len == 2:
        assert checked_drop > 0
    assert servo_lib.servo_next_frame_s(ctypes.byref(c), 0.0201) == py.next_frame_s(0.0201)


def test_c_servo_check_names_the_bad_field(servo_lib) -> None:
    p = _ParamsC(10.0, 6.2, 4.0, 0.001, 0.06, 1, 16)
    c = (_CalC * N_MAX)(*[_CalC(1500, 10, 1, 700, 2300)] * N_MAX)
    err = ctypes.create_string_buffer(256)
    assert servo_lib.servo_check(ctypes.byref(p), c, 4, err, 256) == 0 and b"pwm_hz" in err.value
    p.pwm_hz = 50.0
    c[2].sign = 0.5
    assert servo_lib.servo_check(ctypes.byref(p), c, 4, err, 256) == 0 and b"servo 2 sign" in err.value


# --- the generic builder ---------------------------------------------------------------------------------------------

def test_builder_rejects_inconsistent_variables_and_reports_compiler_errors(tmp_path) -> None:
    with pytest.raises(BuildError, match="needs a start value"):
        Variable("u", 1, "input", "continuous")
    with pytest.raises(BuildError, match="continuous"):
        Variable("k", 2, "output", "continuous", "Integer")
    t = Variable("time", 0, "independent", "continuous")
    y = Variable("y", 1, "output", "continuous")
    with pytest.raises(BuildError, match="independent"):
        model_description_xml("M", "{t}", [y], 3)
    with pytest.raises(BuildError, match="value references must be unique"):
        model_description_xml("M", "{t}", [t, y, Variable("z", 1, "output", "discrete", "Integer")], 3)
    model_description_xml("M", "{t}", [y, Variable("z", 1, "output", "discrete", "Integer")], 2)  # per type in FMI 2
    bad = tmp_path / "bad.c"
    bad.write_text("int f(void) { return undeclared_name; }\n")
    with pytest.raises(BuildError, match="undeclared_name"):
        build_fmu("M", [bad], [t, y], 3, tmp_path)
    with pytest.raises(BuildError, match="C identifier"):
        build_fmu("not-an-identifier", [bad], [t, y], 3, tmp_path)


def test_cli_builds_one_version_and_reports_checks_as_json(tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "redbot_hil", "fmu", "build", "--fmi", "3", "--out", str(tmp_path), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    plants = [f for f in report["fmus"] if f["name"] == "RedBotPlant"]
    assert report["ok"] and len(plants) == 1 and plants[0]["fmi_version"] == 3
    assert plants[0]["problems"] == [] and plants[0]["unresolved"] == []
    assert Path(plants[0]["path"]) == tmp_path / "fmi3" / "RedBotPlant.fmu" and Path(plants[0]["path"]).is_file()
    assert all(f["fmi_version"] == 3 for f in report["fmus"])


@pytest.mark.parametrize("args, names", [
    (["--fmi", "4"], "--fmi"),
    (["--params", "/nonexistent/params.json"], "--params"),
    (["--config", "/nonexistent/c.toml"], "--config"),
])
def test_cli_bad_arguments_exit_2_with_one_line(args, names, tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "redbot_hil", "fmu", "build", "--out", str(tmp_path), *args],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert names in lines[-1] and "Traceback" not in proc.stderr
