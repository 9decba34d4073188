"""Encode+decode rate of servo command frames: bus.codec against cantools on the same DBC, same run.

    .venv/bin/python bench/bench_codec.py [--frames N] [--repeats R]

Prints frames/s for each (best of R runs over the same N frames) and the ratio codec/cantools.
Both sides do the same job: typed values -> 8 bytes -> values, with range checks on encode.
"""
from __future__ import annotations

import argparse
import random
import time

import cantools

from bus import codec
from bus.codec import Decoder
from bus.frames import CommandAssembler, ServoCommandFrame


def make_frames(n: int, seed: int = 1) -> list[ServoCommandFrame]:
    rnd = random.Random(seed)
    return [ServoCommandFrame(1, rnd.randrange(3), (rnd.randrange(700, 2301), rnd.randrange(700, 2301)),
                              (rnd.random() < 0.9, rnd.random() < 0.9), k % 16384, (k * 1000) % (1 << 24))
            for k in range(n)]


def run_codec(frames) -> float:
    t0 = time.perf_counter()
    for f in frames:
        codec.decode(codec.encode(f))
    return time.perf_counter() - t0


def run_cantools(db, frames) -> float:
    sigs = [(db.get_message_by_frame_id(codec.frame_id(f)), codec.signals(f)) for f in frames]
    t0 = time.perf_counter()
    for msg, s in sigs:
        msg.decode(msg.encode(s, strict=True), decode_choices=False)
    return time.perf_counter() - t0


def run_vector_path(n: int) -> float:
    """One RedBot command tick end to end: encode_command (2 frames) -> Decoder -> CommandAssembler."""
    dec, asm = Decoder(robot_id=1, limits=[(700.0, 2300.0)] * 4), CommandAssembler(4)
    pulses, enabled = [1500.0, 1520.0, 1480.0, 1510.0], [True] * 4
    t0 = time.perf_counter()
    for k in range(n):
        for raw in codec.encode_command(1, pulses, enabled, k, k * 1000):
            asm.add(dec.decode(raw))
    assert asm.counters["complete"] == n
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    db = cantools.database.load_string(codec.dbc_text(1), database_format="dbc")
    frames = make_frames(a.frames)
    t_codec = t_cant = float("inf")
    for _ in range(a.repeats):  # interleaved, so a load change on the shared host hits both
        t_codec = min(t_codec, run_codec(frames))
        t_cant = min(t_cant, run_cantools(db, frames))
    r_codec, r_cant = a.frames / t_codec, a.frames / t_cant
    print(f"command frames, encode+decode, {a.frames} frames, best of {a.repeats}")
    print(f"  bus.codec : {r_codec:12,.0f} frames/s  ({1e6 / r_codec:6.2f} us/frame)")
    print(f"  cantools  : {r_cant:12,.0f} frames/s  ({1e6 / r_cant:6.2f} us/frame)")
    print(f"  ratio codec/cantools: {r_codec / r_cant:.1f}x")
    n_vec = a.frames // 2
    t_vec = min(run_vector_path(n_vec) for _ in range(a.repeats))
    print(f"RedBot command tick (4 servos: encode_command -> Decoder -> CommandAssembler): "
          f"{1e6 * t_vec / n_vec:.2f} us/tick")


if __name__ == "__main__":
    main()
