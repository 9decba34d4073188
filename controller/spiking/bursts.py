"""Burst detection: a burst is a maximal run of spikes whose inter-spike intervals are all < gap_s.

Choice [C] (SEED-NOTES 3.4): the gap is 25 % of the target walking period. In a half-centre each neuron is
silent for about half the period between bursts, so 25 % separates bursts robustly while the slowing
spikes at the end of an adapted burst (ISI well below T/4 for any oscillating network) stay in the burst.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GAP_FRACTION = 0.25


@dataclass(frozen=True)
class Bursts:
    """Bursts of one spike train: onset (first spike), end (last spike) and spike count, all (n,)."""

    onset_s: np.ndarray
    end_s: np.ndarray
    n_spikes: np.ndarray

    def __len__(self) -> int:
        return int(self.onset_s.size)

    @property
    def width_s(self) -> np.ndarray:
        """The seed's pulse_width: first to last spike of each burst."""
        return self.end_s - self.onset_s


def detect_bursts(spike_times_s: np.ndarray, gap_s: float, t_from_s: float = 0.0, t_end_s: float | None = None,
                  min_spikes: int = 2) -> Bursts:
    """Bursts whose onset lies at or after t_from_s and that are complete.

    A burst is complete when a later spike follows it after a gap, or when the recording (t_end_s) runs
    on for at least gap_s after its last spike. Bursts with fewer than min_spikes spikes are dropped.
    The first burst of the train has no silence before it that we saw; it is kept only if t_from_s
    excludes nothing before it (callers discard start-up transients with t_from_s > 0)."""
    if not gap_s > 0:
        raise ValueError(f"gap_s must be > 0, got {gap_s}")
    t = np.asarray(spike_times_s, dtype=np.float64)
    t = t[np.isfinite(t)]
    if t.size == 0:
        e = np.zeros(0)
        return Bursts(e, e.copy(), np.zeros(0, dtype=np.int64))
    breaks = np.nonzero(np.diff(t) >= gap_s)[0]
    first = np.concatenate(([0], breaks + 1))
    last = np.concatenate((breaks, [t.size - 1]))
    complete = np.ones(first.size, dtype=bool)
    if t_end_s is not None and t_end_s - t[-1] < gap_s:
        complete[-1] = False
    count = last - first + 1
    keep = complete & (t[first] >= t_from_s) & (count >= min_spikes)
    return Bursts(t[first][keep], t[last][keep], count[keep].astype(np.int64))
