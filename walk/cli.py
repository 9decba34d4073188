"""`redbot-hil evolve`: the staged GA of seed A (controller/cli.py) and, with `--stage walk`, the walk stage:
its options, its progress bar, its report and the sim-to-HIL confirmation (the best candidate through
`redbot-hil run`, three processes over Zenoh)."""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

from common.errors import UsageError

CONFIRM_MARGIN_S = 120.0         # a confirming run's own timeout beyond its walk


def _ray_address(text: str) -> None:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UsageError(f"--ray-address {text!r}: must be HOST:PORT of a Ray head (ray start --head prints it)")


def register(sub: argparse._SubParsersAction) -> None:
    from common.roleargs import add_command
    from controller.cli import add_evolve_args

    p = add_command(sub, "evolve", help="evolve a spiking CPG (staged GA), or its gait in the physics (--stage walk)",
                    description="--stage staged (default): seed A's staged GA for a frequency and hip-knee phase, "
                                "optionally joint profiles. --stage walk: the feedback gains and profile genes of a "
                                "network, scored by walking each candidate in MuJoCo (in-process lock step), spread "
                                "over Ray workers or a cluster. Both write a parameter file that `controller`, `run`, "
                                "`set` and `fmu build` take (--params).",
                    examples=["redbot-hil evolve --freq 1.5 --phase 45 --out gait.json",
                              "redbot-hil evolve --freq 1.5 --phase 45 --profile human --json --plot out/",
                              "redbot-hil evolve --stage walk --root planar --generations 20 --workers 2 --out walk.json",
                              "redbot-hil evolve --stage walk --ray-address 10.0.0.5:6379 --population 256 --confirm"],
                    func=run)
    p.add_argument("--stage", choices=("staged", "walk"), default="staged",
                   help="staged: seed A's GA (default); walk: evolve against the physics")
    add_evolve_args(p)
    add_walk_args(p)


def run(args: argparse.Namespace) -> int:
    if args.stage == "walk":
        return run_walk_stage(args)
    from controller.cli import run_evolve

    return run_evolve(args)


def add_walk_args(p: argparse.ArgumentParser) -> None:
    """The options only the walk stage reads (evolve's --freq, --phase, --seed, --out, --json and --plot are shared)."""
    from bus.faults import parse_fault
    from common.roleargs import InputFile, Number, OutputFile, Spec
    from controller.cli import ParamsFile
    from walk.optimizers import OPTIMIZERS

    g = p.add_argument_group("walk stage (--stage walk)")
    g.add_argument("--params", metavar="FILE", type=ParamsFile(),
                   help="start from this parameter file (default: the staged GA's network at --freq, else the "
                        "bundled gait)")
    g.add_argument("--generations", type=Number(1, 100_000, integer=True), default=30, metavar="G",
                   help="generations after the first population (default 30)")
    g.add_argument("--population", type=Number(2, 1_000_000, integer=True), default=16, metavar="P",
                   help="candidates per generation, >= 2 (default 16)")
    g.add_argument("--seconds", type=Number(1, 600, unit="s"), default=20.0, metavar="S",
                   help="walk per candidate (default 20)")
    g.add_argument("--root", choices=("planar", "boom"), default="planar", help="the plant's root (default planar)")
    g.add_argument("--optimizer", choices=OPTIMIZERS, default="breeder",
                   help="the breeder GA (default) or CMA-ES (the cma package)")
    g.add_argument("--assist", type=Number(0, 100, unit="N m/rad"), default=0.0, metavar="NM_PER_RAD",
                   help="curriculum: a soft boom on the torso pitch fading to 0 over --assist-until of the "
                        "generations; a candidate is a result only once it is 0 (default none)")
    g.add_argument("--assist-until", type=Number(0, 1, above=True), default=0.7, metavar="FRACTION",
                   help="the share of the generations the assist fades over (default 0.7)")
    g.add_argument("--workers", type=Number(1, 4096, integer=True), default=2, metavar="N",
                   help="local Ray worker processes (default 2)")
    g.add_argument("--ray-address", metavar="HOST:PORT",
                   type=Spec(_ray_address, ("nohost", "host:port", "h:0", "h:70000", ":6379")),
                   help="join this Ray cluster instead of starting one")
    g.add_argument("--checkpoint", metavar="FILE", type=OutputFile(create_parent=True),
                   help="written after every generation (default OUT.ckpt)")
    g.add_argument("--resume", metavar="CHECKPOINT", type=InputFile(),
                   help="continue this run (the same target: bit-identical to an uninterrupted one)")
    g.add_argument("--fault", dest="faults", action="append", default=[], metavar="[cmd:|fb:]KIND=VALUE",
                   type=Spec(parse_fault, ("loss", "loss=2", "delay_ms=x", "up:loss=0.1")),
                   help="walk every candidate on a faulty bus, as `run --fault` (real time, simulated: lost and "
                        "late frames, the watchdog); repeatable")
    g.add_argument("--trials", type=Number(1, 100, integer=True), default=None, metavar="N",
                   help="with --fault: walks per candidate, successive fault seeds; score the mean (default 3)")
    g.add_argument("--fresh-faults", action="store_true",
                   help="with --fault: new fault seeds every generation (the carried-over population walked again "
                        "on them), so the search cannot fit one set of loss patterns")
    g.add_argument("--command-repeat", type=Number(1, 4, integer=True), default=1, metavar="N",
                   help="with --fault: every command's frames sent N times (controller.command_repeat; default 1)")
    g.add_argument("--confirm", action="store_true",
                   help="run the best candidate through `redbot-hil run` (real time over Zenoh) and report the "
                        "supervisor's figures")


def base_network(args: argparse.Namespace, config):
    """The network the walk stage starts from: --params (with --freq: time-scaled to it,
    controller.spiking.timescale), the staged GA's network at --freq, or the bundled; with --profile (and
    not the staged GA's run, which fits it itself) its pools fitted to that profile first
    (controller.spiking.reprofile: the oscillator stays)."""
    from controller.spiking.params import bundled_params_path, load_params

    if args.freq is not None and not args.params:   # the staged GA first, at --freq, to the profile
        from controller.spiking.gaitdata import GaitDataError, load_profile
        from controller.spiking.stages import EvolutionError, evolve

        bundled = load_params(bundled_params_path())
        phase = args.phase if args.phase is not None else float(bundled.target["phase_deg"])
        try:
            profile = load_profile(args.profile or "human")
            return evolve(args.freq, phase, profile=profile, seed=args.seed, topology=args.topology,
                          dt_s=args.dt_ms * 1e-3).params
        except (GaitDataError, EvolutionError) as e:
            raise UsageError(f"--freq {args.freq:g}: the staged GA found no base network ({e})") from None
    if args.params:
        try:
            params = load_params(args.params)
        except (OSError, ValueError) as e:
            raise UsageError(f"--params {args.params}: {e}") from None
        if args.freq is not None:
            from controller.spiking.timescale import factor_for, stretched  # the same network, slowed or sped up

            try:
                params = stretched(params, factor_for(params, args.freq), args.freq)
            except ValueError as e:
                raise UsageError(f"--freq {args.freq:g} from --params {args.params}: {e}") from None
    else:
        params = load_params(bundled_params_path())
    if args.profile is None:
        return params
    from controller.spiking.gaitdata import GaitDataError, load_profile
    from controller.spiking.reprofile import reprofiled

    try:
        return reprofiled(params, load_profile(args.profile), seed=args.seed)
    except (GaitDataError, ValueError) as e:
        raise UsageError(f"--profile {args.profile}: {e}") from None


class _Progress:
    """A rich progress bar on a terminal (generation, best fitness, evaluations/s); silent otherwise."""

    def __init__(self, enabled: bool, generations: int) -> None:
        self.enabled, self.generations = enabled, generations
        self._bar = self._task = None
        self._t0 = time.perf_counter()

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._bar = Progress(TextColumn("walk"), BarColumn(), TextColumn("gen {task.completed:>3.0f}/{task.total:.0f}"),
                                 TextColumn("best {task.fields[best]}"), TextColumn("{task.fields[rate]} eval/s"),
                                 TimeElapsedColumn(), transient=False)
            self._bar.__enter__()
            self._task = self._bar.add_task("walk", total=self.generations + 1, best="-", rate="-")
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)

    def __call__(self, result) -> None:
        if self._bar is None:
            return
        rate = result.evaluations / result.eval_wall_s if result.eval_wall_s else 0.0
        best = "-" if not math.isfinite(result.best_score) else f"{result.best_score:.3g}"
        self._bar.update(self._task, completed=len(result.generations), best=best, rate=f"{rate:.2f}")


def confirm(params_file: Path, args: argparse.Namespace, in_process: dict) -> dict:
    """The best candidate through `redbot-hil run` (controller, plant and supervisor as processes over Zenoh,
    in real time): the supervisor's distance, fall and timing, beside the in-process walk."""
    cmd = [sys.executable, "-m", "redbot_hil", "run", "--params", str(params_file), "--root", args.root,
           "--seconds", f"{args.seconds:g}", "--json"] + [f"--fault={f}" for f in args.faults] \
        + (["-o", f"controller.command_repeat={args.command_repeat}"] if args.command_repeat != 1 else [])
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=args.seconds + CONFIRM_MARGIN_S)
    except subprocess.TimeoutExpired:
        return {"ok": False, "error": f"redbot-hil run did not finish within {args.seconds + CONFIRM_MARGIN_S:g} s"}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode not in (0, 1) or not lines:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return {"ok": False, "error": f"redbot-hil run exited {p.returncode}: {tail}"}
    rep = json.loads(lines[-1])
    dist = rep.get("distance_m")
    out = {"ok": True, "command": " ".join(["redbot-hil"] + cmd[3:]), "distance_m": dist,
           "fell": rep.get("fell"), "fell_at_s": rep.get("fell_at_s"), "duration_s": rep.get("duration_s"),
           "loop_latency_us": rep.get("loop_latency_us"), "tick_lateness_us": rep.get("tick_lateness_us"),
           "command_jitter_us": rep.get("command_jitter_us"), "deadline_misses": rep.get("deadline_misses"),
           "in_process_distance_m": in_process.get("distance_m")}
    ref = in_process.get("distance_m")
    if dist is not None and ref:
        out["distance_error"] = round(abs(dist - ref) / abs(ref), 4)
    return out


def _finite(v: float) -> float | None:
    return round(v, 4) if math.isfinite(v) else None


def run_walk_stage(args: argparse.Namespace) -> int:
    from bus.faults import merge_faults
    from common.config import load_config
    from controller.spiking.params import params_sha256, save_params
    from controller.spiking.stages import refigured
    from walk.engine import RayEngine
    from walk.evolve import WalkTarget, run_walk
    from walk.genome import WalkGenome

    if args.trials is not None and not args.faults:
        raise UsageError("--trials: only with --fault (a walk without faults is the same every time)")
    if args.fresh_faults and not args.faults:
        raise UsageError("--fresh-faults: only with --fault (there are no fault seeds to draw without one)")
    if args.command_repeat != 1 and not args.faults:
        raise UsageError("--command-repeat: only with --fault (lock step sends every command once)")
    trials = (args.trials or 3) if args.faults else 1
    repeat = int(args.command_repeat)
    config = load_config(getattr(args, "config", None),
                         {**merge_faults(args.faults), "controller.command_repeat": repeat})
    base = base_network(args, config)
    out = Path(args.out)
    checkpoint = Path(args.checkpoint) if args.checkpoint else Path(str(out) + ".ckpt")
    for path, flag in ((out, "--out"), (checkpoint, "--checkpoint")):
        if path.parent and not path.parent.exists():
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise UsageError(f"{flag} {path}: cannot create its directory ({e.strerror})") from None
    target = WalkTarget(args.seconds, args.root, args.optimizer, args.population, args.seed, params_sha256(base),
                        frequency_hz=args.freq, assist_nm_per_rad=args.assist,
                        assist_until=args.assist_until if args.assist else 0.0,
                        assist_generations=args.generations if args.assist else 0,
                        faults=tuple(args.faults), trials=trials, fresh_faults=args.fresh_faults,
                        command_repeat=repeat)
    engine = RayEngine(workers=args.workers, address=args.ray_address)
    try:
        with _Progress(sys.stderr.isatty() and not args.json, args.generations) as progress:
            result = run_walk(base, config, target, args.generations, engine, checkpoint, resume=args.resume,
                              progress=progress)
    finally:
        engine.close()
    genome = WalkGenome(base)
    best = genome.params(result.best_x)
    best.achieved = refigured(best)     # the profile genes moved: the base network's figures no longer hold
    walked = result.best_walk or {}
    best.stages = [*best.stages, {   # how this file was made, so it can be made again
        "name": "walk", "generations": len(result.generations), "fitness": _finite(result.best_score),
        "wall_s": None, "converged": False,   # no wall time: a resumed run writes the same file
        "seed": args.seed, "optimizer": args.optimizer, "population": args.population, "seconds": args.seconds,
        "root": args.root, "base_sha256": target.base_sha256, "faults": list(args.faults), "trials": trials,
        **({"fresh_faults": True} if args.fresh_faults else {}),   # only when set: older runs' files unchanged
        **({"command_repeat": repeat} if repeat != 1 else {}),
        "distance_m": walked.get("distance_m"), "fell": walked.get("fell")}]
    try:
        save_params(best, out)
    except OSError as e:
        raise UsageError(f"--out {out}: cannot write ({e.strerror})") from None
    walk = result.best_walk or {}
    report = {
        "stage": "walk", "engine": engine.name, "workers": engine.workers, "ray_address": args.ray_address,
        "optimizer": args.optimizer, "population": args.population, "seconds": args.seconds, "root": args.root,
        "evaluations": result.evaluations, "rewalked": result.rewalked,
        "evaluations_per_s": round(result.evaluations / result.eval_wall_s, 3) if result.eval_wall_s else None,
        "retries": result.retries, "worker_crashes": result.worker_crashes, "diverged": result.diverged,
        "best": {"distance_m": walk.get("distance_m"), "fell": walk.get("fell"), "fell_at_s": walk.get("fell_at_s"),
                 "fitness": None if not math.isfinite(result.best_score) else round(result.best_score, 4)},
        "generations": result.generations, "confirmed": None, "checkpoint": str(checkpoint),
        "params_file": str(out), "seed": args.seed, "faults": list(args.faults), "trials": trials,
        "fresh_faults": args.fresh_faults, "command_repeat": repeat,
    }
    if args.confirm:
        report["confirmed"] = confirm(out, args, walk)
    if args.plot:
        report["plots"] = write_plots(Path(args.plot), result)
    if args.json:
        print(json.dumps(report))
    else:
        b = report["best"]
        print(f"walk stage: {result.evaluations} evaluations on {engine.workers} workers "
              f"({report['evaluations_per_s']} /s); best {b['distance_m']} m, "
              f"{'fell at ' + str(b['fell_at_s']) + ' s' if b['fell'] else 'no fall'}, fitness {b['fitness']}")
        if report["confirmed"]:
            c = report["confirmed"]
            print("confirmed in redbot-hil run: " + (f"{c['distance_m']} m, fell {c['fell']}" if c["ok"] else c["error"]))
        print(f"wrote {out} (checkpoint {checkpoint})")
    return 0


def write_plots(directory: Path, result) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--plot {directory}: cannot create directory ({e.strerror})") from None
    gens = [g["generation"] for g in result.generations]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(gens, [g["best"] for g in result.generations], label="best")
    ax.plot(gens, [g["median"] for g in result.generations], label="median")
    ax.set_xlabel("generation")
    ax.set_ylabel("score (lower is better)")
    ax.legend()
    fig.tight_layout()
    path = directory / "walk_fitness.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [str(path)]
