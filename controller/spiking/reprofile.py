"""A network's joint profile fitted anew: the staged GA's last stages run again on an evolved network.

The hierarchical GA sets the oscillator first (frequency, then the hip-to-knee phase) and the joint-angle
profile last, from the motor pools. So a network keeps its rhythm and takes another profile when only the
profile stages run again: its oscillator genes stay, its hip and knee pools are evolved and their gains
fitted to the new profile (StagedEvolution.run_profile, the same stages as `evolve --profile`). The walk
stage starts from such a network when the network's own profile cannot be walked (`evolve --stage walk
--profile FILE.csv`: the bundled human profile cannot be walked free planar on the welded-ankle RedBot, a
planned gait can).

    python -m controller.spiking.reprofile IN.json --profile FILE.csv --out OUT.json [--seed N]
"""
from __future__ import annotations

import argparse
import copy
import json
import sys

from controller.spiking.params import NetworkParams, params_from_dict, params_sha256


def reprofiled(params: NetworkParams, profile, seed: int = 0) -> NetworkParams:
    """params with its hip and knee pools fitted to profile (a gaitdata.GaitProfile); frequency and phase are
    its target's. Its target gains the profile, its `achieved` block is measured again and its stages end with
    the two profile stages' results and {"name": "reprofile", "profile", "seed", "base_sha256"}. The same
    inputs give the same file (no wall times in it), so a walk stage from it can be resumed."""
    from controller.spiking import fitness as fit
    from controller.spiking.stages import evolution_for, refigured

    ev = evolution_for(params, seed)         # the file's own target and model; ValueError without a target
    target = dict(params.target)
    hip_ref, knee_ref = profile.resample(fit.N_PROFILE)
    genes, results, info = ev.run_profile(params.genes, hip_ref, knee_ref)
    d = copy.deepcopy(params.to_dict())
    base_sha256 = params_sha256(params)
    d["genes"] = {n: float(v) for n, v in zip(params.network.gene_names, genes)}
    target.update(profile=profile.source, profile_shift_samples=int(info["shift"]),
                  profile_hip_deg=hip_ref.tolist(), profile_knee_deg=knee_ref.tolist())
    d["target"] = target
    d["stages"] = [*d.get("stages", []), *({**r.to_dict(), "wall_s": None} for r in results),
                   {"name": "reprofile", "profile": profile.source, "seed": int(seed), "base_sha256": base_sha256,
                    "generations": 0, "fitness": None, "wall_s": None, "converged": True}]
    out = params_from_dict(d, "<reprofile>")
    out.topology_ref = params.topology_ref
    out.achieved = refigured(out)
    return out


def main(argv: list[str] | None = None) -> int:
    from controller.spiking.gaitdata import GaitDataError, load_profile
    from controller.spiking.params import load_params, save_params

    p = argparse.ArgumentParser(prog="python -m controller.spiking.reprofile", description=__doc__.split("\n")[0])
    p.add_argument("params", help="parameter file whose profile is fitted anew")
    p.add_argument("--profile", required=True, metavar="human|FILE.csv", help="the joint-angle profile to fit")
    p.add_argument("--seed", type=int, default=0, help="the profile stages' seed (default 0)")
    p.add_argument("--out", required=True, help="parameter file to write")
    a = p.parse_args(argv)
    try:
        out = reprofiled(load_params(a.params), load_profile(a.profile), a.seed)
        save_params(out, a.out)
    except (GaitDataError, ValueError, OSError) as e:
        print(f"reprofile: {e}", file=sys.stderr)
        return 2
    ach = out.achieved
    print(json.dumps({k: ach.get(k) for k in ("frequency_hz_at_reference_dt", "phase_deg_at_reference_dt",
                                                 "mse_hip_deg2", "mse_knee_deg2", "mse_hip_deg2_at_reference_dt",
                                                 "mse_knee_deg2_at_reference_dt")} | {"out": a.out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
