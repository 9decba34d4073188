"""The controller and the plant in one process, in lock step, without a bus: the same code on both sides as
a `redbot-hil run --mode lockstep` (controller.runtime.core.ControllerCore, plant.process.PlantRole), with
every frame through the codec as on the wire, so a run here gives the same trajectory as that HIL run.

    ClosedLoop(config, cpg=None, plant=None)     config.mode is taken as lock step
        .run(seconds, until_fall=False) -> Walk  distance, fall, pitch and height over time, energy
    Walk                                         what one walk did (figures in SI units)

Per command: the core ticks ticks_per_command times (the source gets the sensors of the last feedback) and
sends the command's frames; the plant applies the complete command at its current time, advances one
command period and answers with feedback and body state, which the core takes before the next tick.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.config import Config, fallen
from controller.cpgs import Cpg
from controller.runtime.core import ControllerCore
from plant.process import PlantRole, make_plant


class _Wire:
    """One direction of the loop: frames handed over in order (a transport's send, without a bus)."""

    def __init__(self) -> None:
        self.frames: list = []

    def send(self, raw) -> None:
        self.frames.append(raw)

    def take(self) -> list:
        out, self.frames = self.frames, []
        return out


@dataclass
class Walk:
    seconds: float                       # plant time run
    distance_m: float                    # forward position of the hip axis at the end
    fell: bool
    fell_at_s: float | None
    min_height_m: float
    max_abs_pitch_rad: float
    energy_j: float                      # sum of |torque x joint speed| over the servo joints
    diverged: bool = False               # the physics produced a non-finite state (scored as a fall)
    x_m: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)        # per command
    height_m: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    pitch_rad: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    contacts: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), bool), repr=False)

    def as_dict(self) -> dict:
        return {"seconds": round(self.seconds, 6), "distance_m": round(self.distance_m, 4), "fell": self.fell,
                "fell_at_s": self.fell_at_s, "min_height_m": round(self.min_height_m, 4),
                "max_abs_pitch_deg": round(math.degrees(self.max_abs_pitch_rad), 2),
                "energy_j": round(self.energy_j, 4), "diverged": self.diverged}


class ClosedLoop:
    def __init__(self, config: Config, cpg: Cpg | None = None, plant=None):
        from controller.runtime.role import assemble_source, build_cpg

        config = config.model_copy(update={"mode": "lockstep"})
        self.config = config
        self.cpg = cpg or build_cpg(config)
        self.plant = plant or make_plant(config)
        c = config.controller
        self._to_plant, self._to_ctrl = _Wire(), _Wire()
        source, _ = assemble_source(self.cpg, c.tick_period_s)
        self.core = ControllerCore(source, self.cpg.servo_map, self.cpg.servos, config.robot_id,
                                   c.ticks_per_command, self._to_plant.send, c.tick_period_ns,
                                   clock_ns=lambda: 0, feedback_timeout_s=c.feedback_timeout_s)
        self.plant_side = PlantRole(config, self.plant)
        self.plant_side.transport = self._to_ctrl
        self.period_s = c.command_period_s
        self.fall = config.supervisor

    def run(self, seconds: float, until_fall: bool = False) -> Walk:
        core, ps, plant = self.core, self.plant_side, self.plant
        n = int(round(seconds / self.period_s))
        xs, hs, ps_, cs = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 2), bool)
        fell_at, energy, diverged, k = None, 0.0, False, 0
        qvel_of = getattr(plant, "_dadr", None)
        for k in range(n):
            seq = None
            while seq is None:
                seq = core.tick()
            for raw in self._to_plant.take():
                cmd = ps.receive(raw)
                if cmd is None:
                    continue
                applied = ps.apply(cmd)
                st = plant.advance(self.period_s)
                ps.state = st
                ps.answer(cmd.seq, applied)
                if qvel_of is not None:
                    d = plant.data
                    energy += float(np.abs(d.actuator_force * d.qvel[qvel_of]).sum()) * self.period_s
            for raw in self._to_ctrl.take():
                core.on_raw(raw)
            st = ps.state
            xs[k], hs[k], ps_[k], cs[k] = st.x_m, st.torso_height_m, st.torso_pitch_rad, st.foot_contacts
            if not (math.isfinite(st.x_m) and math.isfinite(st.torso_height_m) and math.isfinite(st.torso_pitch_rad)):
                diverged = True
            if fell_at is None and (diverged or fallen(st.torso_height_m, st.torso_pitch_rad, self.fall)):
                fell_at = round(st.time_s, 6)
                if until_fall:
                    break
        m = k + 1
        xs, hs, ps_, cs = xs[:m], hs[:m], ps_[:m], cs[:m]
        finite = np.isfinite(hs)
        return Walk(seconds=float(ps.state.time_s), distance_m=float(xs[-1]) if math.isfinite(xs[-1]) else 0.0,
                    fell=fell_at is not None, fell_at_s=fell_at,
                    min_height_m=float(hs[finite].min()) if finite.any() else 0.0,
                    max_abs_pitch_rad=float(np.nanmax(np.abs(ps_))) if finite.any() else math.pi,
                    energy_j=energy, diverged=diverged, x_m=xs, height_m=hs, pitch_rad=ps_, contacts=cs)
