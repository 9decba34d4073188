"""CMAC and credit-assigned CMAC (CA-CMAC, Su, Tao & Hung 2003), as seed B uses them (SEED-NOTES 5).

y(s) = sum_j a_j(s) w_j over the C cells addressed by s. Training error e = target - y is shared out
  conventional:  w_j += alpha * e / C
  CA-CMAC:       w_j += alpha * e * (f_j + 1)^-1 / sum_l (f_l + 1)^-1,   then f_j += 1 for every addressed j
where f_j is how many times cell j has been learned, so well-learned cells change less ("credit = inverse
of learned times"). With all f equal the CA rule is the conventional one (its special case).

Addressing (Albus): each input is normalised over [min - 5 %, max + 5 %] of the training inputs and
quantised to Q = 100 levels; tiling c (of C = 8) groups C consecutive levels per cell, offset diagonally
by c levels, so neighbouring inputs share cells in proportion to their closeness. The memory is sparse (a
dict from cell key to slot): a cell addressed at prediction time that training never touched contributes
0 and is COUNTED (PredictStats), as are inputs outside the training range (clamped to the edge level).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class CmacConfig:
    """Choices [C] of SEED-NOTES 5 (the seed gives neither quantisation nor generalisation width)."""

    n_tilings: int = 8              # C, the generalisation width: cells addressed per input
    levels: int = 100               # Q, quantisation levels per input dimension
    range_margin: float = 0.05      # input range = [min - 5 %, max + 5 %] of the training inputs
    alpha: float = 1.0              # learning rate; convergence needs 0 < alpha < 2
    credit_assigned: bool = True    # False = conventional CMAC (error shared equally)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_tilings, int) and self.n_tilings >= 1):
            raise ValueError(f"cmac n_tilings must be an integer >= 1, got {self.n_tilings!r}")
        if not (isinstance(self.levels, int) and self.levels >= self.n_tilings):
            raise ValueError(f"cmac levels must be an integer >= n_tilings ({self.n_tilings}), got {self.levels!r}")
        if not (math.isfinite(self.range_margin) and self.range_margin >= 0):
            raise ValueError(f"cmac range_margin must be >= 0, got {self.range_margin!r}")
        if not (math.isfinite(self.alpha) and 0 < self.alpha < 2):
            raise ValueError(f"cmac alpha must lie in (0, 2) for convergence, got {self.alpha!r}")


@dataclass(frozen=True)
class PredictStats:
    """What a prediction could not answer from training: counts, never silent."""

    n_samples: int
    untrained_cell_hits: int        # addressed cells that training never touched (each contributes 0)
    samples_with_untrained: int     # samples with at least one such cell
    samples_all_untrained: int      # samples with no trained cell at all (output 0, no information)
    out_of_range: int               # samples with an input outside the training range (clamped)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@numba.njit(cache=True)
def _train_kernel(slots, target, w, f, alpha, credit_assigned):
    """One ordered pass of the update rule (module docstring) over pre-addressed samples, in place."""
    n, c = slots.shape
    for i in range(n):
        y = 0.0
        for k in range(c):
            y += w[slots[i, k]]
        e = target[i] - y
        if credit_assigned:
            total = 0.0
            for k in range(c):
                total += 1.0 / (f[slots[i, k]] + 1.0)
            for k in range(c):
                s = slots[i, k]
                w[s] += alpha * e * (1.0 / (f[s] + 1.0)) / total
        else:
            for k in range(c):
                w[slots[i, k]] += alpha * e / c
        for k in range(c):
            f[slots[i, k]] += 1.0


class Cmac:
    """One CMAC with an n-D input and a scalar output."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, config: CmacConfig = CmacConfig()) -> None:
        lo, hi = np.atleast_1d(np.asarray(lo, dtype=np.float64)), np.atleast_1d(np.asarray(hi, dtype=np.float64))
        if lo.shape != hi.shape or not np.all(np.isfinite(lo) & np.isfinite(hi)) or not np.all(hi > lo):
            raise ValueError(f"cmac input range needs finite lo < hi per dimension, got lo={lo}, hi={hi}")
        self.config = config
        self.lo, self.hi = lo, hi
        self._cells_per_dim = config.levels // config.n_tilings + 2
        self._slot: dict[int, int] = {}
        self._w = np.zeros(64)
        self._f = np.zeros(64)

    @classmethod
    def for_inputs(cls, x: np.ndarray, config: CmacConfig = CmacConfig()) -> "Cmac":
        """A CMAC whose input range is the range of x (n, d) widened by config.range_margin each side."""
        x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
        if x.shape[0] == 0 or not np.all(np.isfinite(x)):
            raise ValueError("cmac training inputs must be a non-empty finite array")
        mn, mx = x.min(axis=0), x.max(axis=0)
        span = np.where(mx > mn, mx - mn, 1.0)
        return cls(mn - config.range_margin * span, mx + config.range_margin * span, config)

    @property
    def n_cells_used(self) -> int:
        return len(self._slot)

    def quantise(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Levels (n, d) in 0..Q-1 and a per-sample out-of-range flag."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.lo.size)
        u = (x - self.lo) / (self.hi - self.lo)
        out = np.any((u < 0) | (u > 1) | ~np.isfinite(u), axis=1)
        q = np.floor(np.clip(np.nan_to_num(u, nan=0.0), 0.0, 1.0) * self.config.levels).astype(np.int64)
        return np.minimum(q, self.config.levels - 1), out

    def keys(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell keys (n, C) addressed by each input, and the out-of-range flags."""
        q, out = self.quantise(x)
        C, M = self.config.n_tilings, self._cells_per_dim
        c = np.arange(C)
        key = np.broadcast_to(c[None, :], (q.shape[0], C)).copy()
        for d in range(q.shape[1]):
            key = key * M + (q[:, d:d + 1] + c[None, :]) // C
        return key, out

    def _slots(self, keys: np.ndarray, create: bool) -> np.ndarray:
        """Memory slots (n, C) of cell keys; -1 for a cell never stored (create=False)."""
        flat = keys.ravel().tolist()
        get = self._slot.get
        if create:
            for k in flat:
                if k not in self._slot:
                    self._slot[k] = len(self._slot)
            if len(self._slot) > self._w.size:
                grow = max(len(self._slot), 2 * self._w.size) - self._w.size
                self._w = np.concatenate([self._w, np.zeros(grow)])
                self._f = np.concatenate([self._f, np.zeros(grow)])
        return np.array([get(k, -1) for k in flat], dtype=np.int64).reshape(keys.shape)

    def address(self, x: np.ndarray, create: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Slots (n, C) addressed by x (-1 = never stored unless create) and the out-of-range flags."""
        keys, out = self.keys(x)
        return self._slots(keys, create), out

    def train_epoch(self, x: np.ndarray, target: np.ndarray) -> None:
        """One pass over the samples in order, updating after each sample."""
        self.train_slots(self.address(x, create=True)[0], target)

    def train_slots(self, slots: np.ndarray, target: np.ndarray) -> None:
        """train_epoch on pre-computed slots (from address(x, create=True))."""
        target = np.asarray(target, dtype=np.float64).ravel()
        if target.size != slots.shape[0]:
            raise ValueError(f"cmac targets: expected {slots.shape[0]} values, got {target.size}")
        if slots.size and slots.min() < 0:
            raise ValueError("cmac train_slots: slots must come from address(x, create=True)")
        _train_kernel(slots, target, self._w, self._f, float(self.config.alpha), bool(self.config.credit_assigned))

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, PredictStats]:
        """Outputs (n,) and the counts of untrained cells and out-of-range inputs."""
        return self.predict_slots(*self.address(x))

    def predict_slots(self, slots: np.ndarray, out: np.ndarray) -> tuple[np.ndarray, PredictStats]:
        """predict on pre-computed slots and out-of-range flags (from address(x))."""
        keys = slots
        trained = slots >= 0
        trained &= np.where(trained, self._f[np.maximum(slots, 0)] > 0, False)
        y = np.where(trained, self._w[np.maximum(slots, 0)], 0.0).sum(axis=1)
        n_tr = trained.sum(axis=1)
        stats = PredictStats(int(keys.shape[0]), int((~trained).sum()), int(np.sum(n_tr < keys.shape[1])),
                             int(np.sum(n_tr == 0)), int(out.sum()))
        return y, stats


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@dataclass(frozen=True)
class TrainResult:
    """Training of parallel CMACs: per-epoch training RMSE (epochs, joints) in the targets' units."""

    cmacs: tuple
    train_rmse: np.ndarray
    epochs_to_tol: tuple            # per joint: first epoch (1-based) with RMSE <= tol, or None
    epochs_to_tol_all: int | None   # first epoch where every joint is <= tol
    tol: float


def normalised_inputs(y: np.ndarray, ydot: np.ndarray) -> np.ndarray:
    """(n, 2) CMAC input (oscillator output, its derivative). Scaling is done by each CMAC's input range."""
    return np.stack([np.asarray(y, dtype=np.float64), np.asarray(ydot, dtype=np.float64)], axis=1)


def train_parallel(inputs: list[np.ndarray], targets: np.ndarray, config: CmacConfig = CmacConfig(),
                   epochs: int = 30, tol: float = 1.0) -> TrainResult:
    """Train one CMAC per joint: inputs[j] is (n, d), targets (J, n). Records the RMSE after each epoch."""
    targets = np.asarray(targets, dtype=np.float64)
    if len(inputs) != targets.shape[0]:
        raise ValueError(f"cmac: {len(inputs)} input sets for {targets.shape[0]} joints")
    if not (isinstance(epochs, int) and epochs >= 1):
        raise ValueError(f"cmac epochs must be an integer >= 1, got {epochs!r}")
    cmacs = tuple(Cmac.for_inputs(x, config) for x in inputs)
    hist = np.empty((epochs, len(cmacs)))
    addressed = [c.address(x, create=True) for c, x in zip(cmacs, inputs)]
    for e in range(epochs):
        for j, (c, (slots, out)) in enumerate(zip(cmacs, addressed)):
            c.train_slots(slots, targets[j])
            hist[e, j] = rmse(c.predict_slots(slots, out)[0], targets[j])
    ok = hist <= tol
    per = tuple(int(np.argmax(ok[:, j])) + 1 if ok[:, j].any() else None for j in range(len(cmacs)))
    all_ok = ok.all(axis=1)
    return TrainResult(cmacs, hist, per, int(np.argmax(all_ok)) + 1 if all_ok.any() else None, tol)


def predict_parallel(cmacs, inputs: list[np.ndarray]) -> tuple[np.ndarray, list[PredictStats]]:
    """Outputs (J, n) of parallel CMACs and their per-joint prediction statistics."""
    outs, stats = zip(*(c.predict(x) for c, x in zip(cmacs, inputs)))
    return np.stack(outs), list(stats)
