"""The RedBot plant in MuJoCo: servo model feeding position actuators, stepped at physics_dt_s.

The servo model is plant/servo.py or its C twin (plant/native, plant.servo_code): with the C one an advance
runs all its physics steps in one C call. Both give the same trajectory bit for bit (tests/test_native_plant.py),
and the same inputs in the same order give bit-identical trajectories (single thread, no randomness).

C twin: fmu/plant/plant_core.c (tests/parity/test_plant_fmu_vs_mujoco.py).
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Literal, Sequence

import mujoco
import numpy as np

from common.config import Config
from common.robot import FOOT_GEOMS, ServoCalibration, with_defaults
from plant.base import Plant, PlantState, steps_for
from plant.disturbances import Disturbances
from plant.model import MODEL_PATH, Root, Variant, load_model
from plant.servo import LIMP, ServoArray, ServoParams

ServoCode = Literal["auto", "c", "python"]
log = logging.getLogger(__name__)
_FELL_BACK: list[str] = []


def make_servos(cals, params: ServoParams, code: ServoCode = "auto"):
    """(the servo array, "c" or "python"): servo.c through plant.native when it builds here ("auto", "c"), else
    plant/servo.py ("auto" logs why once; "c" is a ValueError naming the reason). Both give the same numbers."""
    if code not in ("auto", "c", "python"):
        raise ValueError(f"plant.servo_code {code!r}: allowed auto, c, python")
    if code != "python":
        from common.cbuild import BuildError
        from plant.native.servo import NativeServoArray

        try:
            return NativeServoArray(cals, params), "c"
        except (BuildError, OSError) as e:
            reason = str(e).splitlines()[0]
            if code == "c":
                raise ValueError(f"plant.servo_code c: the servo model's C code cannot be built here ({reason})") from None
            if not _FELL_BACK:
                _FELL_BACK.append(reason)
                log.info("servo model in Python (its C twin cannot be built here: %s)", reason)
    return ServoArray(cals, params), "python"


def servo_params_from_config(config: Config) -> ServoParams:
    """Servo-model parameters from the config: PWM rate, safe state, timeout = watchdog_periods command periods."""
    return ServoParams(
        pwm_hz=config.plant.pwm_hz,
        safe_state=config.plant.safe_state,
        timeout_s=config.plant.watchdog_periods / config.controller.command_hz,
    )


class MujocoPlant(Plant):
    """MuJoCo RedBot. Servos are ordered as the given calibrations; model servos without one get the default."""

    def __init__(
        self,
        root: Root = "boom",
        ankles_driven: bool = False,
        physics_dt_s: float = 0.001,
        calibrations: Sequence[ServoCalibration] = (),
        servo_params: ServoParams = ServoParams(),
        model_path: Path = MODEL_PATH,
        disturbances: Disturbances = Disturbances(),
        servo_code: ServoCode = "auto",
    ):
        self.variant = Variant(root=root, ankles_driven=ankles_driven, physics_dt_s=physics_dt_s)
        self.physics_dt_s = physics_dt_s
        self.model = m = load_model(self.variant, model_path)
        self.disturbances = disturbances
        m.opt.gravity[:] = disturbances.gravity()
        self.data = mujoco.MjData(m)
        d = self.data      # MjData's arrays stay where they are for its lifetime: views taken once
        self._views = (d.qpos, d.qvel, d.xmat, d.site_xpos)
        model_servos = self.variant.servo_joints
        unknown = [c.name for c in calibrations if c.name not in model_servos]
        if unknown:
            raise ValueError(f"servos {unknown} are not in the model (variant {root}, ankles_driven={ankles_driven}); it has {list(model_servos)}")
        cals = with_defaults(calibrations, model_servos)
        self.servo_names = tuple(c.name for c in cals)
        self.servos, self.servo_code = make_servos(cals, servo_params, servo_code)
        self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in self.servo_names])
        joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.servo_names]
        self._qadr = m.jnt_qposadr[joints].astype(np.intp)   # intp: int32 indices cost a cast per lookup
        self._dadr = m.jnt_dofadr[joints].astype(np.intp)
        self._bit = (1 << m.actuator_group[self._act]).astype(np.int64)
        # what the C step loop reads: the servos' qpos addresses, actuators and disable bits
        self._c_args = (np.ascontiguousarray(self._qadr, dtype=np.int32), np.ascontiguousarray(self._act, dtype=np.int32),
                        np.ascontiguousarray(self._bit, dtype=np.int64))
        self._c_ptrs = tuple(a.ctypes.data for a in self._c_args)        # kept alive by _c_args
        self._c_steps = self.servos.lib.native_plant_steps if self.servo_code == "c" else None
        self._c_model, self._c_data = m._address, self.data._address
        self._torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self._hip_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "hip")
        self._floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        m.geom_friction[self._floor, 0] = disturbances.friction
        pitch = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "root_pitch")
        if pitch >= 0 and (disturbances.assist_nm_per_rad or disturbances.assist_damping):
            m.jnt_stiffness[pitch] = disturbances.assist_nm_per_rad
            m.qpos_spring[m.jnt_qposadr[pitch]] = math.radians(disturbances.assist_pitch_deg)
            m.dof_damping[m.jnt_dofadr[pitch]] = disturbances.assist_damping
        self.pushes_applied: list[tuple[float, float]] = []   # (time_s, impulse N s) as applied
        self._feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in FOOT_GEOMS]
        self._c_feet = self.servos.lib.native_foot_contacts if self.servo_code == "c" else None
        self.reset()

    @classmethod
    def from_config(cls, config: Config, ankles_driven: bool | None = None,
                    model_path: Path = MODEL_PATH) -> "MujocoPlant":
        return cls(
            root=config.plant.root,
            ankles_driven=config.plant.ankles_driven if ankles_driven is None else ankles_driven,
            physics_dt_s=config.plant.physics_dt_s,
            calibrations=config.servos,
            servo_params=servo_params_from_config(config),
            model_path=model_path,
            disturbances=Disturbances.from_config(config),
            servo_code=config.plant.servo_code,
        )

    @property
    def time_s(self) -> float:
        return self._steps * self.physics_dt_s

    def reset(self) -> PlantState:
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        self._x0_m = float(self.data.site_xpos[self._hip_site, 0])
        self.pushes_applied = []
        self.servos.reset(self.data.qpos[self._qadr])
        self.data.ctrl[self._act] = self.servos.setpoint_rad
        self._set_power(self.servos.status != LIMP)
        return self.state()

    def apply_pulses(self, pulses_us: np.ndarray, enabled: np.ndarray | None = None, now_s: float | None = None) -> np.ndarray:
        t = self.time_s if now_s is None else float(now_s)
        if not math.isfinite(t):
            raise ValueError(f"now_s = {now_s!r}: must be a finite time")
        return self.servos.apply(pulses_us, t, enabled)

    def advance(self, dt_s: float) -> PlantState:
        self.step(dt_s)
        return self.state()

    def step(self, dt_s: float) -> None:
        n = steps_for(dt_s, self.physics_dt_s)
        m, d, servos, pdt = self.model, self.data, self.servos, self.physics_dt_s
        pushes = self.disturbances.pushes
        if self._c_steps is not None and not pushes:     # the same steps, in one call of steps.c
            self._c_steps(self._c_model, self._c_data, servos.ptr, self._steps, n, pdt, *self._c_ptrs)
            self._steps += n
            servos.after_steps()
            self._power_version = servos.power_version   # steps.c set the actuator power itself
            return
        for _ in range(n):
            t = self._steps * pdt
            setpoint, powered = servos.step(pdt, t, d.qpos[self._qadr])
            d.ctrl[self._act] = setpoint
            if servos.power_version != self._power_version:
                self._set_power(powered)
            if pushes:
                self._push(t)
            mujoco.mj_step(m, d)
            self._steps += 1

    def _push(self, t_s: float) -> None:
        f = self.disturbances.force_n(t_s)
        if f and not self.data.xfrc_applied[self._torso, 0]:
            self.pushes_applied.extend((p.time_s, p.impulse_ns) for p in self.disturbances.pushes
                                       if abs(p.time_s - t_s) < self.physics_dt_s / 2)
        self.data.xfrc_applied[self._torso, 0] = f

    def force_safe(self, limp: bool = False) -> None:
        self.servos.force_safe(limp)

    def _set_power(self, powered: np.ndarray) -> None:
        """An unpowered (limp) servo's actuator group is disabled: no torque at all."""
        self.model.opt.disableactuator = 0 if powered.all() else int(self._bit[~powered].sum())
        self._power_version = self.servos.power_version

    def foot_contacts(self) -> tuple[bool, bool]:
        """(left, right): the foot's geom touches the floor in the current contacts (in C with the C servos:
        a Python object per contact costs more than the rest of the state)."""
        if self._c_feet is not None:
            feet = self._c_feet(self._c_data, self._floor, *self._feet)
            return feet & 1 == 1, feet & 2 == 2
        return self._foot_contacts_py()

    def _foot_contacts_py(self) -> tuple[bool, bool]:
        d = self.data
        left = right = False
        if d.ncon:
            floor, (lf, rf) = self._floor, self._feet
            for g1, g2 in d.contact.geom[: d.ncon].tolist():
                other = g2 if g1 == floor else g1 if g2 == floor else None
                if other is not None:
                    left, right = left or other == lf, right or other == rf
        return left, right

    def state(self) -> PlantState:
        contacts = np.array(self.foot_contacts())
        qpos, qvel, xmat, site_xpos = self._views
        r = xmat[self._torso].tolist()  # row-major 3x3
        hip_x, _, hip_z = site_xpos[self._hip_site].tolist()
        return PlantState(
            time_s=self.time_s,
            joint_names=self.servo_names,
            joint_angles_rad=qpos[self._qadr],           # index arrays: new arrays, the caller's to keep
            joint_velocities_rad_s=qvel[self._dadr],
            foot_contacts=contacts,
            torso_height_m=hip_z,
            torso_pitch_rad=math.atan2(r[2], r[8]),
            x_m=hip_x - self._x0_m,
            servo_status=self.servos.status_names(),
            pulses_rejected=sum(self.servos.rejected.tolist()),
        )
