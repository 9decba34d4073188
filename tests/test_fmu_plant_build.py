"""RedBotPlant.fmu build: both FMI versions build, fmpy validates them, the archive carries its MJCF and MuJoCo's
library (found through $ORIGIN) and exports only FMI functions; the generic builder's checks; `redbot-hil fmu build`.
The C servo model against plant/servo.py and the FMU against MujocoPlant: tests/parity/."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from common.config import load_config
from fmu.build import BuildError, Variable, build_fmu, model_description_xml, unresolved_libraries, validate
from fmu.plant.build import plant_variables, vr_table
from plant import model

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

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
    cfg = load_config(overrides=['servos=[{name="left_knee", centre_us=1400.0, sign=-1}]', "plant.pwm_hz=100.0"])
    v = {x.name: x for x in plant_variables(2, cfg)}
    assert v["left_knee_centre_us"].start == 1400.0 and v["left_knee_reversed"].start is True
    assert v["left_hip_centre_us"].start == 1500.0                       # not in the config: default calibration
    assert v["left_knee_pulse_us"].start == 1400.0                        # the input starts at the centre pulse
    assert v["pwm_hz"].start == 100.0
    assert v["right_ankle_angle_rad"].value_reference == vr["VR_ANGLE_RAD"] + 5
    assert "time" not in v and plant_variables(3)[0].causality == "independent"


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
