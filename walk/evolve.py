"""The walk stage: evolve a network's feedback gains and profile genes by walking each candidate in the physics.

    WalkTarget(seconds, root, optimizer, population, seed, base_sha256)   what a run evolves for
    run_walk(base, config, target, generations, engine, checkpoint, resume=None, progress=None) -> WalkResult

With faults (the real-time model) every candidate walks `trials` times on successive fault seeds: the same
seeds every generation, or with fresh_faults a new block each generation (fault_seed), the population carried
over walked again on it, so the search cannot fit a fixed set of loss patterns.

Each generation the optimiser asks for a population, the engine walks every candidate in the closed loop
(walk.closedloop: the controller's CPG source and the MuJoCo plant in lock step, no bus), and the optimiser
is told the scores (walk.fitness). After every generation the whole state (optimiser, history, counters)
is written to the checkpoint; resuming from it continues exactly as the uninterrupted run would have,
because the optimisers and the walks are deterministic. A checkpoint of another version or another target
is refused with one line.
"""
from __future__ import annotations

import pickle
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from common.errors import UsageError
from walk.genome import WalkGenome
from walk.optimizers import make

CHECKPOINT_FORMAT = "redbot-hil-walk-checkpoint"
CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class WalkTarget:
    seconds: float
    root: str
    optimizer: str
    population: int
    seed: int
    base_sha256: str        # the starting parameter file, as saved (its JSON)
    frequency_hz: float | None = None
    assist_nm_per_rad: float = 0.0   # curriculum: a soft boom on the torso pitch, fading to 0 ...
    assist_until: float = 0.0        # ... over this fraction of the generations (0: no assist)
    assist_generations: int = 0      # the run's generations the fade is planned over (part of the target, so a
                                     # run resumed with another --generations is refused instead of re-planned)
    faults: tuple[str, ...] = ()     # --fault specs the candidates walk under (the real-time model) ...
    trials: int = 1                  # ... this many times each, with successive fault seeds
    fresh_faults: bool = False       # ... drawn afresh each generation (seed + generation x trials on)
    command_repeat: int = 1          # ... with every command's frames sent this many times (controller.command_repeat)

    def assist_at(self, generation: int, generations: int) -> float:
        """The soft boom's stiffness in this generation (linear fade; 0 from assist_until on)."""
        if not self.assist_nm_per_rad or self.assist_until <= 0:
            return 0.0
        end = self.assist_until * max(self.assist_generations or generations, 1)
        return max(0.0, self.assist_nm_per_rad * (1.0 - generation / end)) if generation < end else 0.0


@dataclass
class WalkResult:
    target: WalkTarget
    best_x: np.ndarray
    best_score: float
    best_walk: dict
    generations: list[dict] = field(default_factory=list)   # {generation, best, median, wall_s}
    evaluations: int = 0
    rewalked: int = 0          # carried-over candidates walked again (new conditions: the assist, fresh faults)
    eval_wall_s: float = 0.0
    retries: int = 0
    worker_crashes: int = 0
    diverged: int = 0


def save_checkpoint(path: Path, target: WalkTarget, optimizer, result: WalkResult) -> None:
    tmp = Path(str(path) + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "target": asdict(target),
                     "optimizer": optimizer, "result": result}, f)
    tmp.replace(path)


def load_checkpoint(path: str | Path, target: WalkTarget):
    """(optimizer, result) of a checkpoint written for `target`; UsageError otherwise."""
    try:
        with open(path, "rb") as f:
            d = pickle.load(f)
    except FileNotFoundError:
        raise UsageError(f"--resume {str(path)!r}: file does not exist") from None
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError, TypeError) as e:
        raise UsageError(f"--resume {str(path)!r}: not a walk checkpoint ({type(e).__name__})") from None
    if not isinstance(d, dict) or d.get("format") != CHECKPOINT_FORMAT:
        raise UsageError(f"--resume {str(path)!r}: not a walk checkpoint")
    if d.get("version") != CHECKPOINT_VERSION:
        raise UsageError(f"--resume {str(path)!r}: checkpoint version {d.get('version')}, this version reads "
                         f"{CHECKPOINT_VERSION}")
    saved = {"command_repeat": 1, **(d.get("target") or {})}     # a checkpoint from before the field: 1 copy
    if saved != asdict(target):
        diff = sorted(k for k in asdict(target) if saved.get(k) != asdict(target)[k])
        raise UsageError(f"--resume {str(path)!r}: written for another target (differs in {', '.join(diff)})")
    return d["optimizer"], d["result"]


def fault_seed(config, target: WalkTarget, generation: int) -> int:
    """The first fault seed generation `generation` walks on (its trials take the next ones): the config's,
    or with fresh_faults a new block of `trials` seeds per generation, so no search fits one set of patterns."""
    return config.faults.seed + (generation * target.trials if target.fresh_faults else 0)


def run_walk(base, config, target: WalkTarget, generations: int, engine, checkpoint: Path | None,
             resume: str | None = None, progress=None) -> WalkResult:
    genome = WalkGenome(base)

    def config_at(generation: int):
        k = target.assist_at(generation, generations)
        update = {"plant": config.plant.model_copy(update={
            "root": target.root, "pitch_assist_nm_per_rad": k, "pitch_assist_damping": 0.05 * k})}
        if target.fresh_faults:
            update["faults"] = config.faults.model_copy(update={"seed": fault_seed(config, target, generation)})
        return config.model_copy(update=update)

    if resume is not None:
        opt, result = load_checkpoint(resume, target)
    else:
        opt = make(target.optimizer, genome, target.population, target.seed)
        result = WalkResult(target, genome.start.copy(), float("inf"), {})
    while opt.generation < generations + 1:          # generation 0 (the start population) plus G more
        t0 = time.perf_counter()
        gen = opt.generation
        cfg, assist = config_at(gen), target.assist_at(gen, generations)
        changed = assist != target.assist_at(gen - 1, generations) or target.fresh_faults
        if gen and changed and hasattr(opt, "rescore"):   # the carried-over scores, walked again under this one's
            def rewalk(xs_, c=cfg):
                result.rewalked += len(xs_)
                return [w["score"] for w in engine.evaluate(genome, xs_, c, target.seconds, target.trials)]
            opt.rescore(rewalk)
        xs = opt.ask()
        walks = engine.evaluate(genome, xs, cfg, target.seconds, target.trials)
        scores = np.array([w["score"] for w in walks], dtype=float)
        opt.tell(scores)
        wall = time.perf_counter() - t0
        result.evaluations += len(xs)
        result.eval_wall_s += wall
        result.diverged += sum(bool(w.get("diverged")) for w in walks)
        result.retries, result.worker_crashes = engine.retries, engine.worker_crashes
        i = int(np.argmin(scores))
        x_best, s_best = opt.best
        if assist:                        # under the soft boom: not a free walk, not a result yet
            s_best = float("inf")
        if s_best <= result.best_score or (target.fresh_faults and not assist):   # fresh: only this generation's
            result.best_x, result.best_score = x_best, s_best
            if scores[i] <= s_best:
                result.best_walk = walks[i]
        finite = scores[np.isfinite(scores)]
        result.generations.append({"generation": opt.generation - 1, "assist_nm_per_rad": round(assist, 4),
                                   "best": round(float(np.min(scores)), 4),
                                   "median": round(float(np.median(finite)), 4) if finite.size else None,
                                   "best_distance_m": walks[i].get("distance_m"), "wall_s": round(wall, 3)})
        if checkpoint is not None:
            save_checkpoint(checkpoint, target, opt, result)
        if progress is not None:
            progress(result)
    return result
