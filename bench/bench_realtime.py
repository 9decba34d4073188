"""Real-time claim: the closed loop at 1 kHz beside cyclictest, both measured in the same window.

Runs `redbot-hil run --seconds S --baseline --json` (supervisor, plant, controller as three processes over
Zenoh on loopback; the supervisor starts cyclictest with the controller's first ticks and stops it at the
end) and prints:

    per tick (TICK_TIMING: every tick, the ticks run late without sleeping after a stall included)
        tick lateness p50/p99/p99.9/max, ticks woken > 1 ms late, periods never woken for
    per wake-up (the controller's exit report, controller.runtime.core.WakeupStats: cyclictest's own measure,
    one lateness per wake-up, the deadlines already past at a wake-up counted apart as caught up)
        wake-up lateness p50/p99/p99.9/max, wake-ups later than 1 ms, periods caught up (+ dropped)
    beside cyclictest's figures from the same window (1 ms interval) and their ratios; a verdict line
    for each target (p99 <= 1.2x cyclictest's, misses <= cyclictest's wake-ups later than 1 ms) under
    each definition; and the host's noise as cyclictest saw it (its skipped periods and max).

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
    wl = ctrl.get("wakeup_lateness_us") or {}
    w_ratio = None
    if wl.get("count"):
        print("per wake-up (controller's own, exact; cyclictest's measure; ours spins the last 200 us, "
              "cyclictest sleeps to the deadline):")
        for q in ("p50", "p99", "p99.9", "max"):
            ours, base = wl.get(q), b.get(f"{q}_us")
            rt = f"{ours / base:.3g}" if ours is not None and base else "-"
            print(f"{'wake-up lateness ' + q + ' (us)':28s}{ours:>12.1f}{base if base is not None else '-':>14}{rt:>10s}")
        w_late, w_caught = ctrl["wakeups_late_1ms"], ctrl["ticks_caught_up"] + ctrl["deadlines_dropped"]
        print(f"{'wake-ups (count)':28s}{wl['count']:>12}{b['samples']:>14}")
        print(f"{'wake-ups > 1 ms late':28s}{w_late:>12}{base_late:>14}"
              f"{w_late / base_late if base_late else float('nan'):>10.2f}")
        print(f"{'periods not woken for':28s}{w_caught:>12}{base_skipped:>14}"
              f"  (ours: caught up {ctrl['ticks_caught_up']}, dropped {ctrl['deadlines_dropped']})")
        w_ratio = wl["p99"] / b["p99_us"] if b.get("p99_us") else None
    else:
        print("per wake-up: the controller's report has no wakeup_lateness_us")

    def verdict(ok):
        return "met" if ok else "NOT met"

    print(f"verdict p99, per tick (TICK_TIMING, every tick incl. catch-up; saturates at 16383 us): ratio "
          f"{ratio:.2f} vs <= 1.2: {verdict(ratio is not None and ratio <= 1.2)}")
    print(f"verdict misses, per tick (ticks > 1 ms late) vs cyclictest's wake-ups later than 1 ms: "
          f"{late} vs {base_late}: {verdict(late <= base_late)}")
    if w_ratio is not None:
        print(f"verdict p99, per wake-up (one lateness per wake-up, as cyclictest): ratio {w_ratio:.3g} vs <= 1.2: "
              f"{verdict(w_ratio <= 1.2)}")
        print(f"verdict misses, per wake-up (wake-ups > 1000 us late, whole us, as cyclictest's histogram): "
              f"{w_late} vs {base_late}: {verdict(w_late <= base_late)}")
    print(f"host noise (cyclictest, same window): {base_skipped} of {b.get('wakeups_expected', '?')} periods never "
          f"woken for, max {b.get('max_us')} us, {b.get('overflows', 0)} wake-ups beyond its "
          f"{b.get('hist_max_us', '?')} us histogram")
    print(f"(controller's own missed count {ctrl.get('missed_ticks', r['missed_ticks_controller'])}, "
          f"late and skipped deadlines; cyclictest window {b.get('window_s', float('nan')):.1f} s)")
    if args.json:
        print(json.dumps({"seconds": args.seconds, "tick_lateness_us": tl, "missed_ticks": r["missed_ticks"],
                          "baseline": b, "p99_ratio": ratio, "controller_sched_fifo": fifo,
                          "wakeup_lateness_us": wl or None, "wakeup_p99_ratio": w_ratio,
                          "wakeups_late_1ms": ctrl.get("wakeups_late_1ms"),
                          "ticks_caught_up": ctrl.get("ticks_caught_up"),
                          "deadlines_dropped": ctrl.get("deadlines_dropped")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
