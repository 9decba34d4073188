"""Tests for controller.spiking.ga: the adaptive-mutation breeder GA (SEED-NOTES 3.3)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.spiking.ga import BreederGA, GAResult, GenerationReport


def sphere(pop: np.ndarray) -> np.ndarray:
    return np.sum((pop - 0.3) ** 2, axis=1)


def rosenbrock(pop: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (pop[:, 1:] - pop[:, :-1] ** 2) ** 2 + (1.0 - pop[:, :-1]) ** 2, axis=1)


def rastrigin(pop: np.ndarray) -> np.ndarray:
    return 10.0 * pop.shape[1] + np.sum(pop**2 - 10.0 * np.cos(2 * np.pi * pop), axis=1)


class Recorder:
    """Wraps a fitness function and keeps every batch it was given."""

    def __init__(self, fn):
        self.fn = fn
        self.batches: list[np.ndarray] = []

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        self.batches.append(pop.copy())
        return self.fn(pop)


def make_ga(seed: int = 0, **kw) -> BreederGA:
    return BreederGA(rng=np.random.default_rng(seed), **kw)


def test_same_seed_same_result_and_different_seed_differs():
    runs = [make_ga(seed).run(rastrigin, np.full(4, 1.5), max_generations=15) for seed in (7, 7, 8)]
    a, b, c = runs
    np.testing.assert_array_equal(a.best, b.best)
    assert [h.best_fitness for h in a.history] == [h.best_fitness for h in b.history]
    assert [h.rho for h in a.history] == [h.rho for h in b.history]
    assert not np.array_equal(a.best, c.best)


def test_elitism_best_fitness_never_gets_worse_and_best_matches_fitness():
    res = make_ga(3).run(rastrigin, np.full(6, 2.2), max_generations=40)
    best = np.array([h.best_fitness for h in res.history])
    assert np.all(np.diff(best) <= 0.0)
    assert best[-1] < best[0]  # it also improved
    assert rastrigin(res.best[None, :])[0] == pytest.approx(res.best_fitness, rel=0, abs=0)
    assert all(h.median_fitness >= h.best_fitness for h in res.history)


def test_initial_population_is_trial_plus_scaled_copies():
    rec = Recorder(sphere)
    trial = np.array([1.0, -2.0, 1e-3, 500.0])
    make_ga(1, pop_size=50, init_scale=(0.0, 5.0)).run(rec, trial, max_generations=0)
    first = rec.batches[0]
    assert first.shape == (50, 4)
    np.testing.assert_array_equal(first[0], trial)
    ratio = first[1:] / trial
    assert ratio.min() >= 0.0 and ratio.max() <= 5.0
    assert ratio.std(axis=0).min() > 0.5  # drawn independently per row and gene, spread over U(0, 5)
    assert len(np.unique(ratio)) == ratio.size


def test_stops_at_max_generations():
    rec = Recorder(rastrigin)
    res = make_ga(2).run(rec, np.full(3, 2.0), max_generations=7, stop_below=None)
    assert res.generations == 7
    assert len(res.history) == 8 and [h.generation for h in res.history] == list(range(8))
    assert len(rec.batches) == 8
    assert rec.batches[0].shape[0] == 200 and all(b.shape[0] == 199 for b in rec.batches[1:])
    assert not res.converged


def test_stops_early_below_threshold_and_counts_generations():
    seen: list[GenerationReport] = []
    res = make_ga(4).run(sphere, np.ones(5), max_generations=200, stop_below=1e-6, on_generation=seen.append)
    assert res.converged and res.best_fitness < 1e-6
    assert 0 < res.generations < 200
    assert seen == res.history and len(seen) == res.generations + 1
    assert seen[-1].best_fitness < 1e-6
    assert all(h.best_fitness >= 1e-6 for h in seen[:-1])


def test_zero_generations_when_initial_population_already_meets_threshold():
    rec = Recorder(sphere)
    res = make_ga(0).run(rec, np.full(3, 0.3), max_generations=10, stop_below=1e-12)
    assert res.generations == 0 and res.converged
    assert len(rec.batches) == 1 and len(res.history) == 1
    np.testing.assert_array_equal(res.best, np.full(3, 0.3))


def test_mutable_mask_keeps_frozen_genes_at_trial():
    rec = Recorder(sphere)
    trial = np.array([2.0, 5.0, -1.0, 4.0])
    mutable = np.array([True, False, True, False])
    res = make_ga(5).run(rec, trial, max_generations=10, mutable=mutable)
    for batch in rec.batches:
        np.testing.assert_array_equal(batch[:, ~mutable], np.broadcast_to(trial[~mutable], (batch.shape[0], 2)))
    np.testing.assert_array_equal(res.best[~mutable], trial[~mutable])
    assert np.abs(res.best[mutable] - 0.3).max() < 0.05  # the free genes were optimised


def test_bounds_are_honoured_and_the_optimum_sits_on_the_bound():
    rec = Recorder(lambda p: np.sum((p - 3.0) ** 2, axis=1))
    lower, upper = np.full(3, 0.5), np.array([2.0, 2.5, 10.0])
    res = make_ga(6).run(rec, np.ones(3), max_generations=30, lower=lower, upper=upper)
    for batch in rec.batches:
        assert (batch >= lower).all() and (batch <= upper).all()
    np.testing.assert_allclose(res.best, [2.0, 2.5, 3.0], atol=1e-3)


def test_non_finite_fitness_counts_as_infinity():
    def fn(pop):
        out = sphere(pop)
        out[pop[:, 0] > 1.0] = np.nan
        out[pop[:, 1] > 1.5] = np.inf
        return out

    rec = Recorder(fn)
    res = make_ga(8).run(rec, np.array([0.8, 0.8]), max_generations=20)
    assert any(np.isnan(fn(b)).any() for b in rec.batches)  # the NaN path was exercised
    assert np.isfinite(res.best_fitness) and res.best[0] <= 1.0 and res.best[1] <= 1.5
    assert all(np.isfinite(h.best_fitness) for h in res.history)


def test_all_non_finite_fitness_does_not_crash():
    res = make_ga(9, pop_size=20).run(lambda p: np.full(p.shape[0], np.nan), np.ones(3), max_generations=3,
                                      stop_below=1.0)
    assert res.best_fitness == np.inf and not res.converged and res.generations == 3


@pytest.mark.parametrize("seed", range(5))
def test_converges_on_sphere_5d(seed):
    # Measured with seeds 0-19: 1e-8 reached within 21-27 generations.
    res = make_ga(seed).run(sphere, np.ones(5), max_generations=40, stop_below=1e-8)
    assert res.converged
    np.testing.assert_allclose(res.best, 0.3, atol=1e-3)


@pytest.mark.parametrize("seed", range(5))
def test_converges_on_rosenbrock_2d(seed):
    # Measured with seeds 0-39: best below 1e-2 after 100 generations in all 40 (from 6.5 at the trial).
    res = make_ga(seed).run(rosenbrock, np.full(2, 0.5), max_generations=100)
    assert res.best_fitness < 2e-2
    x, y = res.best
    assert abs(x - 1.0) < 0.15 and abs(y - x * x) < 0.015  # in the valley, near its minimum at (1, 1)


def test_rho_shrinks_when_successes_are_rare():
    # A flat function: no child is ever strictly better than its parents.
    res = make_ga(10, rho0=0.5).run(lambda p: np.ones(p.shape[0]), np.ones(4), max_generations=60)
    rhos = [h.rho for h in res.history]
    assert all(h.success_rate == 0.0 for h in res.history[1:])
    assert all(b < a for a, b in zip(rhos[1:-1], rhos[2:]) if a > 1e-4)
    assert rhos[-1] == pytest.approx(1e-4)  # clamped at the lower bound


def test_rho_grows_when_successes_are_common():
    # A linear slope: extrapolating recombination beats the better parent about 1/3 of the time.
    res = make_ga(11, rho0=0.01).run(lambda p: -np.sum(p, axis=1), np.ones(4), max_generations=40)
    assert np.mean([h.success_rate for h in res.history[1:]]) > 0.2
    assert res.history[-1].rho == pytest.approx(2.0)  # clamped at the upper bound


def test_mutation_rate_and_relative_range():
    # All parents identical and no extrapolation: any change in a child comes from BGA mutation alone.
    rec = Recorder(lambda p: np.zeros(p.shape[0]))
    n = 10
    trial = np.logspace(-3, 3, n) * np.where(np.arange(n) % 2, -1.0, 1.0)
    ga = make_ga(12, pop_size=4001, init_scale=(1.0, 1.0), recomb_d=0.0, rho0=0.25)
    ga.run(rec, trial, max_generations=1)
    children = rec.batches[1]
    rel = np.abs(children - trial) / np.abs(trial)
    changed = rel > 0
    expected = (1.0 / n) * (1.0 - (15.0 / 16.0) ** 16)  # P(gene picked) * P(delta != 0)
    assert changed.mean() == pytest.approx(expected, rel=0.1)
    assert rel.max() < 2.0 * 0.25 * (1 + 1e-9)  # |delta| < 2, range = rho * |x| (+ tiny eps)
    assert np.median(rel[changed]) < 0.25 * 0.3  # small steps far more likely than large
    assert changed.mean(axis=0).min() > 0.5 * expected  # decades-apart genes all get mutated


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"pop_size": 1}, "pop_size"),
        ({"truncation": 0.0}, "truncation"),
        ({"truncation": 1.5}, "truncation"),
        ({"rho0": 5.0}, "rho0"),
        ({"rho_bounds": (0.0, 1.0)}, "rho_bounds"),
        ({"init_scale": (5.0, 0.0)}, "init_scale"),
        ({"recomb_d": -0.1}, "recomb_d"),
    ],
)
def test_constructor_rejects_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        BreederGA(**kwargs)


@pytest.mark.parametrize(
    ("trial", "kwargs", "name"),
    [
        (np.array([1.0, np.nan]), {}, "trial"),
        (np.array([1.0, np.inf]), {}, "trial"),
        (np.ones((2, 2)), {}, "trial"),
        (np.ones(3), {"lower": np.zeros(2)}, "lower"),
        (np.ones(3), {"upper": np.ones(4)}, "upper"),
        (np.ones(3), {"lower": np.array([0.0, 2.0, 0.0]), "upper": np.array([2.0, 1.5, 2.0])}, "lower"),
        (np.ones(3), {"lower": np.full(3, 1.5)}, "trial"),
        (np.ones(3), {"mutable": np.ones(2, dtype=bool)}, "mutable"),
        (np.ones(3), {"max_generations": -1}, "max_generations"),
    ],
)
def test_run_rejects_bad_arguments(trial, kwargs, name):
    with pytest.raises(ValueError, match=name):
        make_ga().run(sphere, trial, **kwargs)


def test_fitness_with_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match="fitness"):
        make_ga().run(lambda p: np.zeros((p.shape[0], 2)), np.ones(3))


def test_result_types():
    res = make_ga().run(sphere, np.ones(2), max_generations=1)
    assert isinstance(res, GAResult) and isinstance(res.history[0], GenerationReport)
    assert res.best.shape == (2,) and isinstance(res.best_fitness, float)
