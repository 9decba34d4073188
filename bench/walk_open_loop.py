"""Open-loop walking check of the MuJoCo RedBot: a CPG-like sinusoidal gait sent through the servo model.

Hips sinusoidal (left/right 180 deg apart), knees a phase-lagged half-wave that flexes during swing; pulses are
sent at the PWM frame rate as a controller would. Prints distance, fell and simulated steps per second.
    .venv/bin/python bench/walk_open_loop.py [--root boom|planar|both] [--gait sine|human] [--seconds 20] [--freq HZ]
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from common.robot import FIVE_LINK_SERVOS
from plant.mujoco_plant import MujocoPlant


@dataclass(frozen=True)
class Gait:
    """Open-loop gait, angles in degrees (controller convention: hip and knee flexion +)."""

    freq_hz: float = 1.25
    hip_mean_deg: float = 15.0
    hip_amp_deg: float = 20.0       # hip -5..+35 deg
    knee_max_deg: float = 60.0      # knee 0..60 deg
    knee_lag_deg: float = -60.0     # knee half-wave phase lag after the start of hip flexion; < 0: knee leads (as in humans)
    knee_width: float = 0.5         # fraction of the cycle the knee is flexed
    ramp_s: float = 1.0             # amplitudes ramp up from standing over this time

    def angles_deg(self, t_s: float) -> np.ndarray:
        """[left_hip, right_hip, left_knee, right_knee] at time t_s."""
        s = min(1.0, t_s / self.ramp_s) if self.ramp_s > 0 else 1.0
        out = np.empty(4)
        for leg, offset in enumerate((0.0, math.pi)):
            phase = 2 * math.pi * self.freq_hz * t_s + offset
            # hip flexes (swing) while sin rises: phase in (-pi/2, pi/2) mod 2 pi
            out[leg] = s * (self.hip_mean_deg + self.hip_amp_deg * math.sin(phase))
            u = ((phase + math.pi / 2 - math.radians(self.knee_lag_deg)) / (2 * math.pi)) % 1.0  # 0 at swing start
            out[2 + leg] = s * self.knee_max_deg * (math.sin(math.pi * u / self.knee_width) if u < self.knee_width else 0.0)
        return out


@dataclass(frozen=True)
class ProfileGait:
    """A measured one-cycle profile (controller.spiking.gaitdata.GaitProfile, e.g. the bundled human curve) played open loop,
    left and right half a cycle apart."""

    percent: tuple[float, ...] = field(repr=False)
    hip_deg: tuple[float, ...] = field(repr=False)
    knee_deg: tuple[float, ...] = field(repr=False)
    freq_hz: float = 1.5
    ramp_s: float = 1.0

    @classmethod
    def human(cls, freq_hz: float = 1.5) -> "ProfileGait":
        from controller.spiking.gaitdata import human_profile
        p = human_profile()
        return cls(tuple(map(float, p.percent)), tuple(map(float, p.hip_deg)), tuple(map(float, p.knee_deg)), freq_hz)

    def angles_deg(self, t_s: float) -> np.ndarray:
        s = min(1.0, t_s / self.ramp_s) if self.ramp_s > 0 else 1.0
        out = np.empty(4)
        for leg, offset in enumerate((0.0, 0.5)):
            pct = ((t_s * self.freq_hz + offset) % 1.0) * 100.0
            out[leg] = s * np.interp(pct, self.percent, self.hip_deg, period=100.0)
            out[2 + leg] = s * np.interp(pct, self.percent, self.knee_deg, period=100.0)
        return out


GAIT_JOINTS = FIVE_LINK_SERVOS   # the order of angles_deg


def walk(root: str = "boom", seconds: float = 20.0, gait: Gait = Gait(), fall_height_m: float = 0.12,
         plant: MujocoPlant | None = None, command_hz: float = 50.0) -> dict:
    """Run the gait for `seconds` of simulated time, one command every 1/command_hz (the servo model frames them).

    Returns distance_m, fell (hip axis below fall_height_m at any frame), the first time it was that low, and
    simulation figures.
    """
    plant = plant or MujocoPlant(root=root)
    st = plant.reset()
    cal = plant.servos.cal
    order = [GAIT_JOINTS.index(n) if n in GAIT_JOINTS else -1 for n in plant.servo_names]
    frame_s = 1.0 / command_hz
    n_frames = int(round(seconds / frame_s))
    min_h, fall_time_s = st.torso_height_m, None
    pitch_lo = pitch_hi = st.torso_pitch_rad
    angles_rad = np.zeros(len(plant.servo_names))
    wall0 = time.perf_counter()
    for k in range(n_frames):
        g = np.radians(gait.angles_deg(k * frame_s))
        for i, j in enumerate(order):
            angles_rad[i] = g[j] if j >= 0 else 0.0  # joints the gait does not drive (ankles) stay at 0
        plant.apply_pulses(cal.pulse_us(np.degrees(angles_rad)))
        st = plant.advance(frame_s)
        min_h = min(min_h, st.torso_height_m)
        pitch_lo, pitch_hi = min(pitch_lo, st.torso_pitch_rad), max(pitch_hi, st.torso_pitch_rad)
        if fall_time_s is None and st.torso_height_m < fall_height_m:
            fall_time_s = st.time_s
    wall = time.perf_counter() - wall0
    steps = int(round(seconds / plant.physics_dt_s))
    return {
        "root": plant.variant.root,
        "distance_m": st.x_m,
        "fell": fall_time_s is not None,
        "fall_time_s": fall_time_s,
        "min_torso_height_m": min_h,
        "pitch_min_deg": math.degrees(pitch_lo),
        "pitch_max_deg": math.degrees(pitch_hi),
        "sim_seconds": seconds,
        "sim_steps": steps,
        "wall_s": wall,
        "sim_steps_per_s": steps / wall,
        "realtime_factor": seconds / wall,
        "pulses_rejected": st.pulses_rejected,
        "gait": type(gait).__name__, "freq_hz": gait.freq_hz,
    }


def raw_mujoco_steps_per_s(plant: MujocoPlant, steps: int) -> float:
    """Baseline: bare mj_step on the plant's own model (constant controls, no servo model, no Python per step
    beyond the loop), from the same pose, measured in the same run."""
    plant.reset()
    m, d = plant.model, plant.data
    m.opt.disableactuator = 0
    wall0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    wall = time.perf_counter() - wall0
    plant.reset()
    return steps / wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", choices=("boom", "planar", "both"), default="both")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--gait", choices=("sine", "human"), default="sine",
                    help="sine: CPG-like sinusoidal hips + half-wave knees; human: the bundled human profile")
    ap.add_argument("--freq", type=float, default=None, help="gait frequency [Hz] (default 1.25 sine, 1.5 human)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    roots = ("boom", "planar") if args.root == "both" else (args.root,)
    for root in roots:
        if args.gait == "sine":
            gait = Gait() if args.freq is None else Gait(freq_hz=args.freq)
        else:
            gait = ProfileGait.human(1.5 if args.freq is None else args.freq)
        plant = MujocoPlant(root=root)
        r = walk(root, args.seconds, gait, plant=plant)
        r["raw_mj_step_per_s"] = raw_mujoco_steps_per_s(plant, r["sim_steps"])
        r["plant_vs_raw"] = r["sim_steps_per_s"] / r["raw_mj_step_per_s"]
        if args.json:
            print(json.dumps(r))
        else:
            fall = f"{r['fall_time_s']:.2f}" if r["fell"] else "-"
            print(f"{root:6s} gait={r['gait']}@{r['freq_hz']}Hz distance_m={r['distance_m']:.3f} fell={r['fell']} "
                  f"fall_time_s={fall} min_height_m={r['min_torso_height_m']:.3f} "
                  f"pitch_deg=[{r['pitch_min_deg']:.1f}, {r['pitch_max_deg']:.1f}] "
                  f"sim_steps_per_s={r['sim_steps_per_s']:.0f} (bare mj_step {r['raw_mj_step_per_s']:.0f}, "
                  f"ratio {r['plant_vs_raw']:.2f}) realtime_factor={r['realtime_factor']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
