"""The supervisor's report: JSON file, a human-readable table (rich) and PNG plots (matplotlib, Agg).

    write_json(report, path)                       one JSON object (NaN never appears: the metrics give None)
    render_table(report) -> rich.table.Table       the headline figures, baseline beside ours when present;
                                                   a latency whose clocks differ: "n/a (reason)"; with the
                                                   controller's exit report (`redbot-hil run`), its wake-up
                                                   lateness (cyclictest's measure) beside cyclictest's
    print_table(report, file=None)
    write_plots(metrics, out_dir, baseline=None, valid=None) -> list[str]
        latency_histogram.png   one-way (command, feedback) and loop latency histograms (only the
                                series `valid` (report["latency_valid"]) allows)
        tick_lateness.png       every tick's lateness over time (TICK_TIMING), the 1-period miss line,
                                and cyclictest's p99 from the same window when given
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def write_json(report: dict, path: str | Path) -> None:
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
    tmp.replace(p)   # a reader never sees half a report


def _us(d: dict | None, key: str) -> str:
    v = None if not d else d.get(key)
    return "-" if v is None else f"{v:,.1f}"


def _latency(report: dict, key: str) -> str:
    d = report.get(key)
    if d is None and key in (report.get("latency_na") or {}):
        return f"n/a ({report['latency_na'][key]})"
    return f"{_us(d, 'p50')} / {_us(d, 'p99')} / {_us(d, 'max')}"


def render_table(report: dict):
    from rich.table import Table

    t = Table(title="redbot-hil run: supervisor report", show_lines=False)
    t.add_column("figure")
    t.add_column("value", justify="right")
    b = report.get("baseline") or {}
    has_b = bool(b.get("available"))
    if has_b:
        t.add_column("cyclictest (same window)", justify="right")
    rows: list[tuple] = [
        ("duration_s", f"{report.get('duration_s', 0):.2f}"),
        ("distance_m", "-" if report.get("distance_m") is None else f"{report['distance_m']:.3f}"),
        ("fell", str(report.get("fell"))),
        ("ticks", str(report.get("ticks"))),
        ("ticks woken > 1 period late", str(report.get("missed_ticks_timing")), str(b.get("late_over_1ms", "-"))),
        ("deadlines never woken for", str(report.get("skipped_ticks")),
         str(max(0, b["wakeups_expected"] - b["samples"])) if has_b and "wakeups_expected" in b else "-"),
        ("missed_ticks (late + never woken)", str(report.get("missed_ticks"))),
    ]
    tl = report.get("tick_lateness_us")
    for k in ("p50", "p99", "p99.9", "max"):
        base = b.get(f"{k}_us") if has_b else None
        rows.append((f"tick lateness {k} (us)", _us(tl, k), "-" if base is None else str(base)))
    for name, key in (("command jitter", "command_jitter_us"), ("one-way latency", "latency_us"),
                      ("loop latency", "loop_latency_us")):
        rows.append((f"{name} p50 / p99 / max (us)", _latency(report, key)))
    ctrl = ((report.get("roles") or {}).get("controller") or {}).get("report") or {}
    wake = ctrl.get("wakeup_lateness_us")
    if wake and wake.get("count"):   # `redbot-hil run`: one lateness per wake-up, as cyclictest measures
        rows.append(("controller wake-up lateness p50 / p99 / max (us)", _us(wake, "p50") + " / " + _us(wake, "p99")
                     + " / " + _us(wake, "max"),
                     " / ".join(str(b.get(f"{k}_us", "-")) for k in ("p50", "p99", "max")) if has_b else "-"))
        rows.append(("controller wake-ups > 1 ms late (of wake-ups)", f"{ctrl.get('wakeups_late_1ms')} "
                     f"(of {wake['count']})", f"{b.get('late_over_1ms', '-')} (of {b.get('samples', '-')})" if has_b else "-"))
        rows.append(("controller ticks caught up without sleeping", str(ctrl.get("ticks_caught_up"))))
    ctrl_loop = ctrl.get("loop_latency_us")
    if ctrl_loop:   # `redbot-hil run`: the controller's own round trip (one clock: always valid)
        rows.append(("loop latency at the controller p50 / p99 / max (us)",
                     " / ".join("-" if ctrl_loop.get(k) is None else f"{ctrl_loop[k]:,.1f}" for k in ("p50", "p99", "max"))))
    rows += [
        ("late commands", str(report.get("late_commands"))),
        ("frames sent / received / lost", f"{report.get('frames_sent')} / {report.get('frames_received')} / "
                                          f"{report.get('frames_lost')}"),
        ("frames rejected", str(report.get("frames_rejected"))),
        ("watchdog events", str(report.get("watchdog_events"))),
    ]
    for r in rows:
        t.add_row(*(r + ("",) * (3 - len(r)) if has_b else r[:2]))
    if b and not has_b:
        t.caption = f"baseline: {b.get('error')}"
    elif has_b:
        t.caption = f"baseline: cyclictest {b.get('policy')}, {b.get('samples')} wake-ups"
    clock = report.get("latency_clock") or "latencies compare sender stamps with arrivals on this host's CLOCK_MONOTONIC"
    t.caption = f"{t.caption}; latency clocks: {clock}" if t.caption else f"latency clocks: {clock}"
    return t


def print_table(report: dict, file=None) -> None:
    from rich.console import Console

    console = Console(file=file)
    if not console.is_terminal:
        console = Console(file=file, width=120)   # a pipe or log: no wrapping inside the rows
    console.print(render_table(report))


def write_plots(metrics, out_dir: str | Path, baseline: dict | None = None, valid: dict | None = None) -> list[str]:
    """PNGs from a supervisor.metrics.LoopMetrics; returns the paths written. `valid`: report["latency_valid"]
    (a latency series whose clocks differ is left out of the histogram)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    lat = {name: v for name, v in metrics.latency_values_us().items()
           if valid is None or valid.get(f"{name}_latency_us", True)}
    fig, ax = plt.subplots(figsize=(7, 4))
    allv = np.concatenate([v for v in lat.values() if v.size] or [np.ones(1)])
    bins = np.logspace(np.log10(max(float(allv.min()), 1.0)), np.log10(max(float(allv.max()), 10.0)) + 1e-9, 80)
    for name, v in lat.items():
        if v.size:
            ax.hist(np.clip(v, bins[0], bins[-1]), bins=bins, histtype="step", label=f"{name} (n={v.size})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("latency (us, log); sender stamp -> arrival on this host's CLOCK_MONOTONIC")
    ax.set_ylabel("frames")
    ax.set_title("one-way (command, feedback) and loop latency")
    if any(v.size for v in lat.values()):
        ax.legend()
    fig.tight_layout()
    p = out / "latency_histogram.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(str(p))

    t_ns, us = metrics.tick_series()
    fig, ax = plt.subplots(figsize=(9, 4))
    if t_ns.size:
        ax.plot((t_ns - t_ns[0]) / 1e9, us, ".", ms=1.5, label=f"tick lateness (n={us.size})")
        ax.axhline(metrics.tick_period_ns / 1e3, color="r", lw=0.8, label="one period (miss above)")
        if baseline and baseline.get("available") and baseline.get("p99_us") is not None:
            ax.axhline(baseline["p99_us"], color="k", ls="--", lw=0.8, label="cyclictest p99 (same window)")
        ax.set_yscale("symlog", linthresh=100)
        ax.set_ylim(0, max(float(us.max()), metrics.tick_period_ns / 1e3) * 1.5)
        ax.legend(loc="upper right", fontsize="small")
    ax.set_xlabel("time since first tick (s); blank stretches: deadlines skipped after a stall")
    ax.set_ylabel("lateness (us)")
    ax.set_title("controller tick lateness over time (TICK_TIMING)")
    fig.tight_layout()
    p = out / "tick_lateness.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(str(p))
    return paths
