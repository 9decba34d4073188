"""The walk stage (walk/): the genome, the ask/tell optimisers, checkpoints that resume bit for bit, and Ray
as the engine that survives a worker dying."""
from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from common.config import load_config
from common.errors import UsageError
from controller.spiking.params import bundled_params_path, load_params, params_from_dict, params_sha256
from walk.evolve import WalkTarget, load_checkpoint, run_walk, save_checkpoint
from walk.genome import WalkGenome
from walk.optimizers import OPTIMIZERS, make

BASE = load_params(bundled_params_path())


def test_the_start_genome_is_the_base_network_and_every_candidate_is_a_complete_parameter_file():
    g = WalkGenome(BASE)
    p = g.params(g.start)
    assert np.array_equal(p.genes, BASE.genes)
    assert set(p.feedback) == {"reflexes", "inputs", "startup"}
    assert params_from_dict(p.to_dict()).feedback == p.feedback          # it saves and loads as it is
    x = g.upper + 1.0
    q = g.params(x)                                                      # out of bounds: clipped into them
    assert q.feedback["reflexes"]["pitch_kp"] == g.upper[g.names.index("reflex.pitch_kp")]
    assert len(g) == len(g.names) == g.lower.size and (g.lower <= g.start).all() and (g.start <= g.upper).all()


def _bowl(xs, genome):
    mid = 0.5 * (genome.lower + genome.upper)
    return ((np.asarray(xs) - mid) / (genome.upper - genome.lower)).__pow__(2).sum(axis=1)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_an_optimizer_pickled_mid_run_continues_exactly_as_the_uninterrupted_one(name):
    g = WalkGenome(BASE)

    def steps(opt, n):
        seen = []
        for _ in range(n):
            xs = opt.ask()
            opt.tell(_bowl(xs, g))
            seen.append(xs.copy())
        return seen

    a = make(name, g, 6, seed=4)
    whole = steps(a, 5)
    b = make(name, g, 6, seed=4)
    first = steps(b, 2)
    rest = steps(pickle.loads(pickle.dumps(b)), 3)
    assert all(np.array_equal(x, y) for x, y in zip(whole, first + rest))
    assert a.best[1] <= _bowl(whole[0], g).min()                          # it kept the best it saw


def test_a_checkpoint_of_another_target_or_version_is_refused_with_one_line(tmp_path):
    g = WalkGenome(BASE)
    t = WalkTarget(5.0, "planar", "cma", 6, 0, params_sha256(BASE))
    opt = make("cma", g, 6, 0)
    path = tmp_path / "c.pkl"
    from walk.evolve import WalkResult

    save_checkpoint(path, t, opt, WalkResult(t, g.start, float("inf"), {}))
    load_checkpoint(path, t)
    with pytest.raises(UsageError, match="another target.*population"):
        load_checkpoint(path, WalkTarget(5.0, "planar", "cma", 8, 0, params_sha256(BASE)))
    d = pickle.loads(path.read_bytes())
    d["version"] = 999
    path.write_bytes(pickle.dumps(d))
    with pytest.raises(UsageError, match="version"):
        load_checkpoint(path, t)
    path.write_bytes(b"not a pickle")
    with pytest.raises(UsageError, match="not a walk checkpoint"):
        load_checkpoint(path, t)


@pytest.mark.integration   # Ray starts worker processes
def test_resume_is_bit_identical_and_a_dying_worker_is_retried_and_counted(tmp_path):
    from walk.engine import CRASH_HOOK_ENV, RayEngine

    cfg = load_config(overrides={"plant.root": "planar"})
    target = WalkTarget(1.0, "planar", "breeder", 4, 2, params_sha256(BASE))
    hook = tmp_path / "crash-once"
    hook.write_text("x")
    os.environ[CRASH_HOOK_ENV] = str(hook)
    engine = RayEngine(workers=2)
    try:
        whole = run_walk(BASE, cfg, target, 2, engine, tmp_path / "whole.pkl")
        assert engine.worker_crashes >= 1 and engine.retries >= 1 and not hook.exists()
        os.environ.pop(CRASH_HOOK_ENV)
        run_walk(BASE, cfg, target, 1, engine, tmp_path / "part.pkl")      # stopped after generation 1 ...
        resumed = run_walk(BASE, cfg, target, 2, engine, tmp_path / "rest.pkl", resume=tmp_path / "part.pkl")
    finally:
        os.environ.pop(CRASH_HOOK_ENV, None)
        engine.close()
    assert np.array_equal(resumed.best_x, whole.best_x) and resumed.best_score == whole.best_score
    assert [g["best"] for g in resumed.generations] == [g["best"] for g in whole.generations]
    assert whole.evaluations == resumed.evaluations == 3 * 4 - 2              # the elite is not walked again


class _SeedRecorder:
    """An engine that walks nothing: a bowl score plus noise that depends on the fault seed, and a log of the
    fault seed every batch walked on (the real walks are tests/test_walk_realtime_model.py's)."""
    name, retries, worker_crashes = "fake", 0, 0

    def __init__(self):
        self.batches: list[tuple[int, int]] = []     # (fault seed, candidates)

    def evaluate(self, genome, xs, config, seconds, trials=1):
        seed = config.faults.seed
        self.batches.append((seed, len(xs)))
        return [{"score": float(s) + 0.05 * ((seed * 7 + 3) % 5), "distance_m": 0.0, "fell": False}
                for s in _bowl(xs, genome)]


@pytest.mark.parametrize("fresh", [False, True])
def test_fresh_faults_give_each_generation_new_seeds_and_walk_the_carried_over_population_again(fresh, tmp_path):
    cfg = load_config(overrides={"plant.root": "planar", "faults.cmd.loss": 0.1, "faults.seed": 40})
    target = WalkTarget(1.0, "planar", "breeder", 6, 3, params_sha256(BASE), faults=("loss=0.1",), trials=4,
                        fresh_faults=fresh)
    engine = _SeedRecorder()
    result = run_walk(BASE, cfg, target, 3, engine, tmp_path / "c.pkl")
    if not fresh:
        assert {s for s, _ in engine.batches} == {40} and result.rewalked == 0
        return
    # generation g walks seeds 40 + 4 g ..: first the population carried over (6), then its new candidates
    assert [s for s, _ in engine.batches] == [40, 44, 44, 48, 48, 52, 52]
    assert [n for _, n in engine.batches][1::2] == [6, 6, 6] and result.rewalked == 18
    assert result.evaluations == sum(n for _, n in engine.batches) - 18
    # the best is scored on the last generation's seeds, not a lucky score under earlier ones
    noise_52 = 0.05 * ((52 * 7 + 3) % 5)
    assert result.best_score == pytest.approx(_bowl([result.best_x], WalkGenome(BASE))[0] + noise_52)
    part = run_walk(BASE, cfg, target, 1, _SeedRecorder(), tmp_path / "part.pkl")
    assert part.rewalked == 6
    resumed = run_walk(BASE, cfg, target, 3, _SeedRecorder(), tmp_path / "rest.pkl", resume=tmp_path / "part.pkl")
    assert np.array_equal(resumed.best_x, result.best_x) and resumed.best_score == result.best_score
