"""How robust a gait is to a faulty bus: one parameter file walked in the real-time model of the loop
(walk.closedloop, timing "realtime") once per fault seed, and what share of the walks stayed up.

    walk_seeds(params, config, seconds, seeds) -> list[dict]   one walk per fault seed (Walk.as_dict + seed)
    summary(walks) -> dict                                     walked, fell, median and range of the falls

    python -m walk.trials PARAMS --root planar --seconds 60 --fault loss=0.1 --seeds 10 30 [--command-repeat N] [--json]

The seeds are data: a gait searched with `evolve --stage walk --fault ... --trials N` (fault seeds 0..N-1)
is judged here on seeds it never saw.
"""
from __future__ import annotations

import statistics
from typing import Iterable


def walk_seeds(params, config, seconds: float, seeds: Iterable[int]) -> list[dict]:
    """Walk `params` (controller.spiking.params.NetworkParams) for `seconds` once per fault seed, until it falls."""
    from controller.spiking.source import from_params
    from walk.closedloop import ClosedLoop

    out = []
    for seed in seeds:
        cfg = config.model_copy(update={"faults": config.faults.model_copy(update={"seed": int(seed)})})
        loop = ClosedLoop(cfg, cpg=from_params(params, cfg), timing="realtime")
        w = loop.run(seconds, until_fall=True)
        d = w.as_dict()
        d.update(seed=int(seed), incomplete_commands=loop.plant_side.assembler.counters["incomplete"],
                 watchdog_events=loop.plant_side.watchdog.events)
        out.append(d)
    return out


def summary(walks: list[dict]) -> dict:
    falls = [w["fell_at_s"] for w in walks if w["fell"]]
    return {"walks": len(walks), "walked": len(walks) - len(falls), "fell": len(falls),
            "median_fall_s": statistics.median(falls) if falls else None,
            "fall_range_s": [min(falls), max(falls)] if falls else None,
            "median_distance_m": statistics.median(w["distance_m"] for w in walks) if walks else None}


def main(argv: list[str] | None = None) -> int:
    """python -m walk.trials: a parameter file walked once per fault seed in the real-time model of the loop."""
    from bus.faults import parse_fault
    from common.roleargs import Number, OneLineParser, Spec, add_version, guard, parse
    from controller.cli import ParamsFile

    p = OneLineParser(prog="python -m walk.trials", description=__doc__.split("\n\n")[0])
    add_version(p)
    p.add_argument("params", type=ParamsFile(), help="parameter file (redbot-hil evolve --out)")
    p.add_argument("--root", choices=("planar", "boom"), default="planar", help="free planar or on the boom")
    p.add_argument("--seconds", type=Number(0.1, 3600.0, unit="s"), default=60.0, metavar="S")
    p.add_argument("--fault", dest="faults", action="append", default=[], metavar="[cmd:|fb:]KIND=VALUE",
                   type=Spec(parse_fault, ("loss", "loss=2", "delay_ms=x", "up:loss=0.1")),
                   help="as `run --fault` (repeatable); at least one")
    p.add_argument("--seeds", nargs=2, type=Number(0, 2**31, integer=True), default=(10, 30),
                   metavar=("FIRST", "END"), help="fault seeds FIRST..END-1 (default 10 30)")
    p.add_argument("--command-repeat", type=Number(1, 4, integer=True), default=1, metavar="N",
                   help="send every command's frames N times (controller.command_repeat; default 1)")
    p.add_argument("--json", action="store_true", help="one JSON object: the summary and every walk")
    args = parse(p, argv)
    return args if isinstance(args, int) else guard("walk.trials", lambda: _run(args))


def _run(args) -> int:
    import json

    from bus.faults import merge_faults
    from common.config import load_config
    from common.errors import UsageError
    from controller.spiking.params import load_params

    if not args.faults:
        raise UsageError("--fault: at least one (without faults every seed walks the same)")
    first, end = (int(s) for s in args.seeds)
    if end <= first:
        raise UsageError(f"--seeds {first} {end}: END must be above FIRST")
    config = load_config(None, {**merge_faults(args.faults), "plant.root": args.root,
                                "controller.command_repeat": int(args.command_repeat)})
    walks = walk_seeds(load_params(args.params), config, args.seconds, range(first, end))
    s = summary(walks)
    if args.json:
        print(json.dumps({"params": args.params, "root": args.root, "seconds": args.seconds,
                          "faults": args.faults, "command_repeat": int(args.command_repeat), "seeds": [first, end], **s, "runs": walks}))
    else:
        for w in walks:
            print(f"seed {w['seed']}: {w['distance_m']:.3f} m, " + (f"fell at {w['fell_at_s']} s" if w["fell"]
                  else "stayed up") + f", {w['incomplete_commands']} commands incomplete")
        rng = s["fall_range_s"]
        print(f"walked {s['walked']} of {s['walks']}" + (f"; median fall {s['median_fall_s']:g} s "
              f"({rng[0]:g}-{rng[1]:g} s)" if rng else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
