"""Ray as the walk stage's engine: candidates walked in batches on local worker processes or on a cluster.

    RayEngine(workers=2, address=None)   ray.init locally with `workers` CPUs, or join the cluster at address
        .evaluate(genome, xs, config, seconds, trials=1) -> list[dict]   one walk.fitness.evaluate per candidate
        .retries, .worker_crashes         candidates re-run because their worker died, and how many died
        .close()

A worker that dies (killed, out of memory, a crash in native code) fails its task; the candidate is
submitted again (at most MAX_RETRIES times, then scored as a fall) and counted, so the run survives it.
A candidate whose simulation diverges is a fall already (walk.fitness.evaluate), never an exception.
"""
from __future__ import annotations

import os

from common.errors import UsageError

MAX_RETRIES = 3
CRASH_HOOK_ENV = "REDBOT_WALK_CRASH_ONCE"   # tests: a worker that finds this file deletes it and dies


def _walk_one(genome, config, x, seconds, trials=1):  # runs in a Ray worker
    hook = os.environ.get(CRASH_HOOK_ENV)
    if hook:
        try:
            os.remove(hook)
        except FileNotFoundError:
            pass
        else:
            os._exit(17)                                # a worker that dies mid-task
    from walk.fitness import evaluate

    return evaluate(genome, x, config, seconds, trials)


PROBE_S = 5.0


def _reachable(address: str) -> None:
    """A TCP connection to the Ray head's GCS port, so an unreachable address is one line (ray.init itself retries
    for minutes)."""
    import socket

    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=PROBE_S):
            pass
    except (OSError, ValueError) as e:
        why = getattr(e, "strerror", None) or type(e).__name__
        raise UsageError(f"--ray-address {address!r}: cannot reach a Ray head there ({why}); start one with "
                         f"`ray start --head` and give the address it prints") from None


class RayEngine:
    name = "ray"

    def __init__(self, workers: int = 2, address: str | None = None):
        import ray

        self._ray = ray
        self.address = address
        if address:
            _reachable(address)
        try:
            if address:
                ray.init(address=address, logging_level="ERROR", log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise UsageError(f"--ray-address {address!r}: cannot join the Ray cluster ({msg})" if address
                             else f"--workers {workers}: Ray did not start ({msg})") from None
        self.workers = int(ray.cluster_resources().get("CPU", workers)) if address else workers
        self._task = ray.remote(max_retries=0)(_walk_one)
        self.retries = 0
        self.worker_crashes = 0

    def evaluate(self, genome, xs, config, seconds: float, trials: int = 1) -> list[dict]:
        ray = self._ray
        g, c = ray.put(genome), ray.put(config)
        pending = {i: self._task.remote(g, c, x, seconds, trials) for i, x in enumerate(xs)}
        tries = dict.fromkeys(pending, 0)
        out: list[dict | None] = [None] * len(xs)
        while pending:
            i, ref = next(iter(pending.items()))
            try:
                out[i] = ray.get(ref)
                del pending[i]
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.RayTaskError,
                    ray.exceptions.LocalRayletDiedError, ray.exceptions.NodeDiedError) as e:
                self.worker_crashes += 1
                tries[i] += 1
                if tries[i] > MAX_RETRIES:
                    out[i] = {"score": float("inf"), "fell": True, "distance_m": 0.0, "diverged": True,
                              "error": f"worker died {tries[i]} times: {type(e).__name__}"}
                    del pending[i]
                else:
                    self.retries += 1
                    pending[i] = self._task.remote(g, c, xs[i], seconds, trials)
        return out

    def close(self) -> None:
        self._ray.shutdown()
