"""Live gait change 1.0 Hz -> 2.0 Hz during a real-time run: time to reach 2.0 Hz +- 2 %, missed ticks vs no change.

    .venv/bin/python bench/bench_reconfig.py [--seconds 16] [--request-at 5] [--target-hz 2.0] [--keep DIR]
    .venv/bin/python bench/bench_reconfig.py --spin          # the controller's wake-up spin, 0 / 50 / 200 us

Makes the parameter files with `redbot-hil evolve` (1.0 Hz and 2.0 Hz, phase 45 deg, human profile), then
runs the controller (1.0 Hz params) and H8's MuJoCo plant process (`python -m plant`, boom root) as separate
processes over Zenoh on loopback, twice with the same duration: once with a GAIT_SET request to 2.0 Hz at
`--request-at` s (sent through controller.reconfig.request_gait, the function behind `redbot-hil set`, from this
process, which also listens to every frame), once without. If the plant process is not available the
commanded angles are measured instead (printed: "measured from").

Stepping frequency: rising crossings of the left hip angle (FEEDBACK_0 angle0, the plant's measured joint)
through the middle of its range over the last second (hysteresis a quarter of the range; crossing times
interpolated between 50 Hz samples); the frequency is cycles / time over windows of 2 consecutive cycles.
Printed: the time from the request to the end of the first window within target +- 2 % (lying wholly after
the request), and to the point after
which every window stays within it ("settled"), plus the 2.0 Hz params run alone as a reference.
Missed ticks come from the controller's own report (ticks started > 1 period late or skipped), and the
ratio with / without the change is printed. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus.clock import now_ns  # noqa: E402
from bus.codec import Decoder  # noqa: E402
from bus.frames import FeedbackFrame, GaitSetFrame, ServoCommandFrame, latency_ns  # noqa: E402
from bus.zenoh_transport import ZenohTransport  # noqa: E402
from controller.reconfig import request_gait  # noqa: E402

PY = sys.executable


def free_ports(n):
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    out = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return out


def ep(p):
    return f"tcp/127.0.0.1:{p}"


def evolve(freq_hz, out):
    t = time.perf_counter()
    r = subprocess.run([PY, "-m", "redbot_hil", "evolve", "--freq", str(freq_hz), "--phase", "45", "--profile", "human",
                        "--out", str(out), "--json"], capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        sys.exit(f"evolve {freq_hz} Hz failed: {r.stderr.strip()}")
    d = json.loads(r.stdout)
    print(f"evolved {freq_hz} Hz params: achieved {d['frequency_hz']:.3f} Hz in {time.perf_counter() - t:.1f} s -> {out}")


def plant_available():
    r = subprocess.run([PY, "-m", "redbot_hil", "plant", "--help"], capture_output=True, text=True, cwd=ROOT)
    return r.returncode == 0


class Listener(threading.Thread):
    """Every frame of robot 1, with its arrival time (bus.clock)."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.tr = ZenohTransport(1, listen=[ep(port)], subscribe=None)
        self.dec = Decoder(robot_id=1)
        self.frames = []
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            raw = self.tr.recv(0.05)
            if raw is not None and (f := self.dec.decode(raw)) is not None:
                self.frames.append(f)


def wait_ready(p, role, timeout_s=120):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        line = p.stdout.readline()
        if not line:
            break
        if line.strip() == f"READY {role}":
            return
    p.kill()
    sys.exit(f"{role} did not start: {p.stderr.read()[-2000:]}")


def run_once(params, seconds, request_at_s, target_hz, with_plant, ctl_extra=()):
    pc, pp, pb = free_ports(3)
    lis = Listener(pb)
    lis.start()
    procs = []
    try:
        conn = ["--connect", ep(pb)] + (["--connect", ep(pp)] if with_plant else [])
        ctl = subprocess.Popen([PY, "-m", "controller", "--params", str(params), "--listen", ep(pc), *conn, *ctl_extra],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        procs.append(ctl)
        wait_ready(ctl, "controller")
        if with_plant:
            plant = subprocess.Popen([PY, "-m", "plant", "--listen", ep(pp), "--connect", ep(pc), "--connect", ep(pb)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
            procs.append(plant)
            wait_ready(plant, "plant")
        t0 = now_ns()
        t_req = None
        answers = []
        if request_at_s is not None:
            time.sleep(request_at_s)
            t_req = now_ns()
            _, answers = request_gait(lis.tr, 1, target_hz, 45.0, 42, wait_s=0.0)
        while now_ns() - t0 < seconds * 1e9:
            time.sleep(0.1)
        reports = []
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
            out, err = p.communicate(timeout=30)
            reports.append((out, err))
        ctl_out = reports[-1][0]
        rep = json.loads(ctl_out.strip().splitlines()[-1])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(5)
        lis.stop.set()
        lis.join(2)
        lis.tr.close()
    answers = [f for f in lis.frames if isinstance(f, GaitSetFrame) and f.request_id == 42 and f.state != 0]
    return lis.frames, t0, t_req, rep, answers


def hip_series(frames, with_plant):
    """(t_s, left hip angle deg) from feedback (plant) or commands (angle from pulse, default calibration).

    t is the sender's time (its stamp_us on the shared bus.clock, unwrapped by the arrival time)."""
    t, a = [], []
    for f in frames:
        if with_plant and isinstance(f, FeedbackFrame) and f.group == 0:
            t.append((f.rx_ns - latency_ns(f.stamp_us, f.rx_ns)) / 1e9)
            a.append(f.angle_deg[0])
        elif not with_plant and isinstance(f, ServoCommandFrame) and f.group == 0:
            t.append((f.rx_ns - latency_ns(f.stamp_us, f.rx_ns)) / 1e9)
            a.append((f.pulse_us[0] - 1500) / 10.0)
    return np.asarray(t), np.asarray(a)


def crossings(t, a, window_s=1.0):
    """Rising crossings of the middle of the range over the last window_s (hysteresis 1/4 range), interpolated."""
    out, armed = [], False
    j = 0
    for k in range(1, len(t)):
        while t[j] < t[k] - window_s:
            j += 1
        lo, hi = a[j:k + 1].min(), a[j:k + 1].max()
        mid, hyst = 0.5 * (lo + hi), 0.25 * (hi - lo)
        if hi - lo < 2.0:
            continue
        if a[k] < mid - hyst:
            armed = True
        elif armed and a[k - 1] < mid <= a[k]:
            out.append(t[k - 1] + (mid - a[k - 1]) / (a[k] - a[k - 1]) * (t[k] - t[k - 1]))
            armed = False
    return np.asarray(out)


def windows(cross, n=2):
    """(start, end, mean frequency) of each window of n consecutive cycles."""
    if len(cross) <= n:
        return np.array([]), np.array([]), np.array([])
    return cross[:-n], cross[n:], n / (cross[n:] - cross[:-n])


def summarise(label, frames, t0, with_plant):
    t, a = hip_series(frames, with_plant)
    c = crossings(t, a)
    ts, te, f = windows(c)
    late = te > t0 / 1e9 + 3.0
    print(f"{label}: {len(c)} hip cycles, frequency after 3 s: median {np.median(f[late]):.3f} Hz" if late.any()
          else f"{label}: too few cycles")
    return ts, te, f


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=16.0)
    ap.add_argument("--request-at", type=float, default=5.0)
    ap.add_argument("--target-hz", type=float, default=2.0)
    ap.add_argument("--keep", metavar="DIR", help="keep the parameter files here")
    ap.add_argument("--spin", action="store_true", help="measure the wake-up spin instead (controller alone)")
    ap.add_argument("--sched-fifo", action="store_true", help="run the controller with --sched-fifo (both runs)")
    args = ap.parse_args()
    if args.spin:
        return spin_bench()
    tmp = Path(args.keep or tempfile.mkdtemp(prefix="bench_reconfig_"))
    tmp.mkdir(parents=True, exist_ok=True)
    p1, p2 = tmp / "gait_1hz.json", tmp / f"gait_{args.target_hz:g}hz.json"
    evolve(1.0, p1)
    evolve(args.target_hz, p2)
    with_plant = plant_available()
    src = "feedback hip angle (MuJoCo plant process)" if with_plant else "commanded hip angle (no plant process)"
    print(f"measured from: {src}")

    extra = ("--sched-fifo",) if args.sched_fifo else ()
    print(f"controller flags: {' '.join(extra) or '(none)'}")
    frames, t0, t_req, rep_c, answers = run_once(p1, args.seconds, args.request_at, args.target_hz, with_plant, extra)
    frames_b, t0_b, _, rep_b, _ = run_once(p1, args.seconds, None, args.target_hz, with_plant, extra)
    frames_r, t0_r, _, _, _ = run_once(p2, min(args.seconds, 10.0), None, args.target_hz, with_plant, extra)

    tr = t_req / 1e9
    states = {a.state.name.lower(): (a.rx_ns - t_req) / 1e9 for a in answers}
    print("answers after the request: " + ", ".join(f"{k} {v:.2f} s" for k, v in states.items()))
    lo, hi = 0.98 * args.target_hz, 1.02 * args.target_hz
    sources = [(with_plant, "feedback" if with_plant else "commanded")] + ([(False, "commanded")] if with_plant else [])
    for feedback, name in sources:
        print(f"--- {name} hip angle")
        summarise("reference 2 Hz params alone", frames_r, t0_r, feedback)
        summarise("1 Hz, no change", frames_b, t0_b, feedback)
        ts, te, f = summarise("1 Hz -> 2 Hz", frames, t0, feedback)
        after = ts > tr
        inside = (f >= lo) & (f <= hi)
        first = te[after & inside]
        print(f"time from request to the end of the first 2-cycle window within {args.target_hz:g} Hz +- 2 %: "
              + (f"{first[0] - tr:.2f} s" if first.size else "never"))
        bad = te[after & ~inside]
        later = (te > (bad.max() if bad.size else tr)) & after
        if later.any():
            print(f"time from request until every later window stays within +- 2 %: {te[later][0] - tr:.2f} s "
                  f"(then {int(later.sum())} windows, median {np.median(f[later]):.3f} Hz)")
        else:
            print("time from request until every later window stays within +- 2 %: never")
        w = after & (ts > tr + 5.0)
        if w.any():
            print(f"windows starting > 5 s after the request: {int((inside & w).sum())} of {int(w.sum())} within +- 2 %, "
                  f"median {np.median(f[w]):.3f} Hz")
    mc, mb = rep_c["missed_ticks"], rep_b["missed_ticks"]
    print(f"missed ticks: with the change {mc} of {rep_c['ticks']} ticks, without {mb} of {rep_b['ticks']}; "
          f"ratio {mc / mb if mb else float('inf'):.2f}")
    print(f"tick lateness p99: with {rep_c['tick_lateness_us']['p99']} us, without {rep_b['tick_lateness_us']['p99']} us; "
          f"controller CPU {rep_c['cpu_s']:.2f} s vs {rep_b['cpu_s']:.2f} s over {args.seconds:g} s")
    rc = rep_c["reconfig"]
    print(f"controller reconfig: swapped {rc['swapped']}, evolve wall "
          f"{next((e.get('evolve_wall_s') for e in rc['events'] if 'evolve_wall_s' in e), None)} s, "
          f"achieved {rc['frequency_hz']:.3f} Hz; SCHED_FIFO {rep_c['sched_fifo']}")


def spin_bench(seconds=8.0, spins=(0, 50, 200), repeats=2):
    print(f"controller alone, 1 kHz, {seconds:g} s per run, no re-configuration worker")
    for r in range(repeats):
        for spin in spins:
            (pc,) = free_ports(1)
            out = subprocess.run([PY, "-m", "controller", "--listen", ep(pc), "--seconds", str(seconds), "--no-reconfig",
                                  "--spin-us", str(spin)], capture_output=True, text=True, cwd=ROOT).stdout
            d = json.loads(out.strip().splitlines()[-1])
            lat = d["tick_lateness_us"]
            print(f"spin {spin:>3} us: lateness p50 {lat['p50']} p90 {lat['p90']} p99 {lat['p99']} max {lat['max']} us, "
                  f"missed {d['missed_ticks']} of {d['ticks']}, CPU {d['cpu_s'] / d['duration_s']:.2f} core")


if __name__ == "__main__":
    main()
