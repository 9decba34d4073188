"""The controller and the plant in one process without a bus: the same code on both sides as a
`redbot-hil run` (controller.runtime.core.ControllerCore, plant.process.PlantRole), with every command and
answer as its receiver gets it, so a lock-step run here gives the same trajectory as that HIL run (a
real-time one is a model of what the real-time HIL run does: real processes add their own scheduling).

    ClosedLoop(config, cpg=None, plant=None, timing=None, frames=False)
        .run(seconds, until_fall=False) -> Walk  distance, fall, pitch and height over time, energy
    Walk                                         what one walk did (figures in SI units)

timing "lockstep" (the default without faults) is `run --mode lockstep`: per command the core ticks
ticks_per_command times (the source gets the sensors of the last feedback) and sends the command; the plant
applies the complete command, advances one command period and answers, and the core takes the answer before
its next tick. The command and the answer go over as the values the receiving assemblers would build from
their frames (bus.received: the same rounding, no bytes), which keeps the controller's share of an evaluation
small; frames=True encodes and decodes every frame instead (the same walk, bit for bit).

timing "realtime" (the default when config.faults injects any) is `run` in real time on a simulated clock:
the plant steps every physics step whether a command came or not (PlantRole.step_realtime: a command is
applied in the step it arrives in, answered after it, and the watchdog runs), the core ticks on its own
period, and every frame goes through the faults of its path (bus.faults.FaultInjector, seeded), lost or
arriving later in simulated time. So a gait can be scored against what the bus does to it, deterministically.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from bus.faults import FaultInjector
from bus.raw import RawFrame
from bus.received import received_command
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
    def __init__(self, config: Config, cpg: Cpg | None = None, plant=None, timing: str | None = None,
                 frames: bool = False):
        from controller.runtime.role import assemble_source, build_cpg

        faulty = config.faults.active
        self.timing = timing or ("realtime" if faulty else "lockstep")
        if self.timing not in ("lockstep", "realtime"):
            raise ValueError(f"timing {self.timing!r}: lockstep or realtime")
        if self.timing == "lockstep" and faulty:
            raise ValueError("faults need timing realtime (in lock step a lost frame is resent, not modelled here)")
        config = config.model_copy(update={"mode": self.timing})
        self.config = config
        self.cpg = cpg or build_cpg(config)
        self.plant = plant or make_plant(config)
        c = config.controller
        self._to_plant, self._to_ctrl = _Wire(), _Wire()
        source, _ = assemble_source(self.cpg, c.tick_period_s)
        self._now_ns = 0
        self.core = ControllerCore(source, self.cpg.servo_map, self.cpg.servos, config.robot_id,
                                   c.ticks_per_command, self._to_plant.send, c.tick_period_ns,
                                   clock_ns=lambda: self._now_ns, feedback_timeout_s=c.feedback_timeout_s,
                                   command_repeat=c.command_repeat if self.timing == "realtime" else 1)
        self.plant_side = PlantRole(config, self.plant)
        self.plant_side.transport = self._to_ctrl
        self.period_s = c.command_period_s
        self.fall = config.supervisor
        f = config.faults
        self.injectors = {p: FaultInjector(p, getattr(f, p), f.seed, self.period_s) for p in ("cmd", "fb")}
        self.frames = frames or self.timing == "realtime"   # lock step: values as received, unless asked
        self._commands: list = []
        if not self.frames:
            limits, robot_id, box = self.plant_side.decoder.limits, config.robot_id, self._commands

            def deliver(pulses_us, enabled, seq, stamp_us):
                box.append(received_command(robot_id, pulses_us, enabled, seq, stamp_us, limits))
            self.core.deliver = deliver

    def run(self, seconds: float, until_fall: bool = False) -> Walk:
        n = int(round(seconds / self.period_s))
        trace = _Trace(n, self.fall, getattr(self.plant, "_dadr", None), self.plant, self.period_s)
        (self._run_realtime if self.timing == "realtime" else self._run_lockstep)(trace, n, until_fall)
        return trace.walk(self.plant_side.state.time_s)

    def _run_lockstep(self, trace: "_Trace", n: int, until_fall: bool) -> None:
        if not self.frames:
            return self._run_lockstep_received(trace, n, until_fall)
        core, ps, plant = self.core, self.plant_side, self.plant
        for _ in range(n):
            core.tick_command()
            for raw in self._to_plant.take():
                cmd = ps.receive(raw)
                if cmd is None:
                    continue
                applied = ps.apply(cmd)
                ps.state = plant.advance(self.period_s)
                ps.answer(cmd.seq, applied)
                trace.energy()
            for raw in self._to_ctrl.take():
                core.on_raw(raw)
            if trace.sample(ps.state) and until_fall:
                return

    def _run_lockstep_received(self, trace: "_Trace", n: int, until_fall: bool) -> None:
        """_run_lockstep with each command and answer handed over as its receiver assembles it from the frames
        (bus.received): the same values, without encoding and decoding them."""
        core, ps, plant, box = self.core, self.plant_side, self.plant, self._commands
        period_s = self.period_s
        for _ in range(n):
            core.tick_command()
            cmd = box.pop() if box else None
            if cmd is not None:
                applied = ps.apply(cmd)
                ps.state = plant.advance(period_s)
                core.take_answer(*ps.answer_received(cmd.seq, applied))
                trace.energy()
            if trace.sample(ps.state) and until_fall:
                return

    def _run_realtime(self, trace: "_Trace", n: int, until_fall: bool) -> None:
        """Command period by command period on simulated time (ns). A tick takes the feedback that has arrived
        by its time, then (on a period's last tick) sends the command; a physics step applies the frames that
        arrive in its slot. Commands go out on command ticks only, so a period's physics steps depend on the
        ticks up to its start alone, and a tick only on the feedback of steps that ended before it: the ticks
        up to a command tick run first (each run of them between two feedback arrivals in one call of the
        core, ControllerCore.tick_span), then the period's physics steps."""
        core, ps = self.core, self.plant_side
        cmd_f, fb_f = self.injectors["cmd"], self.injectors["fb"]
        pdt_ns = int(round(ps.physics_dt_s * 1e9))
        tick_ns = self.config.controller.tick_period_ns
        spc = ps.steps_per_command
        period_ns = core.ticks_per_command * tick_ns
        to_plant: list = []     # heaps of (arrival ns, order, frame)
        to_ctrl: list = []
        order = 0
        next_tick_ns = -(core.ticks_per_command - 1) * tick_ns   # the first command goes out at time 0

        def carry(heap, injector, frames, t_ns):
            nonlocal order
            for raw in frames:
                d = injector.decide(raw) if injector.applies(raw) else 0
                if d is not None:       # stamped on arrival, as a receiving transport does
                    order += 1
                    heapq.heappush(heap, (t_ns + d, order, RawFrame(raw.can_id, raw.data, t_ns + d)))

        for c in range(n):
            command_ns = c * period_ns
            while next_tick_ns <= command_ns:
                while to_ctrl and to_ctrl[0][0] <= next_tick_ns:
                    core.on_raw(heapq.heappop(to_ctrl)[2])
                last_ns = command_ns if not to_ctrl else min(command_ns, to_ctrl[0][0] - 1)
                span = (last_ns - next_tick_ns) // tick_ns + 1      # the ticks before the next arrival
                self._now_ns = next_tick_ns + (span - 1) * tick_ns
                core.tick_span(span)
                next_tick_ns = self._now_ns + tick_ns
            carry(to_plant, cmd_f, self._to_plant.take(), command_ns)
            for step in range(c * spc, (c + 1) * spc):
                t_ns = step * pdt_ns
                due = []
                while to_plant and to_plant[0][0] < t_ns + pdt_ns:
                    due.append(heapq.heappop(to_plant)[2])
                ps.step_realtime(due)
                carry(to_ctrl, fb_f, self._to_ctrl.take(), t_ns + pdt_ns)
            trace.energy()
            if trace.sample(ps.state) and until_fall:
                return


def abs_power_sum(force, qvel, dofs: list[int]) -> float:
    """sum |force * qvel[dofs]| (W) as numpy's float(np.abs(force * qvel[dofs]).sum()) gives it: for fewer than
    8 actuators (every RedBot) numpy adds them one after the other from 0.0, so plain floats do the same in
    a fraction of the calls."""
    if len(dofs) >= 8:
        with np.errstate(invalid="ignore", over="ignore"):
            return float(np.abs(force * qvel[dofs]).sum())
    v = qvel.tolist()
    total = 0.0
    for f, k in zip(force.tolist(), dofs):
        total += abs(f * v[k])
    return total


class _Trace:
    """The walk's state once per command period, the fall rule (common.config.fallen) and the energy."""

    def __init__(self, n: int, fall, qvel_of, plant, period_s: float):
        self.xs, self.hs, self.ps, self.cs = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 2), bool)
        self.k, self.fall, self.plant, self.period_s = 0, fall, plant, period_s
        self.qvel_of = None if qvel_of is None else [int(k) for k in qvel_of]
        self.fell_at: float | None = None
        self.diverged = False
        self.energy_j = 0.0
        self._views = None

    def energy(self) -> None:
        if self.qvel_of is not None:
            if self._views is None:      # MjData's arrays stay where they are: views taken once
                d = self.plant.data
                self._views = (d.actuator_force, d.qvel)
            force, qvel = self._views
            self.energy_j += abs_power_sum(force, qvel, self.qvel_of) * self.period_s

    def sample(self, st) -> bool:
        """Record one period's end; True when the robot fell (or the physics diverged) now."""
        k = self.k
        self.xs[k], self.hs[k], self.ps[k], self.cs[k] = st.x_m, st.torso_height_m, st.torso_pitch_rad, st.foot_contacts
        self.k += 1
        if not (math.isfinite(st.x_m) and math.isfinite(st.torso_height_m) and math.isfinite(st.torso_pitch_rad)):
            self.diverged = True
        if self.fell_at is None and (self.diverged or fallen(st.torso_height_m, st.torso_pitch_rad, self.fall)):
            self.fell_at = round(st.time_s, 6)
            return True
        return False

    def walk(self, seconds: float) -> Walk:
        m = max(self.k, 1)
        xs, hs, ps_, cs = self.xs[:m], self.hs[:m], self.ps[:m], self.cs[:m]
        finite = np.isfinite(hs)
        return Walk(seconds=float(seconds), distance_m=float(xs[-1]) if math.isfinite(xs[-1]) else 0.0,
                    fell=self.fell_at is not None, fell_at_s=self.fell_at,
                    min_height_m=float(hs[finite].min()) if finite.any() else 0.0,
                    max_abs_pitch_rad=float(np.nanmax(np.abs(ps_))) if finite.any() else math.pi,
                    energy_j=self.energy_j, diverged=self.diverged, x_m=xs, height_m=hs, pitch_rad=ps_, contacts=cs)
