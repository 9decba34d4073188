"""Real-time claim: the closed loop at 1 kHz beside cyclictest, both measured in the same window.

Runs `redbot-hil run --seconds S --baseline --json` (supervisor, plant, controller as three processes over
Zenoh on loopback; the supervisor starts cyclictest with the controller's first ticks and stops it at the
end) and prints:

    tick lateness p99 (TICK_TIMING, every tick)  beside  cyclictest p99 (1 ms interval)   ratio (target <= 1.2)
    missed ticks (lateness > 1 period = 1 ms)    beside  cyclictest wake-ups later than 1 ms

    .venv/bin/python bench/bench_realtime.py [--seconds 60] [--sched-fifo] [--json]

--sched-fifo asks the controller for SCHED_FIFO (priority 50, as cyclictest's -p 50 when permitted).
cyclictest runs at SCHED_FIFO 50 whenever the host permits it, so without --sched-fifo the comparison
is a SCHED_OTHER Python loop against a SCHED_FIFO C loop (the report says which policy each had).
Nothing here asserts: the figures and ratios are printed.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--sched-fifo", action="store_true", help="controller.sched_fifo = true")
    ap.add_argument("--json", action="store_true", help="also print the figures as one JSON object")
    args = ap.parse_args()
    cmd = [sys.executable, "-m", "redbot_hil", "run", "--seconds", str(args.seconds), "--baseline", "--json",
           "-o", "controller.tick_hz=1000"]
    if args.sched_fifo:
        cmd += ["-o", "controller.sched_fifo=true"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=args.seconds + 300)
    if p.returncode != 0:
        print(p.stderr.strip(), file=sys.stderr)
        return p.returncode
    r = json.loads(p.stdout)
    b = r.get("baseline") or {}
    tl = r["tick_lateness_us"]
    ctrl = (r.get("roles", {}).get("controller") or {}).get("report") or {}
    fifo = ctrl.get("sched_fifo", {})
    print(f"window: {r['duration_s']:.1f} s of controller ticks; {r['ticks']} ticks measured "
          f"({r['ticks_unmeasured']} unmeasured), controller SCHED_FIFO "
          f"{'taken' if fifo.get('taken') else 'not used'}")
    if not b.get("available"):
        print(f"baseline: {b.get('error', 'none')}")
        print(f"tick lateness p99 {tl['p99']} us, missed ticks {r['missed_ticks']} (no cyclictest figure)")
        return 0
    print(f"baseline: cyclictest {b['policy']}, interval {b['interval_us']} us, {b['samples']} wake-ups")
    print(f"{'':28s}{'ours':>12s}{'cyclictest':>14s}{'ratio':>10s}")
    for q in ("p50", "p99", "p99.9", "max"):
        ours, base = tl.get(q), b.get(f"{q}_us")
        ratio = f"{ours / base:.2f}" if ours is not None and base else "-"
        print(f"{'tick lateness ' + q + ' (us)':28s}{ours if ours is not None else '-':>12}{base if base is not None else '-':>14}{ratio:>10s}")
    ratio = tl["p99"] / b["p99_us"] if b.get("p99_us") else None
    late, base_late = r["missed_ticks_timing"], b["late_over_1ms"]
    skipped = r["skipped_ticks"]
    base_skipped = max(0, b.get("wakeups_expected", b["samples"]) - b["samples"])
    print(f"{'woke > 1 ms late (count)':28s}{late:>12}{base_late:>14}{late / base_late if base_late else float('nan'):>10.2f}")
    print(f"{'periods never woken for':28s}{skipped:>12}{base_skipped:>14}"
          f"{skipped / base_skipped if base_skipped else float('nan'):>10.2f}")
    print(f"{'missed (late + never run)':28s}{r['missed_ticks']:>12}{base_late + base_skipped:>14}")
    print(f"p99 ratio {ratio:.2f} (target <= 1.2): {'met' if ratio is not None and ratio <= 1.2 else 'NOT met'}; "
          f"late ticks {late} vs cyclictest's wake-ups later than 1 ms {base_late}: "
          f"{'met' if late <= base_late else 'NOT met'}")
    print(f"(controller's own missed count {ctrl.get('missed_ticks', r['missed_ticks_controller'])}, "
          f"late and skipped deadlines; cyclictest window {b.get('window_s', float('nan')):.1f} s)")
    if args.json:
        print(json.dumps({"seconds": args.seconds, "tick_lateness_us": tl, "missed_ticks": r["missed_ticks"],
                          "baseline": b, "p99_ratio": ratio, "controller_sched_fifo": fifo}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
