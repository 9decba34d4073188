"""The walk stage's optimisers as ask/tell objects, so the evolution loop owns the evaluation (spread over Ray
workers) and a checkpoint can hold an optimiser whole.

    Breeder(genome, pop_size, seed)    the project's breeder GA (controller.spiking.ga.BreederGA): elitism,
                                       truncation, extended intermediate recombination, BGA mutation, 1/5 rule
    Cma(genome, pop_size, seed)        CMA-ES (the `cma` package) in the genome's box, scaled to [0, 1]
    .ask() -> (n, genes) candidates     .tell(scores)     .best -> (x, score)     .generation

Both minimise; scores are walk.fitness.score values. Both are deterministic for a seed and pickle whole
(numpy Generator state included), which is what makes `--resume` bit-identical.
"""
from __future__ import annotations

import numpy as np

from controller.spiking.ga import BreederGA

OPTIMIZERS = ("breeder", "cma")


class Breeder:
    name = "breeder"

    def __init__(self, genome, pop_size: int, seed: int):
        self.lower, self.upper, self.trial = genome.lower, genome.upper, genome.start
        # mutation ranges relative to |gene|; the gene's own bounds keep it in the box
        self.ga = BreederGA(pop_size=pop_size, rho0=0.3, init_scale=(0.5, 1.5), eps=1e-3,
                            rng=np.random.default_rng(seed))
        self.rho = self.ga.rho0
        self.pop = self.fit = None
        self._children = self._parent_best = None
        self.generation = 0

    def ask(self) -> np.ndarray:
        if self.pop is None:
            self._pending = self.ga.initial_population(self.trial, self.lower, self.upper)
        else:
            self._children, self._parent_best = self.ga.breed(self.pop, self.fit, self.rho, self.trial,
                                                              self.lower, self.upper)
            self._pending = self._children
        return self._pending

    def tell(self, scores) -> None:
        scores = np.where(np.isfinite(scores), np.asarray(scores, float), np.inf)
        if self.pop is None:
            self.pop, self.fit = self._pending, scores
        else:
            success = float(np.mean(scores < self._parent_best))
            elite = int(np.argmin(self.fit))
            self.pop = np.vstack([self.pop[elite][None, :], self._children])
            self.fit = np.concatenate([[self.fit[elite]], scores])
            self.rho = self.ga.adapt(self.rho, success)
        self.generation += 1

    @property
    def best(self) -> tuple[np.ndarray, float]:
        i = int(np.argmin(self.fit))
        return self.pop[i].copy(), float(self.fit[i])

    def rescore(self, evaluate) -> None:
        """The conditions changed (the curriculum): the population's stored scores are walked again."""
        if self.pop is not None:
            self.fit = np.asarray(evaluate(self.pop), dtype=float)


class Cma:
    name = "cma"

    def __init__(self, genome, pop_size: int, seed: int):
        import cma

        self.lower, self.upper = genome.lower, genome.upper
        x0 = (genome.start - self.lower) / (self.upper - self.lower)
        self.es = cma.CMAEvolutionStrategy(x0, 0.2, {"bounds": [0, 1], "popsize": pop_size, "seed": seed + 1,
                                                     "verbose": -9})
        self._z = None
        self._best = (genome.start.copy(), np.inf)
        self.generation = 0

    def ask(self) -> np.ndarray:
        self._z = self.es.ask()
        return np.array([self.lower + z * (self.upper - self.lower) for z in self._z])

    def tell(self, scores) -> None:
        scores = [float(s) if np.isfinite(s) else 1e9 for s in scores]
        self.es.tell(self._z, scores)
        i = int(np.argmin(scores))
        if scores[i] < self._best[1]:
            self._best = (self.lower + np.asarray(self._z[i]) * (self.upper - self.lower), scores[i])
        self.generation += 1

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self._best[0].copy(), float(self._best[1])

    def rescore(self, evaluate) -> None:
        """The conditions changed: the best so far is walked again under them."""
        self._best = (self._best[0], float(evaluate(self._best[0][None, :])[0]))


def make(name: str, genome, pop_size: int, seed: int):
    if name not in OPTIMIZERS:
        raise ValueError(f"optimizer {name!r}: allowed: {', '.join(OPTIMIZERS)}")
    return (Breeder if name == "breeder" else Cma)(genome, pop_size, seed)
