"""Build RedBotPlant.fmu (FMI 2.0 or 3.0 co-simulation) from the C sources beside this file.

    build_plant_fmu(out_dir, fmi_version=2, config=None) -> Path

One source of truth for the model data: the FMU's resources/redbot.xml is plant/models/redbot.xml itself, and the
variant deletion tables of plant/model.py are written into a generated C header (variants.h), so the C side builds
each variant the way plant.model.build_spec does (mjs_findElement + mjs_delete). The model (plant_core.c, servo.c)
implements fmu/include/model.h and is compiled with the shared FMI layer (fmu.build.fmi_layer_sources). The value references live in vr.h,
which `plant_variables` parses. MuJoCo's shared library (from the mujoco wheel) goes beside the binary ($ORIGIN).
Start values of calibration, servo parameters, root and physics step come from a common.config.Config (default config
if None), so the FMU's defaults are the plant process's defaults.
"""
from __future__ import annotations

import re
import tempfile
from pathlib import Path

from fmu.build import FMI_LAYER_INCLUDE, BuildError, Variable, build_fmu, fmi_layer_headers, fmi_layer_sources

HERE = Path(__file__).resolve().parent
MODEL_NAME = "RedBotPlant"
C_SOURCES = ("servo.c", "plant_core.c")
DEFAULT_STEP_S = 0.02      # one command period at the default 50 Hz command rate
DEFAULT_STOP_S = 5.0


def vr_table(header: Path = HERE / "vr.h") -> dict[str, int]:
    """The integer #defines of vr.h (VR_*, N_SERVO_VARS)."""
    text = header.read_text()
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^#define\s+(\w+)\s+(-?\d+)\b", text, re.M)}


def servo_slots(header: Path = HERE / "vr.h") -> tuple[str, ...]:
    """The servo variable slots of vr.h (SERVO_NAMES), in value-reference order."""
    m = re.search(r"^#define\s+SERVO_NAMES\s+(.+)$", header.read_text(), re.M)
    if m is None:
        raise BuildError(f"{header}: no SERVO_NAMES")
    return tuple(re.findall(r'"(\w+)"', m.group(1)))


def plant_variables(fmi_version: int, config=None) -> list[Variable]:
    """All variables of RedBotPlant.fmu, start values from config (common.config.Config; default config if None)."""
    from common.config import ServoCalibration, load_config
    from plant.mujoco_plant import servo_params_from_config
    from plant.servo import ServoParams

    cfg = config if config is not None else load_config()
    sp = ServoParams()
    sp_cfg = servo_params_from_config(cfg)
    vr = vr_table()
    slots = servo_slots()
    cals = {c.name: c for c in cfg.servos}
    unknown = sorted(set(cals) - set(slots))
    if unknown:
        raise BuildError(f"config servos {unknown} are not servos of the FMU (allowed {list(slots)})")
    v: list[Variable] = []
    if fmi_version == 3:
        v.append(Variable("time", vr["VR_TIME"], "independent", "continuous", unit="s", description="simulation time"))
    for i, n in enumerate(slots):
        cal = cals.get(n, ServoCalibration(name=n))
        v.append(Variable(f"{n}_pulse_us", vr["VR_PULSE_US"] + i, "input", "continuous", start=cal.centre_us, unit="us",
                          description=f"{n}: commanded pulse width; not finite or outside [min_us, max_us]: refused"))
    for i, n in enumerate(slots):
        v.append(Variable(f"{n}_enabled", vr["VR_ENABLED"] + i, "input", "discrete", "Boolean", start=True,
                          description=f"{n}: the servo receives the pulse of each command"))
    v.append(Variable("command_seq", vr["VR_COMMAND_SEQ"], "input", "discrete", "Integer", start=0,
                      description="command_mode 1: a new command is applied at the doStep after this changes"))
    v.append(Variable("force_safe", vr["VR_FORCE_SAFE"], "input", "discrete", "Integer", start=0,
                      description="0 none; 1 every servo to its safe state, 2 limp (ESTOP), at the next doStep"))
    for i, n in enumerate(slots):
        v.append(Variable(f"{n}_angle_rad", vr["VR_ANGLE_RAD"] + i, "output", "continuous", unit="rad",
                          description=f"{n}: joint angle (0 if the joint is locked)"))
    for i, n in enumerate(slots):
        v.append(Variable(f"{n}_velocity_rad_s", vr["VR_VELOCITY_RAD_S"] + i, "output", "continuous", unit="rad/s",
                          description=f"{n}: joint velocity"))
    for i, n in enumerate(slots):
        v.append(Variable(f"{n}_status", vr["VR_STATUS"] + i, "output", "discrete", "Integer",
                          description=f"{n}: 0 active, 1 limp, 2 hold"))
    v.append(Variable("left_foot_contact", vr["VR_CONTACT_LEFT"], "output", "discrete", "Boolean",
                      description="left sole touches the ground"))
    v.append(Variable("right_foot_contact", vr["VR_CONTACT_RIGHT"], "output", "discrete", "Boolean",
                      description="right sole touches the ground"))
    v.append(Variable("torso_height_m", vr["VR_TORSO_HEIGHT_M"], "output", "continuous", unit="m",
                      description="hip axis above the ground"))
    v.append(Variable("torso_pitch_rad", vr["VR_TORSO_PITCH_RAD"], "output", "continuous", unit="rad",
                      description="torso pitch, + = leaning forward"))
    v.append(Variable("x_m", vr["VR_X_M"], "output", "continuous", unit="m",
                      description="forward position of the hip axis from its start"))
    v.append(Variable("pulses_rejected", vr["VR_PULSES_REJECTED"], "output", "discrete", "Integer",
                      description="pulses the servo model refused since initialization"))
    v.append(Variable("inputs_rejected", vr["VR_INPUTS_REJECTED"], "output", "discrete", "Integer",
                      description="values a setter refused (not finite, out of range)"))
    v.append(Variable("physics_dt_s", vr["VR_PHYSICS_DT_S"], "parameter", "fixed", start=cfg.plant.physics_dt_s, unit="s",
                      max=0.01, description="MuJoCo step; every communication step is a whole multiple of it"))
    v.append(Variable("root", vr["VR_ROOT"], "parameter", "fixed", "Integer", start=0 if cfg.plant.root == "boom" else 1,
                      min=0, max=1, description="0 boom (torso pitch held), 1 free planar"))
    v.append(Variable("ankles_driven", vr["VR_ANKLES_DRIVEN"], "parameter", "fixed", "Boolean", start=False,
                      description="seven-link model with ankle servos; false: ankles locked, ankle inputs ignored"))
    v.append(Variable("pwm_hz", vr["VR_PWM_HZ"], "parameter", "fixed", start=sp_cfg.pwm_hz, unit="Hz", min=20.0, max=333.0,
                      description="servo PWM frame rate: a pulse takes effect at a frame boundary"))
    v.append(Variable("speed_rad_s", vr["VR_SPEED_RAD_S"], "parameter", "fixed", start=sp.speed_rad_s, unit="rad/s",
                      description="servo no-load speed (set-point slew limit)"))
    v.append(Variable("deadband_us", vr["VR_DEADBAND_US"], "parameter", "fixed", start=sp.deadband_us, unit="us",
                      min=0.0, max=50.0, description="servo dead band"))
    v.append(Variable("delay_s", vr["VR_DELAY_S"], "parameter", "fixed", start=sp.delay_s, unit="s", min=0.0, max=1.0,
                      description="transport delay from command to pulse generator"))
    v.append(Variable("timeout_s", vr["VR_TIMEOUT_S"], "parameter", "fixed", start=sp_cfg.timeout_s, unit="s",
                      description="no valid pulse for this long: the servo goes to its safe state"))
    v.append(Variable("safe_state", vr["VR_SAFE_STATE"], "parameter", "fixed", "Integer",
                      start=1 if sp_cfg.safe_state == "limp" else 2, min=1, max=2, description="1 limp, 2 hold"))
    v.append(Variable("queue_len", vr["VR_QUEUE_LEN"], "parameter", "fixed", "Integer", start=sp.queue_len, min=1,
                      max=1024, description="pending (delayed) commands kept per servo array"))
    v.append(Variable("command_mode", vr["VR_COMMAND_MODE"], "parameter", "fixed", "Integer", start=0, min=0, max=1,
                      description="0 held: the pulse inputs are applied at every doStep; 1 counted: on command_seq"))
    for base, field, unit, desc in (("VR_CENTRE_US", "centre_us", "us", "pulse at 0 rad"),
                                    ("VR_US_PER_DEG", "us_per_deg", "us/deg", "pulse per degree"),
                                    ("VR_SIGN", "sign", None, "+1 or -1: direction"),
                                    ("VR_MIN_US", "min_us", "us", "lowest pulse accepted"),
                                    ("VR_MAX_US", "max_us", "us", "highest pulse accepted")):
        for i, n in enumerate(slots):
            cal = cals.get(n, ServoCalibration(name=n))
            is_int = field == "sign"
            v.append(Variable(f"{n}_{field}", vr[base] + i, "parameter", "fixed", "Integer" if is_int else "Real",
                              start=int(cal.sign) if is_int else float(getattr(cal, field)), unit=unit,
                              description=f"{n} calibration: {desc}"))
    return v


def variants_header() -> str:
    """variants.h: plant/model.py's deletion tables and element names, as C."""
    from plant import model

    kinds = {"joint": "mjOBJ_JOINT", "actuator": "mjOBJ_ACTUATOR"}
    slots = servo_slots()
    if slots != model.LEG_JOINTS_SEVEN_LINK or slots[:4] != model.LEG_JOINTS_FIVE_LINK:
        raise BuildError(f"vr.h SERVO_NAMES {slots} must equal plant.model.LEG_JOINTS_SEVEN_LINK {model.LEG_JOINTS_SEVEN_LINK}")
    if set(model.DELETE_FOR_ROOT) != {"boom", "planar"}:
        raise BuildError(f"plant.model.DELETE_FOR_ROOT has roots {sorted(model.DELETE_FOR_ROOT)}; the C core knows boom, planar")

    def table(name: str, rows) -> list[str]:
        for kind, _ in rows:
            if kind not in kinds:
                raise BuildError(f"plant.model deletion kind {kind!r}: the C core knows {sorted(kinds)}")
        body = ", ".join(f'{{{kinds[k]}, "{k}", "{n}"}}' for k, n in rows) or '{mjOBJ_UNKNOWN, "", ""}'
        return [f"static const VariantDeletion {name}[] = {{{body}}};", f"#define N_{name} {len(rows)}"]

    lines = ["/* Generated by fmu/plant/build.py from plant/model.py: do not edit. */",
             "#ifndef REDBOT_VARIANTS_H", "#define REDBOT_VARIANTS_H", "#include <mujoco/mujoco.h>",
             "typedef struct { mjtObj type; const char *kind; const char *name; } VariantDeletion;",
             f'#define MODEL_RESOURCE "{model.MODEL_PATH.name}"', '#define BOOM_PITCH_NUMERIC "boom_pitch_rad"',
             '#define TORSO_BODY "torso"', '#define HIP_SITE "hip"', '#define FLOOR_GEOM "floor"',
             "static const char *const FOOT_GEOMS[2] = {" + ", ".join(f'"{g}"' for g in model.FOOT_GEOMS) + "};"]
    lines += table("DELETE_FOR_BOOM", model.DELETE_FOR_ROOT["boom"])
    lines += table("DELETE_FOR_PLANAR", model.DELETE_FOR_ROOT["planar"])
    lines += table("DELETE_FOR_LOCKED_ANKLES", model.DELETE_FOR_LOCKED_ANKLES)
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def mujoco_paths() -> tuple[Path, Path]:
    """(include dir, libmujoco.so.*) of the installed mujoco wheel."""
    import mujoco

    root = Path(mujoco.__file__).resolve().parent
    libs = sorted(root.glob("libmujoco.so.*"))
    if not (root / "include" / "mujoco" / "mujoco.h").is_file() or not libs:
        raise BuildError(f"mujoco wheel at {str(root)!r} lacks include/mujoco/mujoco.h or libmujoco.so.*")
    return root / "include", libs[-1]


def build_plant_fmu(out_dir: Path, fmi_version: int = 2, config=None, fmu_name: str | None = None) -> Path:
    """Build RedBotPlant.fmu for FMI `fmi_version` (2 or 3) into out_dir; returns its path. Raises BuildError."""
    from plant.model import MODEL_PATH

    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    include, lib = mujoco_paths()
    with tempfile.TemporaryDirectory(prefix="redbot-plant-gen-") as gen:
        (Path(gen) / "variants.h").write_text(variants_header())
        sources = [*fmi_layer_sources(fmi_version), *(HERE / s for s in C_SOURCES)]
        return build_fmu(
            MODEL_NAME, sources, plant_variables(fmi_version, config), fmi_version, Path(out_dir),
            resources={MODEL_PATH.name: MODEL_PATH}, libraries=[lib], include_dirs=[FMI_LAYER_INCLUDE, HERE, Path(gen), include],
            default_step_s=DEFAULT_STEP_S, default_stop_s=DEFAULT_STOP_S, fmu_name=fmu_name,
            description="RedBot planar hobby-servo biped: MuJoCo physics and servo model (redbot-hil)",
            depends=[HERE / "vr.h", HERE / "servo.h", Path(gen) / "variants.h", *fmi_layer_headers()],
        )
