"""Seed B's CPG (six-Matsuoka ring -> six CA-CMACs) as the controller's angle source: `--cpg matsuoka`.

    train_source(dt_s, config=SeedBConfig()) -> MatsuokaSource   trains the CMACs at start-up (grid search for
                                    xed/xsd, plan, ring samples, CA-CMAC training; ~1.6 s here, nothing cached)
    MatsuokaSource(model, dt_s)     .joint_names (JOINTS: left hip, knee, ankle, then right), .step() -> six
                                    CMAC joint angles (rad) one tick later, .report() -> dict for the run report
    SERVO_MAP / servo_map(root)     joint -> RedBot servo (gain, offset_deg), for controller.runtime.core.ServoMapper
    six_servos(servos)              the config's servos plus default calibrations for any of the six RedBot
                                    servos it does not name, appended in the plant's order (common.robot.with_defaults,
                                    as the plants do), so both ends agree on the six-servo codec group order

Per tick the source does what `controller.matsuoka.seedb.CmacGaitStepper` does (same RK4 of the ring from the same start
state, same CMAC inputs) but reads each CMAC from a table of its outputs at all Q x Q quantisation levels, built once
after training: a CMAC's output depends only on the quantised input, so the table gives the same angles as
`SeedBModel.angles_from_state` for a fraction of the cost (a dict lookup per cell is too slow for a 1 kHz tick;
docs/reproduction-seedb.md). Untrained cells (addressed at run time, never trained: output 0 from them) and inputs outside
the training range are counted per tick in `report()`, never silent.

Mapping onto the RedBot (the seven-link biped of seed B is adult-sized, SEED-NOTES 6.6; the RedBot is ~1/5 of it):
only the planned joint ANGLES are carried over, not the lengths, so the RedBot's step is the seed's step scaled by
its leg length (~0.17 m vs 0.80 m), and the cycle keeps the seed's 2 Tc = 2 s. Conventions (gaitplan vs
plant/models/redbot.xml): hip flexion + in both, but the plan's trunk is upright and the boom holds the RedBot's torso
15 deg forward, so the servo hip angle is the planned one + 15 deg (the thigh keeps the planned angle to the vertical);
knee flexion + in both; the plan's ankle is plantarflexion +, the RedBot's dorsiflexion +, so gain -1. With the
default plan every angle stays inside the servo limits (+-80 deg) and the joint ranges (hip +-80, knee -10..80,
ankle +-45 deg); `report()["limits"]` gives the commanded range per servo against both, measured over one cycle.
"""
from __future__ import annotations

import math
import time

import numpy as np

from common.robot import (
    BOOM_PITCH_DEG,
    SEVEN_LINK_SERVOS,
    Calibrations,
    ServoCalibration,
    joint_range_deg,
    with_defaults,
)
from controller.cpgs import ServoMap
from controller.matsuoka import oscillator as mk
from controller.matsuoka import ring as rg
from controller.matsuoka import seedb as sb
from controller.matsuoka import stability as st
from controller.matsuoka.gaitplan import JOINTS, cycle_times, plan_gait
from controller.matsuoka.zmp import grid_search

_GAIN = {"hip": 1.0, "knee": 1.0, "ankle": -1.0}


def servo_map(root: str = "boom") -> dict[str, ServoMap]:
    """Seed B joint -> RedBot servo. Hip offset = the boom's torso pitch (planar root: 0, the seed's upright trunk)."""
    hip_offset = BOOM_PITCH_DEG if root == "boom" else 0.0
    out = {}
    for j in JOINTS:
        kind = j.split("_")[1]
        out[j] = ServoMap(j, _GAIN[kind], hip_offset if kind == "hip" else 0.0)
    return out


SERVO_MAP = servo_map("boom")


def six_servos(servos) -> tuple[ServoCalibration, ...]:
    """The configured calibrations plus a default one for each RedBot servo not named (ankles driven)."""
    return with_defaults(servos, SEVEN_LINK_SERVOS)


KIMURA: dict[str, tuple[float, float, float, str]] = {
    "contact": (0.0, -2.0, 2.0, "feed into a hip oscillator while its foot is down (+: towards extension)"),
    "pitch": (0.0, -5.0, 5.0, "feed into both hip oscillators per rad of torso pitch error (vestibulospinal)"),
    "pitch_ref_deg": (0.0, -40.0, 40.0, "torso pitch the vestibulospinal feed holds"),
}


class Kimura:
    """Sensory feed into the ring (Fukuoka, Kimura and Cohen 2003, as FEEDBACK-NOTES P1/P2 adapt them): the
    foot contact (the tonic stretch reflex's stance signal) and the torso pitch, push-pull on each hip's
    oscillator; zero gains: no feed."""

    def __init__(self, gains: dict | None = None):
        gains = dict(gains or {})
        unknown = set(gains) - set(KIMURA)
        if unknown:
            raise ValueError(f"kimura gains {sorted(unknown)}: allowed: {', '.join(KIMURA)}")
        for name, (default, low, high, _) in KIMURA.items():
            v = float(gains.get(name, default))
            if not (math.isfinite(v) and low <= v <= high):
                raise ValueError(f"kimura gain {name} = {v!r}: must be in [{low}, {high}]")
            setattr(self, name, v)

    def __bool__(self) -> bool:
        return bool(self.contact or self.pitch)

    def feed(self, sensors, joints) -> np.ndarray | None:
        if sensors is None:
            return None
        ext = np.zeros(len(joints))
        pitch_err = sensors.torso_pitch_rad - math.radians(self.pitch_ref_deg)
        for i, j in enumerate(joints):
            side, kind = j.split("_")
            if kind == "hip":
                down = sensors.contact_left if side == "left" else sensors.contact_right
                ext[i] = -self.contact * down - self.pitch * pitch_err
        return ext

    def to_dict(self) -> dict:
        return {n: getattr(self, n) for n in KIMURA}


class _CmacTable:
    """One trained CMAC's outputs at every quantisation level (Q x Q), and how many of its cells are untrained."""

    def __init__(self, cmac) -> None:
        q = cmac.config.levels
        if cmac.lo.size != 2:
            raise ValueError(f"CMAC input has {cmac.lo.size} dimensions; the table needs 2")
        grid = np.stack(np.meshgrid(np.arange(q), np.arange(q), indexing="ij"), axis=-1).reshape(-1, 2)
        x = cmac.lo + (grid + 0.5) / q * (cmac.hi - cmac.lo)          # the centre of each level
        levels, _ = cmac.quantise(x)
        if not np.array_equal(levels, grid):
            raise RuntimeError("CMAC level centres do not quantise back to their levels")
        slots, _ = cmac.address(x)
        y, _ = cmac.predict_slots(slots, np.zeros(len(x), dtype=bool))
        self.y = y.reshape(q, q)
        self.untrained = (slots < 0).sum(axis=1).reshape(q, q)       # every stored cell was trained (cmac.py)


class MatsuokaSource:
    """The seed B CPG stepped one controller tick at a time; see the module docstring."""

    def __init__(self, model: sb.SeedBModel, dt_s: float, train_s: float = 0.0) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"tick period {dt_s!r} s must be > 0")
        self.model = model
        self.dt_s = float(dt_s)
        self.train_s = train_s
        self.joint_names = list(JOINTS)
        self.x = np.array(model.ring_x0, dtype=float)
        self._a = rg.coupling_matrix(model.ring)
        self._sub = max(1, math.ceil(self.dt_s / st.default_dt_s(model.ring.osc) - 1e-9))
        tables = [_CmacTable(c) for c in model.cmacs]
        self._y = np.stack([t.y for t in tables])
        self._untrained = np.stack([t.untrained for t in tables])
        self._lo = np.stack([c.lo for c in model.cmacs])
        self._span = np.stack([c.hi - c.lo for c in model.cmacs])
        self._q = model.cmacs[0].config.levels
        self._rows = np.arange(len(tables))
        self.limits_report: dict | None = None     # limits(...) as measured at start-up, for report()
        self.kimura = Kimura()
        self.ticks = 0
        self.untrained_cell_hits = 0
        self.ticks_with_untrained = 0
        self.out_of_range = 0

    @property
    def t_s(self) -> float:
        return self.ticks * self.dt_s

    def step(self, sensors=None) -> np.ndarray:
        """Advance the ring one tick (with Kimura's feedback into it when it has gains and sensors); the six
        CMAC joint angles (rad, JOINTS order) at the new time."""
        rp = self.model.ring
        ext = self.kimura.feed(sensors, self.joint_names) if self.kimura else None
        self.x = mk.network_rk4(rp.osc, self.x, self._a, self.dt_s / self._sub, self._sub,
                                record_every=self._sub, external=ext)[-1]
        self.ticks += 1
        inp = sb.cmac_inputs(self.x[None], rp, self.model.cmac_input)[:, 0]      # (6, 2)
        u = (inp - self._lo) / self._span
        if np.any((u < 0) | (u > 1) | ~np.isfinite(u)):
            self.out_of_range += 1
        q = np.minimum(np.floor(np.clip(np.nan_to_num(u, nan=0.0), 0.0, 1.0) * self._q).astype(np.int64),
                       self._q - 1)
        hits = int(self._untrained[self._rows, q[:, 0], q[:, 1]].sum())
        if hits:
            self.untrained_cell_hits += hits
            self.ticks_with_untrained += 1
        return self._y[self._rows, q[:, 0], q[:, 1]]

    def limits(self, servo_map_: dict, servos) -> dict:
        """Servo angle range (deg) commanded over one ring cycle per servo, against the servo's pulse limits and
        the RedBot joint range; `clamped_samples` = samples outside the servo limits (the pulse is clamped)."""
        probe = MatsuokaSource(self.model, self.dt_s)
        n = int(round(self.model.ring_period_s / self.dt_s))
        angles = np.degrees(np.stack([probe.step() for _ in range(n)], axis=1))
        cal = Calibrations(servos)
        lo_deg, hi_deg = cal.angle_range_deg()
        out = {}
        for j, name in enumerate(self.joint_names):
            m = servo_map_[name]
            if m.servo not in cal.names:
                continue
            k = cal.names.index(m.servo)
            a = m.gain * angles[j] + m.offset_deg
            jr = joint_range_deg(name)
            out[m.servo] = {"commanded_deg": [round(float(a.min()), 2), round(float(a.max()), 2)],
                            "servo_limits_deg": [round(float(lo_deg[k]), 2), round(float(hi_deg[k]), 2)],
                            "joint_range_deg": list(jr),
                            "clamped_samples": int(np.sum((a < lo_deg[k]) | (a > hi_deg[k]))),
                            "outside_joint_range_samples": int(np.sum((a < jr[0]) | (a > jr[1])))}
        return out

    def report(self) -> dict:
        return {"cpg": "matsuoka", "train_s": round(self.train_s, 3), "ticks": self.ticks,
                "ring_period_s": self.model.ring_period_s, "cmac_input": self.model.cmac_input,
                "untrained_cell_hits": self.untrained_cell_hits, "ticks_with_untrained": self.ticks_with_untrained,
                "out_of_range_ticks": self.out_of_range, "limits": self.limits_report}


def train_model(config: sb.SeedBConfig = sb.SeedBConfig()) -> sb.SeedBModel:
    """The part of the seed B pipeline a controller needs: oscillation check, xed/xsd grid search, the planned
    cycle, the ring's two cycles and the CA-CMACs (no conventional CMAC, no ZMP reports, no plots)."""
    osc = (rg.RingParams() if config.ring is None else config.ring).osc
    verdict = st.check_oscillation(osc)
    if not verdict.ok:
        raise sb.SeedBError(f"the oscillator does not oscillate: {verdict.why}")
    rp = config.ring_params()
    gp = grid_search(config.gait, config.grid_n, sb.N_CYCLE, config.convention, config.include_inertia,
                     config.grid_refine).best
    planned = plan_gait(gp, cycle_times(gp, sb.N_CYCLE))
    model, _, _, _ = sb.train_model(gp, rp, planned, config, sb.ring_samples(rp, config.seed), True)
    return model


def train_source(dt_s: float, config: sb.SeedBConfig = sb.SeedBConfig()) -> MatsuokaSource:
    """Train at start-up (timed: `train_s`) and wrap the model as a per-tick source."""
    t0 = time.perf_counter()
    model = train_model(config)
    src = MatsuokaSource(model, dt_s)
    src.train_s = time.perf_counter() - t0
    return src


def preflight(config) -> None:
    """--cpg matsuoka trains its own CMACs: a parameter file is an IFA network's and is refused."""
    from common.errors import UsageError

    if config.controller.params is not None:
        raise UsageError(f"--params {config.controller.params}: an IFA parameter file; "
                         "--cpg matsuoka trains its own CMACs")


def build(config):
    """--cpg matsuoka (controller.cpgs): train seed B's CMACs now (timed, logged) into a Cpg of six servos."""
    import logging

    from common.errors import UsageError
    from controller.cpgs import Cpg
    from controller.feedback import feedback_from_dict

    preflight(config)
    fb = dict(config.controller.feedback)
    try:
        reflexes, startup = feedback_from_dict({k: v for k, v in fb.items() if k != "kimura"}, "controller.feedback")
        kimura = Kimura(fb.get("kimura"))
    except ValueError as e:
        raise UsageError(f"config key 'controller.feedback': {e}") from None
    try:
        source = train_source(config.controller.tick_period_s)
    except (sb.SeedBError, ValueError) as e:
        raise UsageError(f"--cpg matsuoka: {e}") from None
    smap, servos = servo_map(config.plant.root), six_servos(config.servos)
    source.limits_report = source.limits(smap, servos)
    source.kimura = kimura
    logging.getLogger(__name__).info(
        "seed B CA-CMACs trained in %.2f s (ring period %.3f s, servos %s)", source.train_s,
        source.model.ring_period_s, ", ".join(s.name for s in servos))
    return Cpg(source=source, servo_map=smap, servos=servos, report=source.report, reflexes=reflexes, startup=startup)
