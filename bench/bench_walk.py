"""The walk stage's throughput: candidates walked per second on Ray with 1 and 2 local workers, on a two-node
Ray cluster started here (`ray start --head` plus a second node), and the in-process walk against the bare
MuJoCo step rate of the same model (all measured in this run).

Figures:
  in-process        one candidate's closed loop (walk.closedloop.ClosedLoop in lock step: CPG source, reflexes,
                    commands and answers as their receivers assemble them, servo model, MuJoCo) in simulated
                    seconds per wall second, beside mujoco.mj_step alone on the same model and variant (ctrl
                    held), in turn for seven rounds (medians): the ratio says whether the controller dominates
                    (target >= 0.5x); also the same loop with every frame encoded and decoded (frames=True);
                    for one candidate of the batch (its reflexes and sensory inputs on) and for the base file;
  ray N workers     evaluations/s of one batch of --candidates walks of --seconds each (the second batch:
                    the first starts the workers and compiles their kernels), and the scaling efficiency
                    rate(2) / (2 rate(1));
  ray 2 nodes       the same batch on a cluster of two `ray start` nodes with one CPU each (Ray puts its nodes
                    on the host's primary address, not on 127.0.0.1; both are on this machine).

The batch walks under the boom (--root boom, the default) so that every candidate runs its full length and
the batches cost the same; --root planar walks until each falls.

    .venv/bin/python bench/bench_walk.py [--candidates 8] [--seconds 5] [--no-cluster] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from common.config import load_config  # noqa: E402
from common.ports import free_port  # noqa: E402
from controller.spiking.params import bundled_params_path, load_params  # noqa: E402
from walk.genome import WalkGenome  # noqa: E402


def candidates(genome: WalkGenome, n: int, seed: int) -> np.ndarray:
    """n candidates around the base network (seeded): the same batch for every engine."""
    rng = np.random.default_rng(seed)
    span = genome.upper - genome.lower
    return np.clip(genome.start + 0.1 * span * rng.standard_normal((n, len(genome))), genome.lower, genome.upper)


def in_process(params, config, seconds: float, rounds: int = 7) -> dict:
    """The closed loop (values handed over as received, the evaluator's lock step; and with every frame
    encoded and decoded, as over a bus) against mj_step alone, in turn for `rounds` rounds: medians."""
    import mujoco

    from controller.spiking.source import from_params
    from plant.process import make_plant
    from walk.closedloop import ClosedLoop

    for frames in (False, True):
        ClosedLoop(config, cpg=from_params(params, config), frames=frames).run(1.0)   # warm: kernels compiled
    rates: dict[str, list[float]] = {"loop": [], "frames": [], "bare": []}
    plant = make_plant(config)
    m, d = plant.model, plant.data
    n = int(round(seconds / m.opt.timestep))

    def walk_rate(frames: bool) -> float:
        loop = ClosedLoop(config, cpg=from_params(params, config), frames=frames)
        t0 = time.perf_counter()
        walk = loop.run(seconds)
        return walk.seconds / (time.perf_counter() - t0)

    def bare_rate() -> float:
        mujoco.mj_resetData(m, d)
        d.ctrl[:] = 0.0
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        return n * m.opt.timestep / (time.perf_counter() - t0)

    for _ in range(rounds):        # the loop and the bare steps back to back: each round's ratio on one host speed
        rates["loop"].append(walk_rate(False))
        rates["bare"].append(bare_rate())
        rates["frames"].append(walk_rate(True))
    med = {k: float(np.median(v)) for k, v in rates.items()}
    ratios = [a / b for a, b in zip(rates["loop"], rates["bare"])]
    return {"sim_s": round(n * m.opt.timestep, 3), "rounds": rounds,
            "closed_loop_sim_s_per_s": round(med["loop"], 2), "with_frames_sim_s_per_s": round(med["frames"], 2),
            "bare_mj_step_sim_s_per_s": round(med["bare"], 2), "ratio": round(float(np.median(ratios)), 3),
            "ratio_min": round(min(ratios), 3), "ratio_max": round(max(ratios), 3),
            "with_frames_ratio": round(med["frames"] / med["bare"], 3),
            "physics_dt_s": m.opt.timestep, "mj_steps": n}


def ray_rate(genome, xs, config, seconds: float, workers: int | None = None, address: str | None = None) -> dict:
    from walk.engine import RayEngine

    engine = RayEngine(workers=workers or 1, address=address)
    try:
        engine.evaluate(genome, xs, config, seconds)                      # warm: workers up, kernels compiled
        t0 = time.perf_counter()
        walks = engine.evaluate(genome, xs, config, seconds)
        wall = time.perf_counter() - t0
    finally:
        engine.close()
    sim = sum(w.get("seconds", 0.0) for w in walks)
    return {"workers": engine.workers, "evaluations": len(xs), "wall_s": round(wall, 3),
            "evaluations_per_s": round(len(xs) / wall, 3), "sim_s_per_s": round(sim / wall, 2),
            "crashes": engine.worker_crashes}


def ray_cli() -> str:
    exe = Path(sys.executable).with_name("ray")
    return str(exe) if exe.exists() else (shutil.which("ray") or "ray")


def two_node_cluster(genome, xs, config, seconds: float) -> dict:
    """A head and a second node (one CPU each), each a `ray start --block` in its own process group, the batch
    run on them, both stopped by signalling their groups (a plain `ray stop` would stop every Ray on the host)."""
    import ray

    exe, port = ray_cli(), free_port()
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    tmp = tempfile.mkdtemp(prefix="ray-bench-")
    common = ["--block", "--num-cpus=1", "--disable-usage-stats"]
    nodes = []
    try:
        nodes.append(subprocess.Popen([exe, "start", "--head", f"--port={port}", "--include-dashboard=false",
                                       f"--temp-dir={tmp}", *common], env=env, start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        head = f"{_node_ip()}:{port}"
        deadline = time.monotonic() + 120
        while True:                                 # the head's GCS up before the second node joins
            try:
                ray.init(address=head, logging_level="ERROR", log_to_driver=False)
                break
            except (ConnectionError, RuntimeError):
                if time.monotonic() > deadline or nodes[0].poll() is not None:
                    return {"error": "the head node did not start"}
                time.sleep(1.0)
        nodes.append(subprocess.Popen([exe, "start", f"--address={head}", *common], env=env, start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        while sum(n["Alive"] for n in ray.nodes()) < 2:
            if time.monotonic() > deadline or nodes[1].poll() is not None:
                ray.shutdown()
                return {"error": "the second node did not join"}
            time.sleep(0.5)
        ray.shutdown()
        out = ray_rate(genome, xs, config, seconds, address=head)
        out["address"], out["nodes"] = head, 2
        return out
    finally:
        for proc in reversed(nodes):
            stop_group(proc)
        shutil.rmtree(tmp, ignore_errors=True)


def stop_group(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGTERM a `ray start --block` and its processes; SIGKILL what is left after grace_s."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            continue
        time.sleep(1.0)                               # the group's children after their parent
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _node_ip() -> str:
    from ray.util import get_node_ip_address

    return get_node_ip_address()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=32, help="batch for the Ray figures (a short batch is all overhead)")
    ap.add_argument("--seconds", type=float, default=5.0, help="walk per candidate (s)")
    ap.add_argument("--root", choices=("boom", "planar"), default="boom")
    ap.add_argument("--params", help="base network (default: the bundled gait)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-cluster", action="store_true", help="skip the two-node cluster")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    config = load_config(overrides={"plant.root": args.root})
    genome = WalkGenome(load_params(args.params or bundled_params_path()))
    xs = candidates(genome, args.candidates, args.seed)
    out = {"candidates": args.candidates, "seconds": args.seconds, "root": args.root, "cpus": os.cpu_count(),
           "in_process": in_process(genome.params(xs[0]), config, max(args.seconds, 5.0)),
           "in_process_base": in_process(genome.base, config, max(args.seconds, 5.0))}
    one = ray_rate(genome, xs, config, args.seconds, workers=1)
    two = ray_rate(genome, xs, config, args.seconds, workers=2)
    out["ray"] = {"1": one, "2": two,
                  "scaling_efficiency": round(two["evaluations_per_s"] / (2 * one["evaluations_per_s"]), 3)}
    if not args.no_cluster:
        out["ray_two_nodes"] = two_node_cluster(genome, xs, config, args.seconds)
        if "evaluations_per_s" in out["ray_two_nodes"]:
            out["ray_two_nodes"]["vs_local_2_workers"] = round(
                out["ray_two_nodes"]["evaluations_per_s"] / two["evaluations_per_s"], 3)
    if args.json:
        print(json.dumps(out))
        return 0
    for key, what in (("in_process", "a candidate (reflexes, sensory inputs)"), ("in_process_base", "the base file")):
        ip = out[key]
        print(f"in-process closed loop, {what}: {ip['closed_loop_sim_s_per_s']:.2f} sim s/s (median of "
              f"{ip['rounds']} rounds)")
        print(f"  with frames (codec)      {ip['with_frames_sim_s_per_s']:>8.2f} sim s/s   ratio {ip['with_frames_ratio']:.3f}")
        print(f"  bare mj_step (same model){ip['bare_mj_step_sim_s_per_s']:>8.2f} sim s/s   ratio {ip['ratio']:.3f} "
              f"(rounds {ip['ratio_min']:.3f}..{ip['ratio_max']:.3f}; target >= 0.5)")
    for k in ("1", "2"):
        r = out["ray"][k]
        print(f"ray, {k} local worker(s)   {r['evaluations_per_s']:>8.3f} eval/s  ({r['sim_s_per_s']} sim s/s, "
              f"{r['evaluations']} x {args.seconds:g} s in {r['wall_s']} s)")
    print(f"scaling efficiency 1 -> 2 workers: {out['ray']['scaling_efficiency']:.3f}")
    if "ray_two_nodes" in out:
        r = out["ray_two_nodes"]
        if "error" in r:
            print(f"ray, two nodes: did not start ({r['error']})")
        else:
            print(f"ray, two nodes (1 CPU each, {r['address']})  {r['evaluations_per_s']:>8.3f} eval/s  "
                  f"({r['vs_local_2_workers']}x two local workers)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
