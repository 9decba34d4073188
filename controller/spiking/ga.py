"""Breeder GA with adaptive mutation (FBGAMIN/AMBA-like, SEED-NOTES 3.3), pure NumPy.

Why this shape: Seed A tunes its spiking CPG with "FBGAMIN", an Adaptive Mutation Breeder Algorithm whose
source is not public. This module implements the documented reconstruction:

* initial population = the trial solution + (pop_size - 1) rows of ``trial * U(init_scale)``, drawn per gene;
* elitism: the best individual passes unchanged, so the best fitness never gets worse;
* truncation selection of the top ``truncation`` fraction (at least 2 parents) and random pairs without
  self-mating;
* extended intermediate recombination, ``z_i = x_i + alpha_i (y_i - x_i)`` with ``alpha_i ~ U[-d, 1+d]`` per gene;
* BGA mutation (Muehlenbein & Schlierkamp-Voosen 1993) with per-gene probability 1/n (n = number of mutable
  genes) and a RELATIVE range ``rho * |z_i| + eps`` because the genes span decades. We use the ORIGINAL
  discrete form ``delta = sum_{k=0}^{15} a_k 2^-k`` with ``P(a_k = 1) = 1/16`` (not the continuous
  ``2^(-u k)`` variant), so small steps are far more likely than large ones and delta may be 0;
* the "simple feedback loop": a 1/5-success rule on rho. A child succeeds when its fitness is strictly lower
  than that of its better parent; if the success rate exceeds 0.2 then ``rho /= 0.85`` else ``rho *= 0.85``,
  clamped to ``rho_bounds``.

Fitness is minimised. Non-finite fitness values count as +inf. The fitness function receives a 2-D batch:
all ``pop_size`` rows for the initial population, then the ``pop_size - 1`` children of each breeding
generation (the elite keeps its stored fitness and is not re-evaluated).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

FitnessFn = Callable[[np.ndarray], np.ndarray]

_SUCCESS_TARGET = 0.2  # the 1/5 success rule
_RHO_FACTOR = 0.85  # rho shrink factor; growth is 1/0.85
_DELTA_TERMS = 16  # BGA precision: delta = sum_{k<16} a_k 2^-k, P(a_k=1) = 1/16
_POW2 = 2.0 ** -np.arange(_DELTA_TERMS)


@dataclass(frozen=True)
class GenerationReport:
    """Summary of one evaluated generation (generation 0 = the initial population).

    ``success_rate`` is the fraction of children better than their better parent (0.0 for generation 0,
    which has no children); ``rho`` is the mutation range used to breed this generation (rho0 for
    generation 0); ``wall_s`` is this generation's wall time (breeding + evaluation).
    """

    generation: int
    best_fitness: float
    median_fitness: float
    rho: float
    success_rate: float
    wall_s: float


@dataclass(frozen=True)
class GAResult:
    """Outcome of :meth:`BreederGA.run`.

    ``generations`` counts breeding generations run after the initial evaluation (0 when the initial
    population already met ``stop_below``); ``converged`` says whether ``best_fitness < stop_below``.
    """

    best: np.ndarray
    best_fitness: float
    generations: int
    converged: bool
    history: list[GenerationReport] = field(default_factory=list)


def _as_bound(value: np.ndarray | None, n_genes: int, name: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n_genes,):
        raise ValueError(f"{name}: expected shape ({n_genes},) like trial, got {arr.shape}")
    if np.isnan(arr).any():
        raise ValueError(f"{name}: contains NaN")
    return arr


class BreederGA:
    """Adaptive-mutation breeder GA; see the module docstring for the algorithm.

    ``eps`` is the absolute floor of the mutation range, so a gene at 0 can still move.
    """

    def __init__(
        self,
        pop_size: int = 200,
        truncation: float = 0.2,
        recomb_d: float = 0.25,
        rho0: float = 0.5,
        rho_bounds: tuple[float, float] = (1e-4, 2.0),
        init_scale: tuple[float, float] = (0.0, 5.0),
        rng: np.random.Generator | None = None,
        eps: float = 1e-9,
    ) -> None:
        if isinstance(pop_size, bool) or not isinstance(pop_size, (int, np.integer)) or pop_size < 2:
            raise ValueError(f"pop_size: must be an integer >= 2, got {pop_size!r}")
        if not (math.isfinite(truncation) and 0.0 < truncation <= 1.0):
            raise ValueError(f"truncation: must be in (0, 1], got {truncation!r}")
        if not (math.isfinite(recomb_d) and recomb_d >= 0.0):
            raise ValueError(f"recomb_d: must be finite and >= 0, got {recomb_d!r}")
        lo, hi = (float(v) for v in rho_bounds)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ValueError(f"rho_bounds: need 0 < low <= high, finite, got {rho_bounds!r}")
        if not (math.isfinite(rho0) and lo <= rho0 <= hi):
            raise ValueError(f"rho0: must lie within rho_bounds {rho_bounds!r}, got {rho0!r}")
        s_lo, s_hi = (float(v) for v in init_scale)
        if not (math.isfinite(s_lo) and math.isfinite(s_hi) and s_lo <= s_hi):
            raise ValueError(f"init_scale: need finite low <= high, got {init_scale!r}")
        if not (math.isfinite(eps) and eps >= 0.0):
            raise ValueError(f"eps: must be finite and >= 0, got {eps!r}")
        self.pop_size = int(pop_size)
        self.truncation = float(truncation)
        self.recomb_d = float(recomb_d)
        self.rho0 = float(rho0)
        self.rho_bounds = (lo, hi)
        self.init_scale = (s_lo, s_hi)
        self.eps = float(eps)
        self.rng = rng if rng is not None else np.random.default_rng()

    # ------------------------------------------------------------------ helpers
    @property
    def n_parents(self) -> int:
        """Number of truncation-selected parents (at least 2, so there is no self-mating)."""
        return min(self.pop_size, max(2, int(round(self.truncation * self.pop_size))))

    def _evaluate(self, fitness: FitnessFn, pop: np.ndarray) -> np.ndarray:
        raw = np.asarray(fitness(pop), dtype=np.float64)
        if raw.shape != (pop.shape[0],):
            raise ValueError(f"fitness: must return shape ({pop.shape[0]},), got {raw.shape}")
        return np.where(np.isfinite(raw), raw, np.inf)

    def _mutate(self, children: np.ndarray, mutable: np.ndarray, rho: float) -> None:
        """BGA mutation in place on the mutable genes, per-gene probability 1/n_mutable."""
        n_mut = int(mutable.sum())
        if n_mut == 0:
            return
        hit = (self.rng.random(children.shape) < 1.0 / n_mut) & mutable[None, :]
        rows, cols = np.nonzero(hit)
        m = rows.size
        if m == 0:
            return
        bits = self.rng.random((m, _DELTA_TERMS)) < 1.0 / _DELTA_TERMS
        delta = bits @ _POW2
        sign = np.where(self.rng.random(m) < 0.5, -1.0, 1.0)
        x = children[rows, cols]
        children[rows, cols] = x + sign * (rho * np.abs(x) + self.eps) * delta

    def _breed(self, pop: np.ndarray, fit: np.ndarray, rho: float, mutable: np.ndarray, trial: np.ndarray,
               lower: np.ndarray | None, upper: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Return (children, better-parent fitness) for pop_size - 1 children."""
        order = np.argsort(fit, kind="stable")
        parents = order[: self.n_parents]
        n_children = self.pop_size - 1
        i = self.rng.integers(0, parents.size, n_children)
        j = self.rng.integers(0, parents.size - 1, n_children)
        j = j + (j >= i)  # distinct from i: no self-mating
        pa, pb = parents[i], parents[j]
        x, y = pop[pa], pop[pb]
        alpha = self.rng.uniform(-self.recomb_d, 1.0 + self.recomb_d, size=x.shape)
        children = x + alpha * (y - x)
        self._mutate(children, mutable, rho)
        children[:, ~mutable] = trial[~mutable]
        if lower is not None or upper is not None:
            np.clip(children, lower, upper, out=children)
        return children, np.minimum(fit[pa], fit[pb])

    # ------------------------------------------------------- ask/tell, for a caller that owns the loop
    def initial_population(self, trial: np.ndarray, lower=None, upper=None, mutable=None) -> np.ndarray:
        """Generation 0: the trial plus pop_size - 1 rows of trial * U(init_scale) (clipped to the bounds)."""
        trial = np.asarray(trial, dtype=np.float64)
        mask = np.ones(trial.size, dtype=bool) if mutable is None else np.asarray(mutable, dtype=bool)
        lo_s, hi_s = self.init_scale
        pop = np.empty((self.pop_size, trial.size))
        pop[0] = trial
        pop[1:] = trial * self.rng.uniform(lo_s, hi_s, size=(self.pop_size - 1, trial.size))
        pop[1:, ~mask] = trial[~mask]
        if lower is not None or upper is not None:
            np.clip(pop, lower, upper, out=pop)
        return pop

    def breed(self, pop: np.ndarray, fit: np.ndarray, rho: float, trial: np.ndarray, lower=None, upper=None,
              mutable=None) -> tuple[np.ndarray, np.ndarray]:
        """(pop_size - 1 children, each child's better-parent fitness) of one breeding generation."""
        mask = np.ones(pop.shape[1], dtype=bool) if mutable is None else np.asarray(mutable, dtype=bool)
        return self._breed(pop, np.where(np.isfinite(fit), fit, np.inf), rho, mask, np.asarray(trial, float),
                           lower, upper)

    def adapt(self, rho: float, success: float) -> float:
        """The 1/5-success rule on the mutation range."""
        rho = rho / _RHO_FACTOR if success > _SUCCESS_TARGET else rho * _RHO_FACTOR
        return min(max(rho, self.rho_bounds[0]), self.rho_bounds[1])

    # ---------------------------------------------------------------------- run
    def run(
        self,
        fitness: FitnessFn,
        trial: np.ndarray,
        max_generations: int = 10,
        stop_below: float | None = None,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        mutable: np.ndarray | None = None,
        on_generation: Callable[[GenerationReport], None] | None = None,
    ) -> GAResult:
        """Minimise ``fitness`` starting from ``trial``; stop after ``max_generations`` breeding generations
        or as soon as the best fitness is strictly below ``stop_below`` (None: never stop early)."""
        trial = np.asarray(trial, dtype=np.float64)
        if trial.ndim != 1 or trial.size == 0:
            raise ValueError(f"trial: must be a non-empty 1-D array, got shape {trial.shape}")
        if not np.isfinite(trial).all():
            raise ValueError("trial: contains non-finite values")
        n = trial.size
        if isinstance(max_generations, bool) or not isinstance(max_generations, (int, np.integer)) \
                or max_generations < 0:
            raise ValueError(f"max_generations: must be an integer >= 0, got {max_generations!r}")
        if stop_below is not None and math.isnan(stop_below):
            raise ValueError("stop_below: is NaN")
        lower = _as_bound(lower, n, "lower")
        upper = _as_bound(upper, n, "upper")
        if lower is not None and upper is not None and (lower > upper).any():
            bad = int(np.argmax(lower > upper))
            raise ValueError(f"lower/upper: lower > upper at gene {bad} ({lower[bad]} > {upper[bad]})")
        if (lower is not None and (trial < lower).any()) or (upper is not None and (trial > upper).any()):
            raise ValueError("trial: lies outside [lower, upper]")
        if mutable is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mutable)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise ValueError(f"mutable: expected a bool array of shape ({n},), got {mask.dtype} {mask.shape}")
        threshold = -math.inf if stop_below is None else float(stop_below)

        history: list[GenerationReport] = []

        def report(gen: int, fit: np.ndarray, rho: float, success: float, t0: float) -> None:
            rep = GenerationReport(gen, float(fit.min()), float(np.median(fit)), rho, success,
                                   time.perf_counter() - t0)
            history.append(rep)
            if on_generation is not None:
                on_generation(rep)

        t0 = time.perf_counter()
        pop = self.initial_population(trial, lower, upper, mask)
        fit = self._evaluate(fitness, pop)
        rho = self.rho0
        report(0, fit, rho, 0.0, t0)

        gen = 0
        while fit.min() >= threshold and gen < max_generations:
            t0 = time.perf_counter()
            gen += 1
            children, parent_best = self._breed(pop, fit, rho, mask, trial, lower, upper)
            child_fit = self._evaluate(fitness, children)
            success = float(np.mean(child_fit < parent_best))
            elite = int(np.argmin(fit))
            pop = np.vstack([pop[elite][None, :], children])
            fit = np.concatenate([[fit[elite]], child_fit])
            report(gen, fit, rho, success, t0)
            rho = self.adapt(rho, success)

        best = int(np.argmin(fit))
        return GAResult(best=pop[best].copy(), best_fitness=float(fit[best]), generations=gen,
                        converged=bool(fit[best] < threshold), history=history)
