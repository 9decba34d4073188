"""A network on a longer (or shorter) time axis: the same spikes and joint angles, k times slower.

With t -> k t an IFA network's trajectory is kept when every rate is divided by k and every time constant
multiplied by k (v, d, v_thresh and c are dimensionless; g and the synaptic input are rates):

    divided by k      the groups' a, b and ginc, the weights w.*, the sensory input currents
    multiplied by k   the groups' tau, tau_s, t_reset_s, t_ref_s, the joints' lpf_tau_s, the sensory inputs'
                      hold_s, the start-up's preroll_s and ramp_s; the motor-pool gains gain.* (deg per Hz of
                      filtered rate: the filtered rate falls by k)
    kept              d, v_thresh, c, v0, the offsets, dt_s (the controller's tick), the reflexes (they act
                      on the body, whose time axis does not change), the target profiles (one cycle each)

So the frequency falls by k and phase and joint-angle profiles stay: a slower gait made from a walking
network (its walk is then searched again at the new speed: `redbot-hil evolve --stage walk --params FILE
--freq HZ`). The integration step stays, so the slowed network runs at a step k times finer in its own
time: the figures of a step-independent network (docs/reproduction.md) do not move.

    python -m controller.spiking.timescale IN.json --freq HZ --out OUT.json     k = measured frequency / HZ
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys

from controller.spiking.params import NetworkParams, params_from_dict, params_sha256

RATES = ("a", "b", "ginc")          # per-group genes divided by k
TIMES = ("tau",)                    # per-group genes multiplied by k


def measured_frequency_hz(params: NetworkParams) -> float:
    """The network's frequency at the reference step (its achieved block, else measured now)."""
    f = (params.achieved or {}).get("frequency_hz_at_reference_dt")
    if not f:
        from controller.spiking.stages import refigured

        f = refigured(params).get("frequency_hz_at_reference_dt")
    if not f:
        raise ValueError("the network does not oscillate at the reference step: no frequency to scale from")
    return float(f)


def factor_for(params: NetworkParams, freq_hz: float) -> float:
    """The time factor that brings the network's measured frequency to freq_hz."""
    from controller.spiking.stages import check_targets

    check_targets(freq_hz, float((params.target or {}).get("phase_deg", 90.0)))
    return measured_frequency_hz(params) / float(freq_hz)


def _scale_groups(genes: dict, groups: dict, k: float) -> None:
    for name in list(genes):
        kind, _, p = name.partition(".")
        if kind == "w":
            genes[name] /= k
        elif kind == "gain":
            genes[name] *= k
        elif kind in groups and p in RATES:
            genes[name] /= k
        elif kind in groups and p in TIMES:
            genes[name] *= k


def stretched(params: NetworkParams, factor: float, freq_hz: float | None = None) -> NetworkParams:
    """The network with its time axis stretched by factor (> 1: slower). Its target frequency becomes freq_hz
    (what was asked for) or the old one / factor; its `achieved` block is measured again; its stages end with
    {"name": "timescale", "factor", "base_sha256"}."""
    from controller.spiking.stages import refigured

    k = float(factor)
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"time factor {factor!r}: must be a finite number > 0")
    d = copy.deepcopy(params.to_dict())
    base_sha256 = params_sha256(params)
    topo = d["topology"] if isinstance(d["topology"], dict) else params.topology.to_dict()
    d["topology"] = topo
    d.pop("topology_sha256", None)          # an inline topology: its hash is written anew
    _scale_groups(d["genes"], topo["groups"], k)
    for group in topo["groups"].values():   # the topology's defaults describe the same scaled network
        for p in RATES:
            group[p] /= k
        for p in TIMES:
            group[p] *= k
    for w in topo["weights"]:
        topo["weights"][w] /= k
    for g in topo["gains"]:
        topo["gains"][g] *= k
    for joint in topo["joints"].values():
        joint["lpf_tau_s"] *= k
    for key in ("tau_s", "t_reset_s", "t_ref_s"):
        d[key] *= k
    fb = d.get("feedback") or {}
    for pathway in fb.get("inputs", []):
        for key, scale in (("current", 1.0 / k), ("hold_s", k)):
            if key in pathway:
                pathway[key] *= scale
    for key in ("preroll_s", "ramp_s"):
        if key in (fb.get("startup") or {}):
            fb["startup"][key] *= k
    target = d.get("target") or {}
    if target.get("frequency_hz"):
        target["frequency_hz"] = float(freq_hz) if freq_hz is not None else target["frequency_hz"] / k
    d["stages"] = [*d.get("stages", []), {"name": "timescale", "factor": k, "base_sha256": base_sha256,
                                          "generations": 0, "fitness": None, "wall_s": None, "converged": True}]
    out = params_from_dict(d, "<timescale>")
    out.topology_ref = None
    out.achieved = refigured(out)
    return out


def main(argv: list[str] | None = None) -> int:
    from common.errors import UsageError
    from controller.spiking.params import load_params, save_params

    p = argparse.ArgumentParser(prog="python -m controller.spiking.timescale", description=__doc__.split("\n")[0])
    p.add_argument("params", help="parameter file to scale")
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument("--freq", type=float, metavar="HZ", help="the frequency to bring it to (0.5..3.5 Hz)")
    how.add_argument("--factor", type=float, metavar="K", help="stretch time by K (> 1: slower)")
    p.add_argument("--out", required=True, help="parameter file to write")
    a = p.parse_args(argv)
    try:
        params = load_params(a.params)
        k = factor_for(params, a.freq) if a.freq is not None else a.factor
        out = stretched(params, k, a.freq)
        save_params(out, a.out)
    except (UsageError, ValueError, OSError) as e:
        print(f"timescale: {e}", file=sys.stderr)
        return 2
    f = out.achieved.get("frequency_hz_at_reference_dt")
    print(json.dumps({"factor": k, "frequency_hz_at_reference_dt": f, "out": a.out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
