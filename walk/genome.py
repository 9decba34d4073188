"""What the walk stage evolves: a network's feedback gains and its profile genes, as one flat vector.

    WalkGenome(base_params)        .names, .lower, .upper, .start (the base network's values)
        .params(x) -> NetworkParams    the base network with x written in (a self-contained parameter file)

Genes, each with its bounds:
  - `reflex.<gain>`     the reflexes of controller.feedback (GAINS: torso servo, swing placement);
  - `input.<signal>`    the current of each sensory pathway (controller.spiking.inputs): a touchdown of one
                        foot into the other hip's half-centre neuron (a contralateral phase reset);
  - `gain.*`, `offset.*`   the network's profile genes (motor-pool gains and joint offsets), within the
                        spread of their own bounds; the oscillator genes (frequency, phase) are kept.
The start-up (preroll past the network's transient, a ramp from standing) is fixed, not evolved.
"""
from __future__ import annotations

import copy

import numpy as np

from controller.feedback import GAINS
from controller.spiking.params import NetworkParams, period_of

INPUT_CURRENT_MAX = 600.0
GAIN_SPREAD = 0.6            # a motor-pool gain may move this far either side of the base network's value
OFFSET_SPREAD_DEG = 30.0
RAMP_S = 2.0
HOLD_S = 0.03


def _inputs(params: NetworkParams) -> list[tuple[str, str]]:
    """(signal, neuron) of the contralateral touchdown pathways the network's roles allow."""
    roles = params.topology.roles
    if "hip_left" not in roles or "hip_right" not in roles:
        return []
    return [("touchdown_left", roles["hip_right"]), ("touchdown_right", roles["hip_left"])]


class WalkGenome:
    def __init__(self, base: NetworkParams):
        self.base = base
        names, lo, hi, start = [], [], [], []
        fb = (base.feedback or {}).get("reflexes", {})
        for g, (default, low, high, _) in GAINS.items():
            names.append(f"reflex.{g}")
            lo.append(low)
            hi.append(high)
            start.append(float(fb.get(g, default)))
        old = {(p["signal"], p["neuron"]): p.get("current", 0.0) for p in (base.feedback or {}).get("inputs", [])}
        self._inputs = _inputs(base)
        for sig, neuron in self._inputs:
            names.append(f"input.{sig}")
            lo.append(-INPUT_CURRENT_MAX)
            hi.append(INPUT_CURRENT_MAX)
            start.append(float(old.get((sig, neuron), 0.0)))
        self._profile = []
        spreads = {"gain.": GAIN_SPREAD, "offset.": OFFSET_SPREAD_DEG}
        for i, n in enumerate(base.network.gene_names):
            spread = next((v for prefix, v in spreads.items() if n.startswith(prefix)), None)
            if spread is not None:
                v = float(base.genes[i])
                names.append(n)
                lo.append(v - spread)
                hi.append(v + spread)
                start.append(v)
                self._profile.append(i)
        self.names = tuple(names)
        self.lower, self.upper, self.start = np.array(lo), np.array(hi), np.array(start)
        self._n_reflex = len(GAINS)

    def __len__(self) -> int:
        return len(self.names)

    def params(self, x) -> NetworkParams:
        """The base network with the genome x written in; its feedback section is complete and its start-up
        fixed, so the file re-runs the same walk anywhere."""
        x = np.clip(np.asarray(x, dtype=float), self.lower, self.upper)
        p = copy.deepcopy(self.base)
        genes = p.genes.copy()
        k = self._n_reflex + len(self._inputs)
        genes[self._profile] = x[k:]
        p.genes = genes
        reflexes = {g: float(v) for g, v in zip(GAINS, x[: self._n_reflex])}
        inputs = [{"signal": s, "neuron": n, "current": float(c), "hold_s": HOLD_S}
                  for (s, n), c in zip(self._inputs, x[self._n_reflex:k])]
        p.feedback = {"reflexes": reflexes, "inputs": inputs,
                      "startup": {"ramp_s": RAMP_S, "stand_hip_deg": min(max(reflexes["pitch_ref_deg"], -40.0), 40.0),
                                  "stand_knee_deg": 0.0, "preroll_s": round(2 * period_of(p), 6)}}
        return p
