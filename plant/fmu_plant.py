"""The RedBot plant as an FMU (RedBotPlant.fmu, FMI 2.0 or 3.0 co-simulation) through fmpy: same interface as
MujocoPlant (plant.base.Plant), so `python -m plant --plant fmu:PATH` closes the loop with the controller unchanged.

The FMU runs in command_mode 1 (counted): apply_pulses marks a command, the next advance() sends it (pulse inputs,
enabled flags, command_seq + 1) and the FMU applies it at the start of that doStep, at the current plant time, as
MujocoPlant.apply_pulses does. Pulses that are not finite or outside [min_us, max_us] are refused and counted here
(the FMU would refuse them too, with fmi2Error); they never reach the FMU. Two commands between two advances: the
later one's valid pulses win per servo (the Python plant queues both with the same due time, so the later one wins
too, except at the dead-band edge). force_safe drops a command not yet sent and forces the safe state at the next
doStep, before any later command.

Calls go straight to the FMU's C functions through fmpy's loaded library with preallocated ctypes arrays (one call
per type per step), so the FMU's step rate is close to the native plant's (bench/bench_fmu_plant.py).
"""
from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Sequence

import numpy as np

from common.config import Config
from common.errors import UsageError
from common.robot import Calibrations, ServoCalibration, servos_for, with_defaults
from plant.base import Plant, PlantState, steps_for
from plant.servo import STATUS_NAMES, ServoParams

ROOT_CODES = {"boom": 0, "planar": 1}


class FmuError(ValueError):
    """The FMU could not be loaded or an FMI call failed; the message carries the FMU's own logged reason."""


def servo_params_for(config: Config) -> ServoParams:
    """Servo parameters from the config (the rule of plant.mujoco_plant.servo_params_from_config, without MuJoCo)."""
    return ServoParams(pwm_hz=config.plant.pwm_hz, safe_state=config.plant.safe_state,
                       timeout_s=config.plant.watchdog_periods / config.controller.command_hz)


class FmuPlant(Plant):
    """RedBotPlant.fmu behind plant.base.Plant. Servos are ordered as the given calibrations; model servos without
    one get the default calibration (as MujocoPlant)."""

    def __init__(
        self,
        fmu_path: str | Path,
        root: str = "boom",
        ankles_driven: bool = False,
        physics_dt_s: float = 0.001,
        calibrations: Sequence[ServoCalibration] = (),
        servo_params: ServoParams = ServoParams(),
        instance_name: str = "redbot_plant",
    ):
        from fmpy import extract

        self.messages: list[tuple[int, str, str]] = []   # (status, category, message) the FMU logged
        self._fmu = None
        self._unzip: str | None = None
        self._initialized = False
        path = Path(fmu_path)
        md = read_fmu(path)
        if root not in ROOT_CODES:
            raise FmuError(f"root = {root!r}: allowed {list(ROOT_CODES)}")
        if not (0.0 < physics_dt_s <= 0.01):
            raise FmuError(f"physics_dt_s = {physics_dt_s!r}: must be in (0, 0.01]")
        self.fmu_path = path
        self.fmi_version = int(md.fmiVersion[0])
        self.physics_dt_s = float(physics_dt_s)
        self._root, self._ankles, self._servo_params = root, bool(ankles_driven), servo_params
        self._vr = {v.name: v.valueReference for v in md.modelVariables}

        model_servos = servos_for(ankles_driven)
        unknown = [c.name for c in calibrations if c.name not in model_servos]
        if unknown:
            raise FmuError(f"servos {unknown} are not in the model (root {root}, ankles_driven={ankles_driven}); "
                           f"it has {list(model_servos)}")
        self._cals = with_defaults(calibrations, model_servos)
        self.servo_names = tuple(c.name for c in self._cals)
        self.n = n = len(self.servo_names)
        self._cal = Calibrations(self._cals)
        needed = [f"{s}_{k}" for s in self.servo_names for k in ("pulse_us", "enabled", "angle_rad", "velocity_rad_s", "status")]
        needed += ["command_seq", "force_safe", "command_mode", "left_foot_contact", "right_foot_contact",
                   "torso_height_m", "torso_pitch_rad", "x_m", "pulses_rejected"]
        missing = [k for k in needed if k not in self._vr]
        if missing:
            raise FmuError(f"fmu_path {str(path)!r}: not a RedBotPlant FMU (no variables {missing[:5]})")

        self._unzip = tempfile.mkdtemp(prefix="redbot-fmu-")
        try:
            extract(str(path), unzipdir=self._unzip)
            self._load(md, instance_name)
        except FmuError:
            self.close()
            raise
        except Exception as e:  # a missing or unloadable binary
            self.close()
            raise FmuError(f"fmu_path {str(path)!r}: cannot load the FMU: {e}{self._last_message()}") from None

        vr = self._vr
        u32 = ctypes.c_uint
        self._real_out_vr = (u32 * (2 * n + 3))(*[vr[f"{s}_angle_rad"] for s in self.servo_names],
                                                *[vr[f"{s}_velocity_rad_s"] for s in self.servo_names],
                                                vr["torso_height_m"], vr["torso_pitch_rad"], vr["x_m"])
        self._real_out = (ctypes.c_double * (2 * n + 3))()
        self._int_out_vr = (u32 * (n + 1))(*[vr[f"{s}_status"] for s in self.servo_names], vr["pulses_rejected"])
        self._int_out = (self._Int * (n + 1))()
        self._bool_out_vr = (u32 * 2)(vr["left_foot_contact"], vr["right_foot_contact"])
        self._bool_out = (self._Bool * 2)()
        self._pulse_vr = (u32 * n)(*[vr[f"{s}_pulse_us"] for s in self.servo_names])
        self._pulse_in = (ctypes.c_double * n)()
        self._enabled_vr = (u32 * n)(*[vr[f"{s}_enabled"] for s in self.servo_names])
        self._enabled_in = (self._Bool * n)()
        self._cmd_vr = (u32 * 2)(vr["command_seq"], vr["force_safe"])
        self._cmd_in = (self._Int * 2)()
        self.reset()

    @classmethod
    def from_config(cls, config: Config, ankles_driven: bool | None = None) -> "FmuPlant":
        if not config.plant.fmu_path:
            raise FmuError("plant.fmu_path: needed for plant.kind = 'fmu'")
        ankles = config.plant.ankles_driven if ankles_driven is None else ankles_driven
        return cls(config.plant.fmu_path, root=config.plant.root, ankles_driven=ankles,
                   physics_dt_s=config.plant.physics_dt_s, calibrations=config.servos,
                   servo_params=servo_params_for(config))

    # --- FMU life cycle -------------------------------------------------------------------------------------------

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        self.messages.append((int(status), (category or b"").decode(errors="replace"),
                              (message or b"").decode(errors="replace")))
        del self.messages[:-100]

    def _last_message(self) -> str:
        errors = [m for s, _, m in self.messages if s >= 2]
        return f" (FMU: {errors[-1]})" if errors else ""

    def _load(self, md, instance_name: str) -> None:
        ident = md.coSimulation.modelIdentifier
        if self.fmi_version == 2:
            from fmpy import fmi2

            self._fmu = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=self._unzip, modelIdentifier=ident,
                                       instanceName=instance_name)
            cb = fmi2.fmi2CallbackFunctions()
            cb.logger = fmi2.fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: self._log(status, cat, msg))
            cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
            cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
            try:
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(cb))   # formats the FMU's printf-style message in C
            except Exception:  # pragma: no cover - fmpy without its logging helper: messages unformatted
                pass
            self._callbacks = cb
            self._Int, self._Bool = fmi2.fmi2Integer, fmi2.fmi2Boolean
            f = self._fmu
            self._get_real, self._get_int, self._get_bool = f.fmi2GetReal, f.fmi2GetInteger, f.fmi2GetBoolean
            self._set_real, self._set_int, self._set_bool = f.fmi2SetReal, f.fmi2SetInteger, f.fmi2SetBoolean
        elif self.fmi_version == 3:
            from fmpy import fmi3

            self._fmu = fmi3.FMU3Slave(guid=md.guid, unzipDirectory=self._unzip, modelIdentifier=ident,
                                       instanceName=instance_name)
            self._log_cb = lambda env, status, cat, msg: self._log(status, cat, msg)
            self._Int, self._Bool = fmi3.fmi3Int32, fmi3.fmi3Boolean
            f = self._fmu
            self._get_real, self._get_int, self._get_bool = f.fmi3GetFloat64, f.fmi3GetInt32, f.fmi3GetBoolean
            self._set_real, self._set_int, self._set_bool = f.fmi3SetFloat64, f.fmi3SetInt32, f.fmi3SetBoolean
        else:
            raise FmuError(f"fmu_path {str(self.fmu_path)!r}: FMI version {md.fmiVersion}: allowed 2.0, 3.0")
        self._instantiate()

    def _instantiate(self) -> None:
        try:
            if self.fmi_version == 2:
                self._fmu.instantiate(callbacks=self._callbacks)
            else:
                self._fmu.instantiate(logMessage=self._log_cb)
        except Exception as e:
            raise FmuError(f"fmu_path {str(self.fmu_path)!r}: {e}{self._last_message()}") from None

    def _call(self, what: str, fn, *args):
        """Run one FMI call; a failing status becomes FmuError with the FMU's logged reason."""
        try:
            return fn(*args)
        except Exception as e:
            raise FmuError(f"FMU {what} failed: {e}{self._last_message()}") from None

    def _set_start_values(self) -> None:
        vr, sp = self._vr, self._servo_params
        reals = {"physics_dt_s": self.physics_dt_s, "pwm_hz": sp.pwm_hz, "speed_rad_s": sp.speed_rad_s,
                 "deadband_us": sp.deadband_us, "delay_s": sp.delay_s, "timeout_s": sp.timeout_s}
        ints = {"root": ROOT_CODES[self._root], "safe_state": 1 if sp.safe_state == "limp" else 2,
                "queue_len": sp.queue_len, "command_mode": 1}
        bools = {"ankles_driven": self._ankles}
        for c in self._cals:
            reals.update({f"{c.name}_centre_us": c.centre_us, f"{c.name}_us_per_deg": c.us_per_deg,
                          f"{c.name}_min_us": c.min_us, f"{c.name}_max_us": c.max_us})
            bools[f"{c.name}_reversed"] = c.sign == -1
        f = self._fmu
        set_real, set_int = (f.setReal, f.setInteger) if self.fmi_version == 2 else (f.setFloat64, f.setInt32)
        self._call("set parameters", set_real, [vr[k] for k in reals], list(reals.values()))
        self._call("set parameters", set_int, [vr[k] for k in ints], list(ints.values()))
        self._call("set parameters", f.setBoolean, [vr[k] for k in bools], list(bools.values()))

    def _initialize(self) -> None:
        f = self._fmu
        self._set_start_values()
        if self.fmi_version == 2:
            self._call("setupExperiment", f.setupExperiment, None, 0.0)
            self._call("enterInitializationMode", f.enterInitializationMode)
        else:
            self._call("enterInitializationMode", f.enterInitializationMode, None, 0.0)
        self._call("exitInitializationMode", f.exitInitializationMode)
        self._initialized = True

    # --- Plant interface ------------------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self._steps * self.physics_dt_s

    def reset(self) -> PlantState:
        if self._fmu is None:
            raise FmuError("FmuPlant is closed")
        if self._initialized:
            self._call("reset", self._fmu.reset)
            self._initialized = False
        self._initialize()
        self._steps = 0
        self._seq = 0
        self._rejected_here = 0
        self._pending = False
        self._pending_pulses = np.zeros(self.n)
        self._pending_valid = np.zeros(self.n, dtype=bool)
        self._force = 0
        self._sent_force = False   # a force_safe went out with the last doStep: clear it with the next one
        self._state = self._read_state()
        return self._state

    def apply_pulses(self, pulses_us: np.ndarray, enabled: np.ndarray | None = None, now_s: float | None = None) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            pulses = np.asarray(pulses_us, dtype=float)
            if pulses.shape != (self.n,):
                raise ValueError(f"pulses_us: expected shape ({self.n},) for servos {list(self.servo_names)}, got {pulses.shape}")
            if enabled is None:
                send = np.ones(self.n, dtype=bool)
            else:
                e = np.asarray(enabled, dtype=float)
                if e.shape != (self.n,):
                    raise ValueError(f"enabled: expected shape ({self.n},) for servos {list(self.servo_names)}, got {e.shape}")
                send = e != 0.0
            valid = send & self._cal.accepts(pulses)
        if now_s is not None:
            t = float(now_s)
            if not math.isfinite(t):
                raise ValueError(f"now_s = {now_s!r}: must be a finite time")
            if abs(t - self.time_s) > 1e-9:
                raise ValueError(f"now_s = {now_s!r}: the FMU plant applies a command at its current time {self.time_s!r} s")
        self._rejected_here += int((send & ~valid).sum())
        if valid.any():
            self._pending_pulses = np.where(valid, pulses, self._pending_pulses)
            self._pending_valid = self._pending_valid | valid if self._pending else valid.copy()
            self._pending = True
        return valid

    def force_safe(self, limp: bool = False) -> None:
        self._pending = False
        self._force = max(self._force, 2 if limp else 1)

    def advance(self, dt_s: float) -> PlantState:
        steps_for(dt_s, self.physics_dt_s)  # ValueError for a step that is not a whole multiple
        if self._fmu is None:
            raise FmuError("FmuPlant is closed")
        c = self._fmu.component
        n = self.n
        if self._pending:
            for i in range(n):
                self._pulse_in[i] = self._pending_pulses[i] if self._pending_valid[i] else self._cal.min_us[i]
                self._enabled_in[i] = bool(self._pending_valid[i])
            self._seq += 1
            self._call("set pulses", self._set_real, c, self._pulse_vr, n, self._pulse_in, *self._nv(n))
            self._call("set enabled", self._set_bool, c, self._enabled_vr, n, self._enabled_in, *self._nv(n))
        self._cmd_in[0], self._cmd_in[1] = self._seq, self._force
        if self._pending or self._force or self._sent_force:
            self._call("set command", self._set_int, c, self._cmd_vr, 2, self._cmd_in, *self._nv(2))
        self._sent_force = bool(self._force)
        self._pending, self._force = False, 0
        t = self.time_s
        if self.fmi_version == 2:
            self._call("doStep", self._fmu.fmi2DoStep, c, t, float(dt_s), 1)
        else:
            self._call("doStep", self._fmu.doStep, t, float(dt_s))
        self._steps += steps_for(dt_s, self.physics_dt_s)
        self._state = self._read_state()
        return self._state

    def _nv(self, n: int) -> tuple:
        return () if self.fmi_version == 2 else (n,)

    def _read_state(self) -> PlantState:
        c, n = self._fmu.component, self.n
        self._call("get outputs", self._get_real, c, self._real_out_vr, 2 * n + 3, self._real_out, *self._nv(2 * n + 3))
        self._call("get outputs", self._get_int, c, self._int_out_vr, n + 1, self._int_out, *self._nv(n + 1))
        self._call("get outputs", self._get_bool, c, self._bool_out_vr, 2, self._bool_out, *self._nv(2))
        r = np.frombuffer(self._real_out, dtype=np.float64).copy()
        ints = list(self._int_out)
        return PlantState(
            time_s=self.time_s,
            joint_names=self.servo_names,
            joint_angles_rad=r[:n],
            joint_velocities_rad_s=r[n:2 * n],
            foot_contacts=np.array([bool(self._bool_out[0]), bool(self._bool_out[1])]),
            torso_height_m=float(r[2 * n]),
            torso_pitch_rad=float(r[2 * n + 1]),
            x_m=float(r[2 * n + 2]),
            servo_status=tuple(STATUS_NAMES[s] for s in ints[:n]),
            pulses_rejected=int(ints[n]) + self._rejected_here,
        )

    def state(self) -> PlantState:
        return self._state

    def close(self) -> None:
        """Terminate and free the FMU instance, remove the extracted files (safe to call twice)."""
        f, self._fmu = self._fmu, None
        if f is not None:
            try:
                if self._initialized:
                    f.terminate()
            except Exception:
                pass  # freeing below is what matters; the FMU already logged why terminate failed
            try:
                f.freeInstance()
            except Exception:
                pass
            self._initialized = False
        if self._unzip is not None:
            shutil.rmtree(self._unzip, ignore_errors=True)
            self._unzip = None

    def __del__(self) -> None:  # an instance dropped without close(): do not leak the FMU or its files
        try:
            self.close()
        except Exception:
            pass


def read_fmu(path: Path):
    """The model description of a co-simulation FMU file; FmuError says what is wrong with the file."""
    from fmpy import read_model_description

    if not path.is_file():
        raise FmuError(f"fmu_path {str(path)!r}: no such file")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"fmu_path {str(path)!r}: not an FMU (not a zip archive)")
    try:
        md = read_model_description(str(path))
    except Exception as e:  # fmpy raises plain Exceptions for a bad archive or XML
        raise FmuError(f"fmu_path {str(path)!r}: cannot read modelDescription.xml: {e}") from None
    if md.coSimulation is None:
        raise FmuError(f"fmu_path {str(path)!r}: not a co-simulation FMU")
    return md


def preflight(config: Config) -> None:
    """plant.kind = "fmu": plant.fmu_path names a readable co-simulation FMU."""
    if not config.plant.fmu_path:
        raise UsageError("--plant fmu:PATH: plant.fmu_path is not set")
    if not Path(config.plant.fmu_path).is_file():
        raise UsageError(f"--plant fmu:{config.plant.fmu_path}: file {config.plant.fmu_path!r} does not exist")
    try:
        read_fmu(Path(config.plant.fmu_path))
    except FmuError as e:
        raise UsageError(f"--plant fmu:{config.plant.fmu_path}: {e}") from None
