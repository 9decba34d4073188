"""Lock-step closed loop over Zenoh between real processes: physics steps per second, beside the same plant
stepped in-process without the bus (baseline measured in the same run), and the ratio. Target: >= 5,000
steps/s over Zenoh (issue 4).

Senders (--sender):
  controller  H7's controller process (`python -m controller --mode lockstep`, bundled gait, no re-configuration
              worker): the real closed loop, network integration included;
  replay      a minimal sender in this script: a fixed hip/knee pulse sequence, command k, wait for the feedback
              answering k; the loop cost of bus + plant alone;
  auto        (default) both.

The plant is `python -m plant --mode lockstep`; its exit line gives the physics steps per wall second from the
first command's arrival to its last answer (loop_steps_per_s). The baseline replays the same pulse sequence
into plant.mujoco_plant.MujocoPlant in this process. Also printed: how long the plant takes from SIGTERM to exit
(the role contract says 1 s).

    .venv/bin/python bench/bench_lockstep.py [--seconds 10] [--sender auto|controller|replay]
"""
from __future__ import annotations

import argparse
import json
import math
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus.codec import Decoder, encode_command  # noqa: E402
from bus.frames import FeedbackAssembler, FeedbackFrame  # noqa: E402
from bus.ids import Function, make_id  # noqa: E402
from bus.transports import open_transport  # noqa: E402
from common.config import load_config  # noqa: E402
from common.ports import free_ports  # noqa: E402

ROBOT = 1
TARGET_STEPS_PER_S = 5000.0


def gait_pulses(k: int, command_period_s: float) -> list[float]:
    """A fixed walking-like hip/knee pulse sequence (1.5 Hz), a pure function of the command index."""
    ph = 2 * math.pi * 1.5 * k * command_period_s
    hip, knee = 150 * math.sin(ph), 300 + 250 * math.sin(ph - 1.2)
    return [1500 + hip, 1500 - hip, 1500 + knee, 1500 + 250 - 250 * math.sin(ph - 1.2)]



def spawn(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_ready(proc: subprocess.Popen, role: str) -> None:
    ready, _, _ = select.select([proc.stdout], [], [], 60.0)
    line = proc.stdout.readline().strip() if ready else ""
    if line != f"READY {role}":
        proc.kill()
        raise SystemExit(f"{role} did not start: {line!r} {proc.communicate()[1][-2000:]}")


def stop_plant(plant: subprocess.Popen) -> tuple[dict, float]:
    """SIGTERM the plant; returns its exit summary and the seconds from SIGTERM to exit."""
    t0 = time.perf_counter()
    plant.send_signal(signal.SIGTERM)
    out, err = plant.communicate(timeout=30)
    stop_s = time.perf_counter() - t0
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if plant.returncode != 0 or not lines:
        raise SystemExit(f"plant exited {plant.returncode}: {err[-2000:]}")
    return json.loads(lines[-1]), stop_s


def run_replay(n_commands: int, command_period_s: float) -> tuple[dict, float, int]:
    port = free_ports(1)[0]
    plant = spawn(["-m", "plant", "--json", "--mode", "lockstep", "--listen", f"tcp/127.0.0.1:{port}"])
    try:
        wait_ready(plant, "plant")
        cfg = load_config(overrides={"transport.zenoh.connect": [f"tcp/127.0.0.1:{port}"], "mode": "lockstep"})
        tr = open_transport(cfg, "controller", subscribe=("servo/state",))
        if not tr.wait_matched([make_id(Function.SERVO_CMD_0, ROBOT)], 10.0):
            raise SystemExit("the plant never subscribed")
        dec, asm, resends = Decoder(ROBOT), FeedbackAssembler(4), 0
        pulses = [gait_pulses(k, command_period_s) for k in range(n_commands)]
        for k in range(n_commands):
            for raw in encode_command(ROBOT, pulses[k], True, k):
                tr.send(raw)
            deadline = time.monotonic() + 1.0
            while True:
                raw = tr.recv(max(0.0, deadline - time.monotonic()))
                if raw is None:  # lost: resend, as the controller does
                    resends += 1
                    for r in encode_command(ROBOT, pulses[k], True, k):
                        tr.send(r)
                    deadline = time.monotonic() + 1.0
                    continue
                f = dec.decode(raw)
                fb = asm.add(f) if isinstance(f, FeedbackFrame) else None
                if fb is not None and fb.seq == k % 16384:
                    break
        tr.close()
        summary, stop_s = stop_plant(plant)
        return summary, stop_s, resends
    finally:
        if plant.poll() is None:
            plant.kill()
            plant.communicate()


def run_controller(seconds: float) -> tuple[dict, float, dict]:
    pp, pc = free_ports(2)
    plant = spawn(["-m", "plant", "--json", "--mode", "lockstep", "--listen", f"tcp/127.0.0.1:{pp}",
                   "--connect", f"tcp/127.0.0.1:{pc}"])
    ctrl = None
    try:
        wait_ready(plant, "plant")
        ctrl = spawn(["-m", "controller", "--json", "--mode", "lockstep", "--seconds", str(seconds), "--no-reconfig",
                      "--listen", f"tcp/127.0.0.1:{pc}", "--connect", f"tcp/127.0.0.1:{pp}"])
        wait_ready(ctrl, "controller")
        out, err = ctrl.communicate(timeout=600)
        if ctrl.returncode != 0:
            raise SystemExit(f"controller exited {ctrl.returncode}: {err[-2000:]}")
        report = {}
        for line in reversed(out.splitlines()):
            if line.startswith("{"):
                report = json.loads(line)
                break
        summary, stop_s = stop_plant(plant)
        return summary, stop_s, report
    finally:
        for p in (ctrl, plant):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()


def baseline(n_commands: int, command_period_s: float) -> float:
    """The same plant and pulse sequence in this process, no bus: physics steps per second."""
    from plant.mujoco_plant import MujocoPlant

    plant = MujocoPlant.from_config(load_config())
    pulses = [np.array(gait_pulses(k, command_period_s)) for k in range(n_commands)]
    steps = round(command_period_s / plant.physics_dt_s)
    t0 = time.perf_counter()
    for p in pulses:
        plant.apply_pulses(p)
        plant.advance(command_period_s)
    return n_commands * steps / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="plant time per run (default 10 s)")
    ap.add_argument("--sender", choices=("auto", "controller", "replay"), default="auto")
    args = ap.parse_args()
    cfg = load_config()
    period_s = 1.0 / cfg.controller.command_hz
    n = round(args.seconds / period_s)
    senders = {"auto": ["replay", "controller"], "controller": ["controller"], "replay": ["replay"]}[args.sender]
    print(f"lock step, {args.seconds:g} s of plant time per run ({n} commands of {round(period_s / cfg.plant.physics_dt_s)}"
          f" physics steps at {cfg.plant.physics_dt_s * 1e3:g} ms), Zenoh peer on loopback, {len(senders)} sender(s)")
    base = baseline(n, period_s)
    print(f"  baseline, plant in-process, no bus     : {base:10.0f} physics steps/s")
    for name in senders:
        if name == "replay":
            summary, stop_s, resends = run_replay(n, period_s)
            extra = f"resends {resends}"
        else:
            summary, stop_s, report = run_controller(args.seconds)
            lat = report.get("loop_latency_us") or {}
            extra = f"controller resends {report.get('resends', '?')}, loop latency p50 {lat.get('p50', float('nan')):.0f} us"
        rate = summary["loop_steps_per_s"]
        label = {"replay": "replay sender (bench)", "controller": "controller process (H7)"}[name]
        print(f"  over Zenoh, {label:<28}: {rate:10.0f} physics steps/s  ratio to baseline {rate / base:5.2f}  "
              f"target {TARGET_STEPS_PER_S:.0f}: {'met' if rate >= TARGET_STEPS_PER_S else 'NOT met'}  "
              f"({summary['steps']} steps, {summary['commands']} commands, {extra}; plant SIGTERM->exit {stop_s:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
