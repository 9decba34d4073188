"""The closed loop's figures in a run's report: the feedback the controller had, the faults the bus carried (as
its senders injected them and as the supervisor saw them), and the plant's disturbances with how the robot took
them.

    summarize(report, faults_config, plant_config) -> dict
        root, slope_deg, friction        what the plant ran on
        feedback_age_us                  age of the feedback the controller held at each command (wall clock)
        fallbacks                        the controller's open-loop periods (feedback older than its timeout)
        faults                           per path (cmd: servo/cmd, fb: servo/state): injected and observed
        pushes                           each push: time_s, impulse_ns, applied, survived

Observed loss is the supervisor's seq gaps on the path's streams; `lost_expected` is what the injection
explains, frame by frame: the frames the sender dropped whose seq lies inside the window the supervisor saw (a
frame lost before its first arrival or after its last cannot show as a gap) and, on the feedback path, the
seqs of commands that lost a frame (never complete, so never answered). With controller.command_repeat N
(`copies`) a command's frame counts as lost when all N copies of it were (a lost copy whose twin came leaves
no gap). `loss_exact` says whether the two agree. Observed delay is the one-way latency (sender stamp to
arrival) of the path's frames, which includes the transport's own latency (tens of microseconds on loopback).
A lost command that lock step sends again arrives once, late, so in lock step a loss shows as resends, not as
gaps.
"""
from __future__ import annotations

from collections import Counter

from bus.faults import PATHS
from bus.frames import SEQ_MOD
from bus.ids import TOPIC

SENDER = {"cmd": "controller", "fb": "plant"}
LATENCY = {"cmd": "command_latency_us", "fb": "feedback_latency_us"}
STREAMS = {path: tuple(f.name for f, topic in TOPIC.items() if topic == PATHS[path]) for path in PATHS}


def _role(report: dict, role: str) -> dict:
    return ((report.get("roles") or {}).get(role) or {}).get("report") or {}


def _window(seqs, stream: dict) -> set[int]:
    """The seqs that fall inside [first_seq, last_seq] of what the supervisor saw of a stream (no wrap)."""
    first, last = stream.get("first_seq"), stream.get("last_seq")
    if first is None or last is None or last < first:
        return set()
    return {s for s in seqs if first <= s <= last}


def _all_copies_lost(lost_seqs: dict, copies: int) -> dict:
    """Per stream, the seqs whose every copy was lost (a seq listed once per copy the sender dropped)."""
    return {name: [seq for seq, k in Counter(seqs).items() if k >= copies] for name, seqs in lost_seqs.items()}


def _faults(report: dict, faults_config: dict) -> dict:
    out = {}
    streams = report.get("streams") or {}
    sent = {path: (_role(report, SENDER[path]).get("faults") or {}).get(path) or {} for path in PATHS}
    copies = {"cmd": int(_role(report, "controller").get("command_repeat") or 1), "fb": 1}
    gone = {path: _all_copies_lost(sent[path].get("lost_seqs") or {}, copies[path]) for path in PATHS}
    # a command with a lost frame is never answered: its seq is missing from every feedback stream too
    unanswered = {seq for seqs in gone["cmd"].values() for seq in seqs}
    for path in PATHS:
        spec = faults_config.get(path) or {}
        if not any(spec.get(k) for k in ("loss", "delay_ms", "jitter_ms", "bursts")):
            continue
        seen = {name: streams[name] for name in STREAMS[path] if name in streams}
        lost_seqs = gone[path]
        wraps = any((s.get("received", 0) + s.get("missing", 0)) >= SEQ_MOD for s in seen.values())
        explained = None
        if not wraps:
            explained = sum(len(_window(lost_seqs.get(name, []), s) | (_window(unanswered, s) if path == "fb" else set()))
                            for name, s in seen.items())
        observed_lost = sum(s.get("missing", 0) for s in seen.values())
        lat = report.get(LATENCY[path]) or {}
        c = sent[path]
        out[path] = {
            "injected": {"loss": spec.get("loss", 0.0), "delay_ms": spec.get("delay_ms", 0.0),
                         "jitter_ms": spec.get("jitter_ms", 0.0), "bursts": spec.get("bursts", []),
                         "copies": copies[path],
                         "frames": c.get("frames"), "lost": (c.get("lost") or 0) + (c.get("burst_lost") or 0),
                         "lost_random": c.get("lost"), "lost_in_bursts": c.get("burst_lost"),
                         "delayed": c.get("delayed"), "mean_delay_ms": c.get("mean_delay_ms")},
            "observed": {"frames_received": sum(s.get("received", 0) for s in seen.values()), "lost": observed_lost,
                         "lost_expected": explained,
                         "loss_exact": None if explained is None else observed_lost == explained,
                         "one_way_latency_ms": {k: round(lat[k] / 1000.0, 4) for k in ("p50", "p99", "max")
                                                if lat.get(k) is not None}},
        }
    return out


def _pushes(report: dict, plant_world: dict, fell_at_s: float | None) -> list[dict]:
    planned = sorted(tuple(p) for p in plant_world.get("pushes_planned") or [])
    applied = {round(t, 6) for t, _ in (plant_world.get("pushes_applied") or [])}
    out = []
    for i, (t, j) in enumerate(planned):
        nxt = planned[i + 1][0] if i + 1 < len(planned) else None
        if fell_at_s is not None and fell_at_s < t:
            survived = None                          # down before this push
        elif fell_at_s is not None and (nxt is None or fell_at_s < nxt):
            survived = False                         # fell after it, before the next one
        else:
            survived = True
        out.append({"time_s": t, "impulse_ns": j, "applied": round(t, 6) in applied, "survived": survived})
    return out


def summarize(report: dict, faults_config: dict, fell_at_s: float | None) -> dict:
    """The closed-loop keys of a run report (see the module docstring) from the supervisor's and the roles'
    own reports; `faults_config` is the run's config `faults` section as a dict."""
    ctrl, world = _role(report, "controller"), _role(report, "plant").get("world") or {}
    return {
        "root": world.get("root") or (report.get("config") or {}).get("plant_root"),
        "slope_deg": world.get("slope_deg"),
        "friction": world.get("friction"),
        "feedback_age_us": ctrl.get("feedback_age_us"),
        "fallbacks": ctrl.get("fallbacks"),
        "faults": _faults(report, faults_config),
        "pushes": _pushes(report, world, fell_at_s),
    }
