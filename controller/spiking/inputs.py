"""Sensory input into the spiking network: sensor signals as input currents of chosen neurons, the way a
foot-contact or hip-angle sensor drives an event neuron that entrains or resets the half-centre
(FEEDBACK-NOTES P1: Lewis's RedBot work, Taga's entrainment; "I += k x").

    SensoryInputs(spec, neurons, tick_s)   .currents(sensors) -> one current per neuron (a's units)
    SIGNALS                                 what a pathway can read from the sensors

A pathway is data in the parameter file's `feedback.inputs`: {"signal": ..., "neuron": ..., "current": k,
"hold_s": T}; current k is the gain the walk stage may evolve. Event signals (touchdown_*) are 1 for hold_s
after the foot's contact begins, else 0; the others are read as they are.
"""
from __future__ import annotations

import math

import numpy as np

SIGNALS = ("contact_left", "contact_right", "touchdown_left", "touchdown_right", "pitch_rad", "pitch_rate_rad_s")
CURRENT_MAX = 2000.0


class SensoryInputs:
    def __init__(self, spec, neurons, tick_s: float):
        self.neurons = list(neurons)
        self.tick_s = tick_s
        self.paths: list[tuple[str, int, float, int]] = []
        for k, p in enumerate(spec or []):
            where = f"feedback.inputs[{k}]"
            if not isinstance(p, dict) or set(p) - {"signal", "neuron", "current", "hold_s"}:
                raise ValueError(f"{where}: must be {{signal, neuron, current, hold_s}}")
            sig, neuron = p.get("signal"), p.get("neuron")
            if sig not in SIGNALS:
                raise ValueError(f"{where}.signal {sig!r}: allowed: {', '.join(SIGNALS)}")
            if neuron not in self.neurons:
                raise ValueError(f"{where}.neuron {neuron!r}: not a neuron of the network ({', '.join(self.neurons)})")
            cur, hold = float(p.get("current", 0.0)), float(p.get("hold_s", 0.02))
            if not (math.isfinite(cur) and abs(cur) <= CURRENT_MAX):
                raise ValueError(f"{where}.current {cur!r}: must be within +-{CURRENT_MAX:g}")
            if not (math.isfinite(hold) and 0 < hold <= 1.0):
                raise ValueError(f"{where}.hold_s {hold!r}: must be in (0, 1] s")
            self.paths.append((sig, self.neurons.index(neuron), cur, max(1, int(round(hold / tick_s)))))
        # what each pathway adds, without its zero terms: the arrays start at +0.0 and a sum of them is never
        # -0.0, so adding 0 x current leaves every value as it is
        self._plan = [(sig.partition("_")[0] if sig.startswith(("touchdown", "contact")) else
                       "pitch" if sig == "pitch_rad" else "rate", sig.partition("_")[2], i, cur, hold)
                      for sig, i, cur, hold in self.paths if cur != 0.0 or sig.startswith("pitch")]
        self._last = {"left": False, "right": False}
        self._since = {"left": 1 << 30, "right": 1 << 30}    # ticks since each foot's last touchdown
        self._zero = np.zeros(len(self.neurons))

    def __bool__(self) -> bool:
        return bool(self.paths)

    def currents(self, sensors) -> np.ndarray:
        """Each neuron's input current for the next step (zero without sensors: open loop)."""
        return self._zero if sensors is None else self.currents_many(sensors, 1)[0]

    def currents_many(self, sensors, n: int) -> np.ndarray:
        """(n, neurons): the currents of the next n steps with the same sensors every tick (currents' rows)."""
        out = np.zeros((n, len(self.neurons)))
        if sensors is None:
            return out
        on = {"left": sensors.contact_left, "right": sensors.contact_right}
        first = {}
        for side in ("left", "right"):    # the first tick may be a touchdown; after it the contact is unchanged
            first[side] = 0 if (on[side] and not self._last[side]) else self._since[side] + 1
            self._since[side] = first[side] + n - 1
            self._last[side] = on[side]
        for kind, side, i, cur, hold in self._plan:
            if kind == "touchdown":      # 1 in the ticks within hold of the touchdown, else 0: the rows it adds to
                m = min(n, max(0, hold - first[side]))
                if m:
                    out[:m, i] += cur
            elif kind == "contact":
                if on[side]:
                    out[:, i] += cur
            else:                         # a pitch may be NaN: added even with a zero current (0 x NaN is not 0)
                out[:, i] += cur * (sensors.torso_pitch_rad if kind == "pitch" else sensors.torso_pitch_rate_rad_s)
        return out

    def to_list(self) -> list[dict]:
        return [{"signal": s, "neuron": self.neurons[i], "current": c, "hold_s": round(h * self.tick_s, 6)}
                for s, i, c, h in self.paths]
