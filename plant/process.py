"""The plant role: command frames in; physics; feedback, BODY_STATE, STATUS_PLANT out.

    PlantRole(config, plant=None, seconds=None, trajectory=None, record=None)
        a bus role (bus.role.BusRole, run by common.lifecycle.run_role); without `plant` it builds the one
        config plant.kind names (plant.plants.PLANTS); `trajectory`: .npz path written at close
        .run_realtime(stop, seconds=None)   physics every plant.physics_dt_s on common.clock.Deadlines (wall clock);
                                            a command is applied at its arrival (in the step whose wall-clock
                                            slot it arrived in, also when catching up after a stall), and after
                                            that step its feedback (answering its seq) and BODY_STATE go out
        .run_lockstep(stop, seconds=None)   per complete command: apply, advance exactly one command period,
                                            answer; never advances without a command (deterministic)
        .report() -> dict                   counters, for the role report
    Trajectory()                            per-command plant state (qpos, qvel, time) for `--trajectory FILE.npz`
    servo_limits(config, servo_names)       (min_us, max_us) per plant servo, for the decoder

Input checks: the Decoder (with each servo's limits) rejects and counts a frame with an out-of-range pulse, so
such a command never completes and never reaches a servo. Watchdog (plant/watchdog.py, real time only: in lock
step plant time stands still without commands): no valid command frame for plant.watchdog_periods command periods ->
Plant.force_safe() (the configured safe state), counted, STATUS_PLANT says TRIPPED; the next command resumes,
whatever its seq (a restarted controller counts from 0 again).
ESTOP engage: every servo limp at once (force_safe(limp=True)) and commands are answered but not applied until
an ESTOP release; then the servos stay limp until a command drives them. STATUS_PLANT goes out at 10 Hz of
wall time and at once on every watchdog or ESTOP change. In lock step a repeated command (the controller's
resend after a lost feedback) is answered again with the same feedback, without advancing.
"""
from __future__ import annotations

import logging
import math
import threading
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from bus.codec import Decoder, encode, encode_feedback
from bus.frames import (
    SEQ_MOD,
    BodyStateFrame,
    Command,
    CommandAssembler,
    EStopFrame,
    Feedback,
    PlantStatusFrame,
    ProcessState,
    ServoCommandFrame,
    WatchdogState,
)
from bus.raw import RawFrame
from bus.received import received_body, received_feedback
from bus.role import BusRole
from bus.transport import TransportError
from common.clock import NS_PER_S, Deadlines, now_ns
from common.config import Config, ServoCalibration
from common.errors import UsageError
from plant.base import Plant, PlantState
from plant.watchdog import CommandWatchdog

STATUS_PERIOD_S = 0.1         # STATUS_PLANT at 10 Hz
MAX_DRAIN = 256               # frames taken per physics step at most, so a flood cannot stall physics
CATCH_UP_LIMIT_S = 0.1        # further behind the wall clock than this: skip the missed steps (counted)
SPIN_S = 0.0                  # no busy-wait before a step: sleep overshoot (~0.1 ms) is harmless to physics, and
                              # the spin would cost ~15 % of a core that the controller on the same host needs
log = logging.getLogger(__name__)
_ANGLE_MAX_RAD = math.radians(179.9)
_SAT12 = 4095
_U32 = 1 << 32


def servo_limits(config: Config, servo_names: Sequence[str]) -> tuple[tuple[float, float], ...]:
    """(min_us, max_us) of each plant servo from config.servos; a servo without a calibration gets the default one."""
    cals = {c.name: c for c in config.servos}
    return tuple((c.min_us, c.max_us) for c in (cals.get(n) or ServoCalibration(name=n) for n in servo_names))


class Trajectory:
    """Plant state after each answered command: for the determinism test and for offline checks."""

    def __init__(self) -> None:
        self.seq: list[int] = []
        self.applied_s: list[float] = []   # plant time the command was applied at
        self.time_s: list[float] = []      # plant time after the step(s) that followed
        self.qpos: list[np.ndarray] = []
        self.qvel: list[np.ndarray] = []

    def add(self, seq: int, applied_s: float, plant: Plant, state: PlantState) -> None:
        data = getattr(plant, "data", None)  # MuJoCo: the full generalised state; other plants: the joints
        self.seq.append(seq)
        self.applied_s.append(applied_s)
        self.time_s.append(state.time_s)
        self.qpos.append(np.array(data.qpos) if data is not None else state.joint_angles_rad.copy())
        self.qvel.append(np.array(data.qvel) if data is not None else state.joint_velocities_rad_s.copy())

    def save(self, path: str | Path, watchdog: CommandWatchdog | None = None) -> None:
        def rows(vectors: list) -> np.ndarray:    # no command answered: an empty (0, 0) array, still saved
            return np.array(vectors, dtype=float) if vectors else np.zeros((0, 0))

        np.savez(
            path,
            seq=np.array(self.seq, dtype=np.int64),
            applied_s=np.array(self.applied_s, dtype=float),
            time_s=np.array(self.time_s, dtype=float),
            qpos=rows(self.qpos),
            qvel=rows(self.qvel),
            watchdog_trip_s=np.array(watchdog.trips_s if watchdog else [], dtype=float),
            watchdog_resume_s=np.array(watchdog.resumes_s if watchdog else [], dtype=float),
            watchdog_last_frame_s=np.array(watchdog.trip_last_frame_s if watchdog else [], dtype=float),
        )


@dataclass
class Counters:
    commands: int = 0          # complete commands assembled
    applied: int = 0           # commands whose pulses went to the servos
    estop_dropped: int = 0     # commands answered but not applied (ESTOP latched)
    answers: int = 0           # feedback vectors sent
    answers_repeated: int = 0  # lock step: a resent command answered again
    steps: int = 0             # physics steps
    late_steps: int = 0        # real time: a step started more than one physics step after its deadline
    skipped_steps: int = 0     # real time: steps dropped after a stall (plant time fell behind wall time)
    send_errors: int = 0
    estops: int = 0


def make_plant(config: Config) -> Plant:
    """The plant config.plant.kind names (plant.plants.PLANTS); a bad model or calibration is a UsageError."""
    from plant.plants import PLANTS

    PLANTS.preflight(config.plant.kind, config)
    cls = PLANTS.load(config.plant.kind)
    try:
        return cls.from_config(config)
    except (ValueError, OSError) as e:
        raise UsageError(f"--plant {config.plant.kind}: {e}") from None


class PlantRole(BusRole):
    """One plant behind the bus; see the module docstring."""

    name = "plant"

    def __init__(self, config: Config, plant: Plant | None = None, *, seconds: float | None = None,
                 trajectory: str | None = None, record: str | None = None):
        super().__init__(config, record=record)
        self.plant = plant
        self.seconds = seconds
        self.trajectory_path = trajectory
        self.trajectory = Trajectory() if trajectory else None
        self.robot_id = config.robot_id
        command_period_s = config.controller.command_period_s
        self.watchdog = CommandWatchdog(config.plant.watchdog_periods * command_period_s)
        self.counters = Counters()
        self.estop = False
        self.mode = config.mode
        self._last_answer: tuple[int, list[RawFrame]] | None = None
        self._next_status_ns = 0
        self._wall_s = 0.0
        self._first_command_ns = 0   # arrival of the first complete command
        self._last_answer_ns = 0     # when the last answer went out
        if plant is not None:
            self._bind(plant)

    _state: PlantState | None = None

    @property
    def state(self) -> PlantState:
        """The plant's state after the last step (built on first read)."""
        if self._state is None:
            self._state = self.plant.state()
        return self._state

    @state.setter
    def state(self, st: PlantState) -> None:
        self._state = st

    def _bind(self, plant: Plant) -> None:
        self.plant = plant
        self.n_servos = len(plant.servo_names)
        self.decoder = Decoder(robot_id=self.config.robot_id, limits=servo_limits(self.config, plant.servo_names))
        self.assembler = CommandAssembler(self.n_servos)
        self.physics_dt_s = plant.physics_dt_s
        self.steps_per_command = max(1, round(self.config.controller.command_period_s / self.physics_dt_s))
        self.state = plant.state()

    # -- lifecycle ------------------------------------------------------------------------------
    def start(self) -> None:
        """The plant first (a bad model is reported before the bus is touched), then the transport."""
        if self.plant is None:
            self._bind(make_plant(self.config))
        super().start()

    def loop(self, stop) -> None:
        self.run(stop.event, self.seconds)

    def close(self) -> None:
        # the trajectory first: it is complete when the loop ends, and a transport that is slow to close
        # (the run kills a role that does not stop in time) must not cost the recorded data
        if self.trajectory is not None and self.trajectory_path:
            try:
                self.trajectory.save(self.trajectory_path, self.watchdog)
            except OSError as e:
                log.error("--trajectory %r: %s", self.trajectory_path, e.strerror or e)
                self.exit_code = 2
        try:
            super().close()
        finally:
            if self.plant is not None:
                self.plant.close()

    def summary(self, report: dict) -> str:
        return (f"stopped: {report.get('commands', 0)} commands, {report.get('steps', 0)} physics steps, "
                f"{report.get('rejected', 0)} rejected, {report.get('watchdog_events', 0)} watchdog events")

    # -- receiving ------------------------------------------------------------------------------
    def receive(self, raw: RawFrame) -> Command | None:
        """Decode one frame; handle an ESTOP; return the command it completes (or None)."""
        frame = self.decoder.decode(raw)
        if frame is None:
            return None
        if isinstance(frame, ServoCommandFrame):
            cmd = self.assembler.add(frame)
            if cmd is None and self.assembler.taken and self.mode == "realtime":
                self.watchdog.feed(self.state.time_s)     # one group of a command: its sender is alive
            if cmd is None and self.mode == "lockstep" and frame.group == 0 and self._last_answer is not None \
                    and frame.seq == self._last_answer[0]:
                self._resend_answer()
            return cmd
        if isinstance(frame, EStopFrame):
            self._estop(frame.engage)
        return None

    def _estop(self, engage: bool) -> None:
        if engage:
            self.plant.force_safe(limp=True)  # again on a repeated ESTOP: limp stays latched either way
            if not self.estop:
                self.estop = True
                self.counters.estops += 1
                self.publish_status()
        elif self.estop:
            self.estop = False
            self.publish_status()

    def apply(self, cmd: Command) -> float:
        """A complete command at the current plant time: to the servos unless ESTOP is latched. Returns that time."""
        t = self.state.time_s
        self.counters.commands += 1
        if not self._first_command_ns:
            self._first_command_ns = cmd.rx_ns or now_ns()
        if self.estop:
            self.counters.estop_dropped += 1
        else:
            enabled = None if all(cmd.enabled) else np.array(cmd.enabled, dtype=bool)    # None: every servo
            self.plant.apply_pulses(np.array(cmd.pulse_us, dtype=float), enabled, now_s=t)
            self.counters.applied += 1
        if self.mode == "realtime":
            was = self.watchdog.state
            self.watchdog.command(t)
            if was != WatchdogState.OK:  # IDLE or TRIPPED -> OK: say so at once
                self.publish_status()
        return t

    def _forget_sender(self) -> None:
        """After a watchdog trip: accept any seq next, so a restarted sender (seq from 0) is followed at once
        instead of its first 64 commands being called stale."""
        counters = self.assembler.counters
        self.assembler.flush()
        self.assembler = CommandAssembler(self.n_servos)
        self.assembler.counters = counters

    # -- sending --------------------------------------------------------------------------------
    def _send(self, raw: RawFrame) -> None:
        try:
            self.transport.send(raw)
        except TransportError:
            self.counters.send_errors += 1

    def _answer_values(self, seq: int) -> tuple[list[float], bool, bool, BodyStateFrame]:
        """The current state as the answer to seq carries it: joint angles (rad, inside +-179.9 deg),
        contacts, and BODY_STATE."""
        st = self.state
        lo, hi = -_ANGLE_MAX_RAD, _ANGLE_MAX_RAD     # min(max(a, lo), hi), NaN staying, without two calls each
        angles = [lo if a < lo else hi if a > hi else a for a in st.joint_angles_rad.tolist()]
        left, right = st.foot_contacts.tolist()
        body = BodyStateFrame(
            robot_id=self.robot_id,
            height_mm=int(min(max(round(st.torso_height_m * 1000.0), 0), 4095)),
            pitch_deg=min(max(math.degrees(st.torso_pitch_rad), -180.0), 180.0),
            x_mm=int(min(max(round(st.x_m * 1000.0), -524288), 524287)),
            contact_left=left, contact_right=right, seq=seq % SEQ_MOD,
        )
        return angles, left, right, body

    def answer(self, seq: int, applied_s: float) -> None:
        """Feedback answering seq and BODY_STATE, both from the current state."""
        angles, left, right, body = self._answer_values(seq)
        frames = encode_feedback(self.robot_id, angles, left, right, seq)
        frames.append(encode(body))
        for f in frames:
            self._send(f)
        self._last_answer = (seq % SEQ_MOD, frames)
        self._answered(seq, applied_s)

    def answer_received(self, seq: int, applied_s: float) -> tuple[Feedback, BodyStateFrame]:
        """The answer to seq as the controller's assemblers get it from answer()'s frames (bus.received), for
        the in-process loop: the same values, no bytes."""
        angles, left, right, body = self._answer_values(seq)
        fb = received_feedback(self.robot_id, angles, left, right, seq)
        self._answered(seq, applied_s)
        return fb, received_body(body)

    def _answered(self, seq: int, applied_s: float) -> None:
        self.counters.answers += 1
        self._last_answer_ns = now_ns()
        if self.trajectory is not None:
            self.trajectory.add(seq, applied_s, self.plant, self.state)

    def _resend_answer(self) -> None:
        assert self._last_answer is not None
        for f in self._last_answer[1]:
            self._send(f)
        self.counters.answers_repeated += 1

    def process_state(self) -> ProcessState:
        if self.estop:
            return ProcessState.ESTOP
        if self.mode == "realtime" and self.watchdog.state != WatchdogState.OK:
            return ProcessState.SAFE
        return ProcessState.RUNNING

    def watchdog_state(self) -> WatchdogState:
        if self.mode == "lockstep":
            return WatchdogState.OK if self.counters.commands else WatchdogState.IDLE
        return self.watchdog.state

    def publish_status(self) -> None:
        self._send(encode(PlantStatusFrame(
            robot_id=self.robot_id,
            state=int(self.process_state()),
            watchdog=int(self.watchdog_state()),
            watchdog_events=min(self.watchdog.events, _SAT12),
            rejected=min(self.decoder.rejected, _SAT12),
            sim_time_ms=int(round(self.state.time_s * 1000.0)) % _U32,
        )))

    def _status_due(self, t_ns: int) -> None:
        if t_ns >= self._next_status_ns:
            self.publish_status()
            self._next_status_ns = max(self._next_status_ns + int(STATUS_PERIOD_S * NS_PER_S), t_ns)

    # -- loops ----------------------------------------------------------------------------------
    def run_realtime(self, stop: threading.Event, seconds: float | None = None) -> None:
        """Free-run on the wall clock until stop is set or `seconds` of wall time passed."""
        dt = self.physics_dt_s
        dl = Deadlines(dt, spin_s=SPIN_S)
        start = now_ns()
        end = None if seconds is None else start + int(seconds * NS_PER_S)
        late_ns, limit_ns = dl.period_ns, int(CATCH_UP_LIMIT_S * NS_PER_S)
        self._next_status_ns = start
        c, recv = self.counters, self.transport.recv
        inbox: deque[RawFrame] = deque()
        due: list[RawFrame] = []
        while not stop.is_set():
            lateness = dl.wait()
            if lateness > late_ns:
                c.late_steps += 1
                if lateness > limit_ns:
                    c.skipped_steps += dl.skip_missed()
            for _ in range(MAX_DRAIN):
                raw = recv(0)
                if raw is None:
                    break
                inbox.append(raw)
            # a frame belongs to the step whose wall-clock slot it arrived in: when catching up after a stall,
            # frames that arrived later wait for their own step instead of all landing on the first one
            slot_end_ns = dl.deadline_ns  # end of the slot of the step about to run
            while inbox and inbox[0].timestamp_ns <= slot_end_ns:
                due.append(inbox.popleft())
            self.step_realtime(due)
            due.clear()
            t = now_ns()
            self._status_due(t)
            if end is not None and t >= end:
                break
        self._wall_s = (now_ns() - start) / NS_PER_S

    def step_realtime(self, frames: Sequence[RawFrame]) -> None:
        """One physics step of the real-time loop: the frames that arrived in its slot (a complete command is
        applied before the step), the step, the answers, the watchdog. Also walk.closedloop's real-time model."""
        answers = []
        for raw in frames:
            cmd = self.receive(raw)
            if cmd is not None:
                answers.append((cmd.seq, self.apply(cmd)))
        self.plant.step(self.physics_dt_s)
        self._state = None                  # built when read (an answer, the watchdog's time, a status)
        self.counters.steps += 1
        for seq, applied_s in answers:
            self.answer(seq, applied_s)
        if self.watchdog.check(self.plant.time_s):
            self.plant.force_safe()
            self._forget_sender()
            self.publish_status()

    def run_lockstep(self, stop: threading.Event, seconds: float | None = None) -> None:
        """One command period of physics per complete command; until stop or `seconds` of plant time."""
        period_s = self.steps_per_command * self.physics_dt_s
        start = now_ns()
        self._next_status_ns = start
        c, plant, recv = self.counters, self.plant, self.transport.recv
        while not stop.is_set():
            t = now_ns()
            self._status_due(t)
            raw = recv(min(0.05, max(0.0, (self._next_status_ns - t) / NS_PER_S)))
            if raw is None:
                continue
            cmd = self.receive(raw)
            if cmd is None:
                continue
            applied_s = self.apply(cmd)
            self.state = plant.advance(period_s)
            c.steps += self.steps_per_command
            self.answer(cmd.seq, applied_s)
            if seconds is not None and self.state.time_s >= seconds - 1e-9:
                break
        self._wall_s = (now_ns() - start) / NS_PER_S

    def run(self, stop: threading.Event, seconds: float | None = None) -> None:
        (self.run_lockstep if self.mode == "lockstep" else self.run_realtime)(stop, seconds)

    def _world(self) -> dict:
        """The disturbances the plant ran with: pushes as applied (time_s, impulse N s), slope, friction."""
        p = self.config.plant
        applied = getattr(self.plant, "pushes_applied", None)
        return {"root": p.root, "slope_deg": p.slope_deg, "friction": p.friction,
                "pushes_planned": [list(x) for x in p.pushes],
                "pushes_applied": None if applied is None else [list(x) for x in applied]}

    def report(self) -> dict:
        """What the role did. loop_*: from the first command's arrival to the last answer (in lock step: the
        closed loop's physics steps per wall second)."""
        loop_s = max(0, self._last_answer_ns - self._first_command_ns) / NS_PER_S
        out = {"mode": self.mode, "wall_s": round(self._wall_s, 4), "sim_time_s": round(self.state.time_s, 6),
               "steps_per_s": round(self.counters.steps / self._wall_s, 1) if self._wall_s > 0 else 0.0,
               "loop_wall_s": round(loop_s, 4),
               "loop_steps_per_s": round(self.counters.steps / loop_s, 1) if loop_s > 0 else 0.0,
               "estop": self.estop, "watchdog_events": self.watchdog.events, "rejected": self.decoder.rejected,
               "rejected_by_kind": {k: v for k, v in self.decoder.counters.items() if k != "ok" and v},
               "assembler": {k: v for k, v in self.assembler.counters.items() if v},
               "faults": self.transport.faults_report() if self.transport is not None else None,
               "world": self._world()}
        out.update(asdict(self.counters))
        return out
