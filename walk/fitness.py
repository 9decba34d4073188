"""The walk stage's score: how far the robot walked without falling, upright and without wasting energy.

    score(walk, seconds) -> float      minimised by the optimisers (lower is better)
    evaluate(genome, x, config, seconds, trials=1) -> dict   one candidate walked in the closed loop, its score

The score rewards forward distance (m), then every second the robot stayed up (UP_W per s) and not falling
at all (STANDING_BONUS), and penalises torso pitch wobble (RMS about the reflexes' reference) and energy
(cost of transport). So walking forward beats standing still, standing beats falling early, and a
candidate that walks a few metres before it falls still shows the way (the shaping a walk search needs).
A simulation that diverges (non-finite state, a MuJoCo error) scores as a fall at its start.
With faults in the config (a lossy or late bus) the candidate walks `trials` times in the real-time model
(walk.closedloop), fault seeds config.faults.seed + 0..trials-1; its score is the mean, its walk the worst.
"""
from __future__ import annotations

import math

import numpy as np

UP_W = 0.1               # per second the robot stayed up
STANDING_BONUS = 2.0     # for not falling at all
FALL_S = 2.0             # a failed simulation: as a fall at once (per second of the run)
PITCH_W = 0.5            # per radian of RMS pitch error
COT_W = 0.05             # per unit of cost of transport
ROBOT_MASS_KG = 1.2


def score(walk, seconds: float, pitch_ref_rad: float = 0.0) -> float:
    up_s = walk.fell_at_s if walk.fell and walk.fell_at_s is not None else walk.seconds
    if walk.diverged:
        return FALL_S * seconds
    pitch = walk.pitch_rad[np.isfinite(walk.pitch_rad)] if walk.pitch_rad.size else np.zeros(1)
    rms = float(np.sqrt(np.mean((pitch - pitch_ref_rad) ** 2))) if pitch.size else math.pi
    dist = walk.distance_m if math.isfinite(walk.distance_m) else 0.0
    cot = walk.energy_j / (ROBOT_MASS_KG * 9.81 * dist) if dist > 0.05 else 0.0
    return -dist - UP_W * up_s - (0.0 if walk.fell else STANDING_BONUS) + PITCH_W * rms + COT_W * min(cot, 100.0)


def evaluate(genome, x, config, seconds: float, trials: int = 1) -> dict:
    """Walk candidate x of genome (walk.genome.WalkGenome) for `seconds` in the closed loop; never raises for
    what the candidate does (a failing simulation is a fall, counted as diverged)."""
    from controller.spiking.source import from_params

    params = genome.params(x)
    ref = math.radians(params.feedback["reflexes"]["pitch_ref_deg"])
    faulty = config.faults.active
    runs = []
    for j in range(trials if faulty else 1):
        cfg = config if not j else config.model_copy(update={"faults": config.faults.model_copy(
            update={"seed": config.faults.seed + j})})
        runs.append(_walk(params, cfg, seconds, ref, from_params))
    if len(runs) == 1:
        return runs[0]
    worst = min(runs, key=lambda r: (not r["fell"], r["distance_m"]))
    return {**worst, "score": float(np.mean([r["score"] for r in runs])), "trials": len(runs),
            "trial_distances_m": [r["distance_m"] for r in runs], "trials_fell": sum(r["fell"] for r in runs)}


def _walk(params, config, seconds: float, ref: float, from_params) -> dict:
    from walk.closedloop import ClosedLoop

    try:
        w = ClosedLoop(config, cpg=from_params(params, config)).run(seconds, until_fall=True)
    except (ValueError, FloatingPointError, RuntimeError) as e:
        return {"score": FALL_S * seconds, "distance_m": 0.0, "fell": True, "fell_at_s": 0.0, "diverged": True,
                "error": f"{type(e).__name__}: {e}"[:200]}
    return {"score": score(w, seconds, ref), **w.as_dict()}
