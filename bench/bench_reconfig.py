"""Live gait change 1.0 Hz -> 2.0 Hz during a real-time run: time to reach 2.0 Hz +- 2 %, missed ticks vs no change.

    .venv/bin/python bench/bench_reconfig.py [--seconds 16] [--request-at 5] [--target-hz 2.0] [--keep DIR]
                                             [--sched-fifo] [--pairs N] [--concurrent] [--verbose] [--no-reference]
    .venv/bin/python bench/bench_reconfig.py --spin          # the controller's wake-up spin, 0 / 50 / 200 us

Makes the parameter files with `redbot-hil evolve` (1.0 Hz and 2.0 Hz, phase 45 deg, human profile; with
--keep DIR reused when present), then runs the controller (1.0 Hz params) and H8's MuJoCo plant process
(`python -m plant`, boom root) as separate processes over Zenoh on loopback, in N pairs of two runs with
the same duration, interleaved (with, without, with, ...): one with a GAIT_SET request to 2.0 Hz at
`--request-at` s (sent through controller.runtime.reconfigurator.request_gait, the function behind `redbot-hil set`, from
this process, which also listens to every frame), one without. --concurrent runs each pair's two runs at
the same time instead (two controller + plant sets, each on its own ports): both then see the same host
noise, at the price of twice the load. If the plant process is not available the commanded angles are
measured instead (printed: "measured from").

Stepping frequency (from pair 1): rising crossings of the left hip angle (FEEDBACK_0 angle0, the plant's
measured joint) through the middle of its range over the last second (hysteresis a quarter of the range;
crossing times interpolated between 50 Hz samples); the frequency is cycles / time over windows of 2
consecutive cycles. Printed: the time from the request to the end of the first window within target +- 2 %
(lying wholly after the request), and to the point after which every window stays within it ("settled"),
plus the 2.0 Hz params run alone as a reference.

Missed ticks come from the controller's own report (ticks started > 1 period late or skipped), with WHEN
they happened (report `missed_stalls`). Per pair: the count in three windows, before the request, from the
request (the controller's ACCEPTED) to the end of the cross-fade (the swap's done tick), and after; the
run without the change is cut at the same times after its start. The with/without ratio of the totals over
all pairs and the median of the per-pair ratios are printed, and the host's CPU pressure (PSI "some") per
run, since on this shared host most misses are the host's: it stalls even cyclictest for up to 150 ms
(docs/supervisor.md). --verbose adds every run's stalls, slow ticks and slow GC passes. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus.codec import Decoder  # noqa: E402
from bus.frames import FeedbackFrame, GaitSetFrame, ServoCommandFrame, latency_ns  # noqa: E402
from bus.transports.zenoh import ZenohTransport  # noqa: E402
from common.clock import now_ns  # noqa: E402
from common.ports import free_ports  # noqa: E402
from controller.runtime.reconfigurator import request_gait  # noqa: E402

PY = sys.executable
VERBOSE = False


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
    """Every frame of robot 1, with its arrival time (common.clock)."""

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


def proc_cpu_s(pid):
    """CPU seconds (user + system) a process and its waited-for children used so far, from /proc (None if gone)."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return round(sum(int(x) for x in f[11:15]) / os.sysconf("SC_CLK_TCK"), 2)
    except (OSError, IndexError, ValueError):
        return None


def cpu_pressure_us():
    """Host CPU pressure, 'some' total (us in which at least one runnable task waited for a CPU), or None."""
    try:
        line = Path("/proc/pressure/cpu").read_text().splitlines()[0]
        return int(line.rsplit("total=", 1)[1])
    except (OSError, IndexError, ValueError):
        return None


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
        ctl = subprocess.Popen([PY, "-m", "controller", "--json", "--params", str(params), "--listen", ep(pc), *conn,
                                *ctl_extra],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        procs.append(ctl)
        wait_ready(ctl, "controller")
        if with_plant:
            plant = subprocess.Popen([PY, "-m", "plant", "--listen", ep(pp), "--connect", ep(pc), "--connect", ep(pb)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
            procs.append(plant)
            wait_ready(plant, "plant")
        t0 = now_ns()
        psi0 = cpu_pressure_us()
        t_req = None
        answers = []
        if request_at_s is not None:
            time.sleep(request_at_s)
            t_req = now_ns()
            _, answers = request_gait(lis.tr, 1, target_hz, 45.0, 42, wait_s=0.0)
        while now_ns() - t0 < seconds * 1e9:
            time.sleep(0.1)
        cpu = {name: proc_cpu_s(p.pid) for name, p in zip(("controller", "plant"), procs)}
        psi = None if psi0 is None else (cpu_pressure_us() - psi0) / ((now_ns() - t0) / 1e3)
        reports = []
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
            out, err = p.communicate(timeout=30)
            reports.append((out, err))
        ctl_out = reports[-1][0]
        rep = json.loads(ctl_out.strip().splitlines()[-1])
        rep["bench_cpu_s"] = cpu
        rep["cpu_pressure"] = None if psi is None else round(psi, 3)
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

    t is the sender's time (its stamp_us on the shared common.clock, unwrapped by the arrival time)."""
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


def stall_times(rep):
    """(absolute start s on common.clock, missed ticks) of each run of missed ticks in a controller report."""
    t0 = rep["tick0_ns"] / 1e9
    return [(t0 + t, n) for t, n, _ in rep.get("missed_stalls") or []]


def missed_in(stalls, lo_s, hi_s):
    return sum(n for t, n in stalls if lo_s <= t < hi_s)


def swap_times(rep, t_req_s):
    """(request, swap-done) times on common.clock from the controller's own report (tick index = time since tick0)."""
    rc = rep.get("reconfig") or {}
    period = 1.0 / rep["tick_hz"]
    t0 = rep["tick0_ns"] / 1e9
    acc = next((e["t_ns"] / 1e9 for e in rc.get("events", []) if e.get("state") == "ACCEPTED"), t_req_s)
    sw = (rc.get("swaps") or [{}])[0]
    done = None if sw.get("done_tick") is None else t0 + sw["done_tick"] * period
    offered = None if sw.get("offered_tick") is None else t0 + sw["offered_tick"] * period
    blend = None if sw.get("blend_start_tick") is None else t0 + sw["blend_start_tick"] * period
    return acc, offered, blend, done


def window_counts(rep, t0_s, rel):
    """Missed ticks before the request, from it to the swap's end, and after, with times relative to the bench's t0."""
    st = stall_times(rep)
    a, b = t0_s + rel[0], t0_s + rel[1]
    return missed_in(st, -1e18, a), missed_in(st, a, b), missed_in(st, b, 1e18)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=16.0)
    ap.add_argument("--request-at", type=float, default=5.0)
    ap.add_argument("--target-hz", type=float, default=2.0)
    ap.add_argument("--keep", metavar="DIR", help="keep the parameter files here (reused when present)")
    ap.add_argument("--spin", action="store_true", help="measure the wake-up spin instead (controller alone)")
    ap.add_argument("--sched-fifo", action="store_true", help="run the controller with --sched-fifo (both runs)")
    ap.add_argument("--pairs", type=int, default=1, help="runs with and without the change, interleaved")
    ap.add_argument("--controller-arg", action="append", default=[], metavar="ARG",
                    help="one more controller argument (repeatable), e.g. --controller-arg=-o ...")
    ap.add_argument("--concurrent", action="store_true",
                    help="run each pair's two runs at the same time (two controller + plant sets, same host noise)")
    ap.add_argument("--no-reference", action="store_true", help="skip the 2 Hz params reference run")
    ap.add_argument("--verbose", action="store_true", help="print every run's stalls, slow ticks and slow GC passes")
    args = ap.parse_args()
    global VERBOSE
    VERBOSE = args.verbose
    if args.spin:
        return spin_bench()
    tmp = Path(args.keep or tempfile.mkdtemp(prefix="bench_reconfig_"))
    tmp.mkdir(parents=True, exist_ok=True)
    p1, p2 = tmp / "gait_1hz.json", tmp / f"gait_{args.target_hz:g}hz.json"
    for f_hz, p in ((1.0, p1), (args.target_hz, p2)):
        if args.keep and p.exists():
            print(f"reusing {p}")
        else:
            evolve(f_hz, p)
    with_plant = plant_available()
    src = "feedback hip angle (MuJoCo plant process)" if with_plant else "commanded hip angle (no plant process)"
    print(f"measured from: {src}")

    extra = (("--sched-fifo",) if args.sched_fifo else ()) + tuple(args.controller_arg)
    print(f"controller flags: {' '.join(extra) or '(none)'}")
    pairs = []
    for i in range(max(1, args.pairs)):
        if args.concurrent:
            w, b = concurrently(lambda: run_once(p1, args.seconds, args.request_at, args.target_hz, with_plant, extra),
                                lambda: run_once(p1, args.seconds, None, args.target_hz, with_plant, extra))
        else:
            w = run_once(p1, args.seconds, args.request_at, args.target_hz, with_plant, extra)
            b = run_once(p1, args.seconds, None, args.target_hz, with_plant, extra)
        pairs.append((w, b))
        print_pair(i + 1, w, b)
    frames, t0, t_req, rep_c, answers = pairs[0][0]
    frames_b, t0_b, _, rep_b, _ = pairs[0][1]
    frames_r = None
    if not args.no_reference:
        frames_r, t0_r, _, _, _ = run_once(p2, min(args.seconds, 10.0), None, args.target_hz, with_plant, extra)

    tr = t_req / 1e9
    states = {a.state.name.lower(): (a.rx_ns - t_req) / 1e9 for a in answers}
    print("answers after the request: " + ", ".join(f"{k} {v:.2f} s" for k, v in states.items()))
    lo, hi = 0.98 * args.target_hz, 1.02 * args.target_hz
    sources = [(with_plant, "feedback" if with_plant else "commanded")] + ([(False, "commanded")] if with_plant else [])
    for feedback, name in sources:
        print(f"--- {name} hip angle" + (" (pair 1)" if len(pairs) > 1 else ""))
        if frames_r is not None:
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
    mc = sum(p[0][3]["missed_ticks"] for p in pairs)
    mb = sum(p[1][3]["missed_ticks"] for p in pairs)
    tc = sum(p[0][3]["ticks"] for p in pairs)
    tb = sum(p[1][3]["ticks"] for p in pairs)
    n = f" over {len(pairs)} pairs" if len(pairs) > 1 else ""
    print(f"missed ticks{n}: with the change {mc} of {tc} ticks, without {mb} of {tb}; "
          f"ratio {mc / mb if mb else float('inf'):.2f}")
    if len(pairs) > 1:
        ratios = [p[0][3]["missed_ticks"] / max(p[1][3]["missed_ticks"], 1) for p in pairs]
        wins = np.array([pair_windows(w, b) for w, b in pairs])   # (pairs, 2 runs, 3 windows)
        tot = wins.sum(axis=0)
        print(f"median of per-pair ratios (without = 0 counted as 1): {float(np.median(ratios)):.2f}")
        print(f"missed ticks by window (before the request | request..swap done | after), summed: "
              f"with {tot[0, 0]} | {tot[0, 1]} | {tot[0, 2]}, without {tot[1, 0]} | {tot[1, 1]} | {tot[1, 2]}")
    print(f"tick lateness p99: with {rep_c['tick_lateness_us']['p99']} us, without {rep_b['tick_lateness_us']['p99']} us; "
          f"controller CPU {rep_c['cpu_s']:.2f} s vs {rep_b['cpu_s']:.2f} s over {args.seconds:g} s")
    rc = rep_c["reconfig"]
    print(f"controller reconfig: swapped {rc['swapped']}, evolve wall "
          f"{next((e.get('evolve_wall_s') for e in rc['events'] if 'evolve_wall_s' in e), None)} s, "
          f"achieved {rc['frequency_hz']:.3f} Hz; SCHED_FIFO {rep_c['sched_fifo']}")


def concurrently(*jobs):
    """Run the jobs (each a run_once: its own processes, ports and listener) at the same time; their results."""
    out = [None] * len(jobs)

    def one(k):
        out[k] = jobs[k]()

    ts = [threading.Thread(target=one, args=(k,)) for k in range(len(jobs))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    if any(o is None for o in out):
        sys.exit("a concurrent run failed")
    return out


def pair_windows(w, b):
    """Missed ticks per window for one pair: the with-run's request..swap-done window, the same times in the without-run."""
    _, t0, t_req, rep, _ = w
    acc, _, _, done = swap_times(rep, t_req / 1e9)
    rel = (acc - t0 / 1e9, (done if done is not None else 1e18) - t0 / 1e9)
    return [window_counts(rep, t0 / 1e9, rel), window_counts(b[3], b[1] / 1e9, rel)]


def pct(x):
    return "n/a" if x is None else f"{100 * x:.0f} %"


def print_pair(i, w, b):
    """One pair: missed ticks per window and the with-run's stalls from 1 s before the request to 2 s after the swap."""
    _, t0, t_req, rep, _ = w
    acc, offered, blend, done = swap_times(rep, t_req / 1e9)
    (wb, wr, wa), (bb, br, ba) = pair_windows(w, b)
    mw, mb = rep["missed_ticks"], b[3]["missed_ticks"]
    def fmt(t):
        return "-" if t is None else f"{t - acc:.2f}"

    print(f"pair {i}: missed with the change {mw} (before {wb} | request..swap {wr} | after {wa}), "
          f"without {mb} (same windows {bb} | {br} | {ba}); ratio {mw / mb if mb else float('inf'):.2f}; "
          f"offered +{fmt(offered)} s, blend +{fmt(blend)} s, swap done +{fmt(done)} s; "
          f"host CPU pressure (some) {pct(rep.get('cpu_pressure'))} / {pct(b[3].get('cpu_pressure'))}")
    near = [(t - acc, n) for t, n in stall_times(rep) if acc - 1.0 <= t < (done or acc) + 2.0]
    if near:
        print("    with-run stalls near the request (s after it: ticks): "
              + ", ".join(f"{t:+.3f}: {n}" for t, n in near))
    if VERBOSE:
        t0c = rep["tick0_ns"] / 1e9
        for name, r, t0b in (("with", rep, t0 / 1e9), ("without", b[3], b[1] / 1e9)):
            tc = r["tick0_ns"] / 1e9
            print(f"    {name}: stalls (s after the bench's t0: ticks) "
                  + ", ".join(f"{t - t0b:+.3f}: {n}" for t, n in stall_times(r)))
            print(f"    {name}: slow work [s after t0, tick, drain, poll, status us] "
                  + str([[round(x[0] + tc - t0b, 3), *x[1:]] for x in r.get("slow_work", [])]))
            print(f"    {name}: CPU s {r.get('bench_cpu_s')} gc {r.get('gc', {}).get('collections')} slow "
                  + str([[round(x[0] + tc - t0b, 3), *x[1:]] for x in r.get("gc", {}).get("slow", [])]))
        print(f"    with: request at {acc - t0 / 1e9:+.3f} s after t0; controller tick0 {t0c - t0 / 1e9:+.3f}")


def spin_bench(seconds=8.0, spins=(0, 50, 200), repeats=2):
    print(f"controller alone, 1 kHz, {seconds:g} s per run, no re-configuration worker")
    for _ in range(repeats):
        for spin in spins:
            (pc,) = free_ports(1)
            out = subprocess.run([PY, "-m", "controller", "--json", "--listen", ep(pc), "--seconds", str(seconds),
                                  "--no-reconfig",
                                  "--spin-us", str(spin)], capture_output=True, text=True, cwd=ROOT).stdout
            d = json.loads(out.strip().splitlines()[-1])
            lat = d["tick_lateness_us"]
            print(f"spin {spin:>3} us: lateness p50 {lat['p50']} p90 {lat['p90']} p99 {lat['p99']} max {lat['max']} us, "
                  f"missed {d['missed_ticks']} of {d['ticks']}, CPU {d['cpu_s'] / d['duration_s']:.2f} core")


if __name__ == "__main__":
    main()
