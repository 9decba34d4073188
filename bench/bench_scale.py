"""How the cost grows with the number of robots on one Zenoh router on this machine.

For N = 1, 5, 10, 20: one `redbot-hil router` on a free loopback port; per robot a plant and a
controller (real time, 1 kHz ticks, 50 Hz commands), all Zenoh clients of the router. Robot ids
are 1..15 (4 bits, bus/ids.py): robots 16.. run in the Zenoh namespace `fleet1` (robot_args). Plants first, then the controllers, each controller running --seconds S of wall time
and reporting at its end (its own clock: tick lateness, missed ticks, loop latency = its command
send -> the answering feedback's arrival). Printed per N: missed ticks (share of all ticks),
loop latency p50 / p99 (median over the robots of each robot's figure, and the worst robot),
commands answered, and the ratio of each figure to N = 1 measured in the same run.

    .venv/bin/python bench/bench_scale.py [--n 1 5 10 20] [--seconds 12] [--spin-us US]

--spin-us: the controller's busy wait before each deadline (default: the controller's own,
200 us, i.e. about 20 % of a core per controller at 1 kHz); --spin-us 0 for sleeping ticks.
Bounded: each N is abandoned after --budget-s (default 240 s); every process is ended by PID.
This is a benchmark: it prints, it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from common.ports import free_ports  # noqa: E402

PY = sys.executable


def _die_with_parent() -> None:
    """Child: get SIGKILL when the bench dies, so no role outlives it."""
    import ctypes

    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class Proc:
    def __init__(self, argv: list[str]):
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                                  preexec_fn=_die_with_parent)
        self.out: list[str] = []
        self.err: list[str] = []
        self.ready_at: float | None = None
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=lambda: self.err.extend(self.p.stderr), daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.out.append(line.strip())
            if line.startswith("READY") and self.ready_at is None:
                self.ready_at = time.monotonic()

    def end(self) -> None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


def wait_ready(procs: list[Proc], deadline: float, what: str) -> None:
    while any(p.ready_at is None for p in procs):
        dead = [p for p in procs if p.p.poll() is not None and p.ready_at is None]
        if dead:
            raise RuntimeError(f"{what} exited before READY: {''.join(dead[0].err[-3:]).strip()}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: {sum(p.ready_at is None for p in procs)} not READY in time")
        time.sleep(0.05)


def robot_args(index: int, tmp: Path) -> list[str]:
    """Robot `index` (0-based): id 1..15 (the 4-bit id of the CAN layout, bus/ids.py); beyond 15
    robots a Zenoh namespace per fleet of 15 ("fleet1/redbot/1/..."), set by a zenoh_config file."""
    fleet, rid = divmod(index, 15)
    args = ["--robot-id", str(rid + 1)]
    if fleet:
        zcfg = tmp / f"fleet{fleet}.json5"
        zcfg.write_text(json.dumps({"namespace": f"fleet{fleet}"}))
        args += ["-o", f"transport.zenoh.zenoh_config={json.dumps(str(zcfg))}"]
    return args


def run_n(n: int, seconds: float, spin_us: int | None, budget_s: float) -> dict:
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    port = free_ports(1)[0]
    ep = f"tcp/127.0.0.1:{port}"
    deadline = time.monotonic() + budget_s
    procs: list[Proc] = []
    client = ["--zenoh-mode", "client", "--connect", ep]
    try:
        router = Proc([PY, "-m", "redbot_hil", "router", "--listen", ep])
        procs.append(router)
        wait_ready([router], deadline, "router")
        plants = [Proc([PY, "-m", "plant", *robot_args(i, tmp), *client]) for i in range(n)]
        procs += plants
        wait_ready(plants, deadline, "plants")
        t0 = time.monotonic()
        spin = [] if spin_us is None else ["--spin-us", str(spin_us)]
        ctrls = [Proc([PY, "-m", "controller", "--json", *robot_args(i, tmp), *client, "--seconds", str(seconds),
                       "--no-reconfig", *spin]) for i in range(n)]
        procs += ctrls
        wait_ready(ctrls, deadline, "controllers")
        spread = max(c.ready_at for c in ctrls) - min(c.ready_at for c in ctrls)
        print(f"  N={n}: all READY ({time.monotonic() - t0:.1f} s to start the controllers, spread {spread:.1f} s)",
              flush=True)
        for c in ctrls:
            c.p.wait(max(1.0, deadline - time.monotonic()))
        time.sleep(0.2)
        reports = []
        for c in ctrls:
            line = next((x for x in reversed(c.out) if x.startswith("{")), None)
            if line is None:
                raise RuntimeError(f"controller without report: {''.join(c.err[-3:]).strip()}")
            reports.append(json.loads(line))
    finally:
        for p in reversed(procs):
            p.end()
    ticks = sum(round(r["duration_s"] * r["tick_hz"]) for r in reports)  # deadlines due (missed counts skipped ones)
    missed = sum(r["missed_ticks"] for r in reports)
    p50 = [r["loop_latency_us"].get("p50", float("nan")) for r in reports]
    p99 = [r["loop_latency_us"].get("p99", float("nan")) for r in reports]
    expected = sum(round(r["duration_s"] * r["command_hz"]) for r in reports)
    fed = sum(1 for v in p99 if v == v)  # robots whose controller got at least one answer
    with np.errstate(all="ignore"):
        p50_med = float(np.nanmedian(p50)) if fed else float("nan")
        p99_med = float(np.nanmedian(p99)) if fed else float("nan")
    return {"n": n, "ticks": ticks, "missed": missed, "missed_share": missed / ticks if ticks else float("nan"),
            "fed": fed, "p50_med": p50_med, "p99_med": p99_med, "p99_worst": float(np.nanmax(p99)) if fed else float("nan"),
            "answered": sum(r["feedback"] for r in reports), "commands": sum(r["commands"] for r in reports),
            "expected": expected, "load": os.getloadavg()[0]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1, 5, 10, 20])
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--spin-us", type=int, default=None)
    ap.add_argument("--budget-s", type=float, default=240.0)
    a = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # run the finally blocks: end every role
    print(f"bench_scale: N = {a.n}, {a.seconds:g} s per controller, spin {'default' if a.spin_us is None else a.spin_us} us, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.1f}", flush=True)
    rows = []
    for n in a.n:
        print(f"N={n}: starting router, {n} plants, {n} controllers ...", flush=True)
        try:
            rows.append(run_n(n, a.seconds, a.spin_us, a.budget_s))
        except (RuntimeError, TimeoutError) as e:
            print(f"  N={n}: abandoned: {e}", flush=True)
            continue
        r = rows[-1]
        print(f"  N={n}: missed {r['missed']}/{r['ticks']} tick deadlines, loop p99 {r['p99_med']:.0f} us (worst {r['p99_worst']:.0f})",
              flush=True)
    if not rows:
        return 1
    base = rows[0]
    print()
    print(f"{'N':>3} {'deadlines':>9} {'missed':>8} {'missed %':>9} {'loop p50 us':>12} {'loop p99 us':>12} "
          f"{'worst p99':>10} {'fed':>5} {'sent':>6} {'answered':>11} {'x p99':>6} {'load':>5}")
    for r in rows:
        print(f"{r['n']:>3} {r['ticks']:>9} {r['missed']:>8} {100 * r['missed_share']:>8.2f}% {r['p50_med']:>12.0f} "
              f"{r['p99_med']:>12.0f} {r['p99_worst']:>10.0f} {r['fed']:>2}/{r['n']:<2} {r['commands']:>6} "
              f"{r['answered']:>5}/{r['expected']:<5} "
              f"{r['p99_med'] / base['p99_med']:>6.1f} {r['load']:>5.1f}")
    print(f"(x p99: median per-robot loop p99 (robots with answers) relative to N={base['n']} in this run; "
          f"fed: robots whose controller got any answer; answered: feedback received / "
          f"commands due in the controllers' windows; missed: ticks late by more than a period or never run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
