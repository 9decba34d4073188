"""The supervisor's report: JSON file, a human-readable summary and table (rich) and PNG plots (matplotlib, Agg).

    write_json(report, path)                       one JSON object (NaN never appears: the metrics give None)
    fell_at_s(report) -> float | None              the fall, in seconds after the controller's first tick
                                                   (real time) or the supervisor's first frame (lock step)
    verdict(report) -> str                         one line: walked X m in Y s, did not fall / fell at T s;
                                                   real time held, or N deadlines missed (beside cyclictest's
                                                   count when it ran); lock step: plant time and wall time
    settings_lines(report) -> list[str]            what ran: gait, parameter file, mode, transport, plant
    render_table(report) -> rich.table.Table       the figures, baseline beside ours when present; a latency
                                                   whose clocks differ: "n/a (reason)"; with the controller's
                                                   exit report (`redbot-hil run`), its wake-up lateness
                                                   (cyclictest's measure) beside cyclictest's; lock step leaves
                                                   out what has no meaning there (deadlines, jitter)
    print_table(report, file=None)                 "interrupted after N s" (a partial report), the verdict, the
                                                   settings, the table, the files --plot wrote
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


def _role_report(report: dict, role: str) -> dict:
    return ((report.get("roles") or {}).get(role) or {}).get("report") or {}


def _mode(report: dict) -> str:
    return (report.get("run") or {}).get("mode") or (report.get("config") or {}).get("mode") or "realtime"


def fell_at_s(report: dict) -> float | None:
    """When the torso fell (common.config.fallen): in lock step, in plant time (the body states seen up
    to the fall, one per command period); in real time, in seconds after the controller's first tick (`redbot-hil
    run`) or after the supervisor's first frame; None when it did not fall."""
    at = report.get("fell_at_ns")
    if at is None:
        return None
    hz = (report.get("config") or {}).get("command_hz")
    if _mode(report) == "lockstep" and report.get("fell_at_command") is not None and hz:
        return round(report["fell_at_command"] / hz, 6)
    t0 = _role_report(report, "controller").get("tick0_ns") or report.get("first_rx_ns")
    return None if not t0 else max(0.0, (at - t0) / 1e9)


def _times(report: dict) -> tuple[float | None, float | None]:
    """(plant seconds, wall seconds) of the loop: in real time both are the run time."""
    wall = report.get("duration_s")
    if _mode(report) != "lockstep":
        return wall, wall
    plant = _role_report(report, "plant").get("sim_time_s")
    return plant, _role_report(report, "controller").get("duration_s") or wall


def verdict(report: dict) -> str:
    """One line: how far it walked and whether it fell; whether real time held (or lock step's two clocks)."""
    plant_s, wall_s = _times(report)
    dist = report.get("distance_m")
    lock = _mode(report) == "lockstep"
    in_s = "" if plant_s is None else f" in {plant_s:.1f} s" + (" of plant time" if lock else "")
    if dist is None:
        walk = "no body state received: nothing says where the robot went"
    elif report.get("fell"):
        at = report.get("fell_at_s", fell_at_s(report))
        walk = f"fell{'' if at is None else f' at {at:.2f} s'} (walked {dist:.2f} m{in_s})"
    else:
        walk = f"walked {dist:.2f} m{in_s}, did not fall"
    if lock:
        ratio = f", {plant_s / wall_s:.1f}x real time" if plant_s and wall_s else ""
        wall = "" if wall_s is None else f"{wall_s:.2f} s of wall time{ratio}; "
        return f"{walk}; lock step: {wall}no deadlines to miss"
    ticks = report.get("ticks") or 0
    missed = (report.get("deadline_misses") or {}).get("total")
    if not ticks:
        rt = "no tick timing received (is a controller running?)"
    elif not missed:
        rt = f"real time held: no deadline missed in {ticks:,} ticks"
    else:
        rt = (f"{missed:,} deadlines missed in {ticks:,} ticks ({report.get('missed_ticks_timing', 0):,} woken "
              f"> 1 period late, {report.get('skipped_ticks', 0):,} never woken, "
              f"{report.get('late_commands', 0):,} late commands)")
    b = report.get("baseline") or {}
    if b.get("available"):
        rt += f"; cyclictest, same window: {b.get('late_over_1ms', '-')} of {b.get('samples', '-')} wake-ups > 1 ms late"
    return f"{walk}; {rt}"


def settings_lines(report: dict) -> list[str]:
    """What ran, from `redbot-hil run`'s "run" section, else from the supervisor's own "config"."""
    r, c = report.get("run") or {}, report.get("config") or {}
    mode = r.get("mode") or c.get("mode")
    if not (r or c):
        return []
    rates = f"{r.get('tick_hz', c.get('tick_hz')):g} Hz ticks, {r.get('command_hz', c.get('command_hz')):g} Hz commands"
    lines = [f"mode      {mode} ({rates})" + (f", {r['seconds']:g} s" if r.get("seconds") else "")]
    if r:
        params = r.get("params") or "bundled controller/data/gait_1p5hz_human.json"
        lines.insert(0, f"gait      {r.get('gait')} (cpg {r.get('cpg')}"
                        + (f"; parameter file {params})" if r.get("cpg") == "ifa" else ")"))
        eps = ", ".join(f"{k} {v}" for k, v in (r.get("endpoints") or {}).items())
        lines.append(f"transport {r.get('transport')}" + (f": {eps}" if eps else ""))
        lines.append(f"plant     {r.get('plant')} on a {r.get('root')}; robot {r.get('robot_id')}")
    else:
        lines.append(f"transport {c.get('transport')}; plant root {c.get('plant_root')}; robot {c.get('robot_id')}")
    return lines


def render_table(report: dict):
    from rich.table import Table

    lock = _mode(report) == "lockstep"
    t = Table(title="redbot-hil: supervisor report", show_lines=False)
    t.add_column("figure")
    t.add_column("value", justify="right")
    b = report.get("baseline") or {}
    has_b = bool(b.get("available")) and not lock
    if has_b:
        t.add_column("cyclictest (same window)", justify="right")
    fell = report.get("fell")
    at = report.get("fell_at_s", fell_at_s(report))
    rows: list[tuple] = [
        ("distance_m", "-" if report.get("distance_m") is None else f"{report['distance_m']:.3f}"),
        ("fell", "yes" + ("" if at is None else f", at {at:.2f} s") if fell else "no" if fell is False else "-"),
    ]
    if lock:
        plant_s, wall_s = _times(report)
        rows += [("plant time (s)", "-" if plant_s is None else f"{plant_s:.2f}"),
                 ("wall time (s)", "-" if wall_s is None else f"{wall_s:.2f}")]
    else:
        rows += [
            ("run time (s, first to last command)", f"{report.get('duration_s') or 0:.2f}"),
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
        rows.append(("command jitter p50 / p99 / max (us)", _latency(report, "command_jitter_us")))
    for name, key in (("one-way latency", "latency_us"), ("loop latency", "loop_latency_us")):
        rows.append((f"{name} p50 / p99 / max (us)", _latency(report, key)))
    ctrl = _role_report(report, "controller")
    wake = ctrl.get("wakeup_lateness_us")
    if wake and wake.get("count") and not lock:   # `redbot-hil run`: one lateness per wake-up, as cyclictest measures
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
    if not lock:
        rows.append(("late commands", str(report.get("late_commands"))))
    rows += [
        ("frames sent / received / lost", f"{report.get('frames_sent')} / {report.get('frames_received')} / "
                                          f"{report.get('frames_lost')}"),
        ("frames rejected", str(report.get("frames_rejected"))),
        ("watchdog events", str(report.get("watchdog_events"))),
    ]
    for r in rows:
        t.add_row(*(r + ("",) * (3 - len(r)) if has_b else r[:2]))
    if b and not b.get("available"):
        t.caption = f"baseline: {b.get('error')}"
    elif has_b:
        t.caption = f"baseline: cyclictest {b.get('policy')}, {b.get('samples')} wake-ups"
    clock = report.get("latency_clock") or "latencies compare sender stamps with arrivals on this host's CLOCK_MONOTONIC"
    t.caption = f"{t.caption}; latency clocks: {clock}" if t.caption else f"latency clocks: {clock}"
    return t


def print_table(report: dict, file=None) -> None:
    """The report for a person: interrupted or not, the verdict, the settings, the table, the plots written."""
    from rich.console import Console

    console = Console(file=file)
    if not console.is_terminal:
        console = Console(file=file, width=120)   # a pipe or log: no wrapping inside the rows
    stop = report.get("interrupted")
    if stop:
        after = stop.get("after_s")
        console.print(f"[bold]interrupted after {after or 0:.1f} s[/bold]"
                      + (f" ({stop['signal']})" if stop.get("signal") else "")
                      + (" while the roles started" if stop.get("during") == "start-up" else "")
                      + ": partial report", highlight=False)
    if not set(report) - {"interrupted", "run", "endpoints", "fell_at_s"}:
        console.print("no supervisor report (it was not running yet)", highlight=False)
        return
    console.print(f"[bold]{verdict(report)}[/bold]", highlight=False, soft_wrap=True)
    for line in settings_lines(report):
        console.print(line, highlight=False, soft_wrap=True)
    console.print(render_table(report))
    for p in report.get("plots") or []:
        console.print(f"wrote {p}", highlight=False, soft_wrap=True)
    video = report.get("video") or {}
    if video:
        console.print(f"wrote {video['path']} ({video.get('frames')} frames)" if video.get("path") else
                      f"video not written: {video.get('error')}", highlight=False, soft_wrap=True)


def _plain_log_ticks(axis) -> None:
    """Log-axis labels as plain numbers (1-2-5 steps over at most two decades, else decades), minor ticks
    unlabelled: labels never overlap."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    decades = np.log10(max(hi, 1e-9) / max(lo, 1e-9))
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if decades <= 2.2 else (1.0,), numticks=12))
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:,.0f}" if v >= 1 else f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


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
    _plain_log_ticks(ax.xaxis)
    _plain_log_ticks(ax.yaxis)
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
        ax.set_ylim(-8, max(float(us.max()), metrics.tick_period_ns / 1e3) * 1.5)   # 0 us above the axis line
        ax.legend(loc="upper right", fontsize="small")
    skipped = metrics.skipped_ticks()
    ax.set_xlabel(f"time since first tick (s); points at 0: ticks on time; {skipped} deadline"
                  f"{'' if skipped == 1 else 's'} skipped after a stall (never woken, not drawn)")
    ax.set_ylabel("lateness (us)")
    ax.set_title("controller tick lateness over time (TICK_TIMING)")
    fig.tight_layout()
    p = out / "tick_lateness.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(str(p))
    return paths
