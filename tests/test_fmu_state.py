"""FMU state of SpikingCPG.fmu and RedBotPlant.fmu, FMI 2.0 and 3.0: get, set, free, serialize, deserialize.

Step 1 s, save, step 1 s (A), restore, step 1 s (B): A equals B bit for bit, in fmpy and in a master of our own in C
(tests/fmu_master.c, dlopen and the official headers, in another process), which also continues from a state fmpy
serialized here. A serialized state continues identically in a fresh instance; a state restores the parameters too
(the plant rebuilds its model when the physics differs). Refused with Error and a reason, never a crash: a corrupted,
truncated, empty or foreign state, a state of the other FMU, of the other FMI version or of another build, and
pointers that are not states (those cases run in a child process: this file as a script). One round trip of each
FMU under valgrind finds no error.
"""
from __future__ import annotations

import functools
import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from fmu_slave import Slave, fails
from parity.test_plant_fmu_vs_mujoco import gait

pytestmark = pytest.mark.integration   # FMU builds and child processes: `pytest -m "not integration"` skips them

H = 0.02          # communication step
N = 50            # steps per second
SERVOS = ("left_hip", "right_hip", "left_knee", "right_knee")
KINDS = [("cpg", 2), ("cpg", 3), ("plant", 2), ("plant", 3)]
IDS = [f"{k}-fmi{v}" for k, v in KINDS]
CHILD_TIMEOUT_S = 120


@pytest.fixture(scope="module")
def fmus(cpg_fmus, plant_fmu_builder) -> dict:
    return {**{("cpg", v): cpg_fmus[v] for v in (2, 3)}, **{("plant", v): plant_fmu_builder(v) for v in (2, 3)}}


def schedule(kind: str, k: int) -> dict:
    """The inputs before step k (the plant: a gait; the CPG has none)."""
    return {f"{s}_pulse_us": float(p) for s, p in zip(SERVOS, gait(k))} if kind == "plant" else {}


def run(s: Slave, kind: str, k0: int, n: int = N) -> list:
    """Steps k0 .. k0 + n - 1 with the schedule's inputs; every output after every step."""
    rows = []
    for k in range(k0, k0 + n):
        s.set(schedule(kind, k))
        s.step(k * H, H)
        rows.append(s.outputs())
    return rows


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_restoring_a_state_repeats_the_run_bit_for_bit(fmus, kind, version):
    s = Slave(fmus[kind, version]).start()
    run(s, kind, 0)
    at_save = s.outputs()
    state = s.get_state()
    a = run(s, kind, N)
    s.set_state(state)
    assert s.outputs() == at_save                    # the outputs come back with the state, before any step
    b = run(s, kind, N)
    assert a == b                                    # == on floats: bit for bit (no NaN among the outputs)
    assert a[0] != a[-1]                             # the run moved, so the comparison means something
    s.free_state(state)
    s.free()


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_a_serialized_state_continues_identically_in_a_fresh_instance(fmus, kind, version):
    s = Slave(fmus[kind, version]).start()
    run(s, kind, 0)
    blob = s.serialize(s.get_state())
    a = run(s, kind, N)
    fresh = Slave(fmus[kind, version], name="fresh", unzip_dir=s.dir).instantiate()   # only instantiated
    fresh.set_state(fresh.deserialize(blob))
    if version == 3:
        assert fresh.get(["time"]) == [N * H]       # the time came with the state
    assert run(fresh, kind, N) == a
    fresh.free()
    s.free()


def test_a_state_carries_the_parameters_and_the_plant_rebuilds_its_model(fmus):
    """A planar-root state set into a boom-root instance: the instance rebuilds the planar model and goes on as the
    instance the state came from; a tunable parameter changed after the save comes back too."""
    planar = Slave(fmus["plant", 2]).start({"root": 1})
    run(planar, "plant", 0)
    planar.set({"speed_rad_s": 4.0})
    state = planar.get_state()
    a = run(planar, "plant", N)
    boom = Slave(fmus["plant", 2], name="boom", unzip_dir=planar.dir).start()
    boom.set({"speed_rad_s": 2.0})
    boom.set_state(boom.deserialize(planar.serialize(state)))
    assert boom.get(["root", "speed_rad_s"]) == [1, 4.0]
    assert run(boom, "plant", N) == a
    boom.free()
    planar.free()


# --- our own master in C, in another process ------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _master(version: int, out_dir: str) -> Path:
    """tests/fmu_master.c compiled for one FMI version against fmpy's official headers."""
    from fmu.build import fmi_include_dir

    exe = Path(out_dir) / f"fmu_master{version}"
    cmd = [os.environ.get("CC", "gcc"), "-std=c11", "-D_DEFAULT_SOURCE", "-O1", "-g", "-Wall", "-Wextra", "-Werror",
           "-Wno-unused-parameter", f"-DFMI={version}", f"-I{fmi_include_dir()}", "-o", str(exe),
           str(Path(__file__).with_name("fmu_master.c")), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


def _master_args(s: Slave, kind: str, tmp: Path) -> tuple[list[str], list[str]]:
    """Binary, token, resources, step, N, input and output value references, schedule file: for fmu_master."""
    ins = [f"{x}_pulse_us" for x in SERVOS] if kind == "plant" else []
    outs = [n for n, v in s.vars.items() if v.causality == "output" and v.type in ("Real", "Float64")]
    rows = b"".join(struct.pack(f"{len(ins)}d", *(schedule(kind, k)[n] for n in ins)) for k in range(2 * N))
    (tmp / "schedule.bin").write_bytes(rows)
    so = next(Path(s.dir, "binaries").rglob(f"{s.md.coSimulation.modelIdentifier}.so"))
    vrs = lambda names: ",".join(str(s.vars[n].valueReference) for n in names) or "-"  # noqa: E731
    return [str(so), s.md.guid, str(Path(s.dir, "resources")) + "/", repr(H), str(N), vrs(ins), vrs(outs),
            str(tmp / "schedule.bin")], outs


def _runs(stdout: str) -> dict[str, list[list[float]]]:
    out: dict[str, list[list[float]]] = {}
    for line in stdout.splitlines():
        label, *rest = line.split()
        if label in "ABCD" and len(label) == 1:
            out.setdefault(label, []).append([float.fromhex(x) for x in rest[1:]])
    return out


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_our_c_master_in_another_process_agrees_with_fmpy_and_continues_its_state(fmus, kind, version, tmp_path):
    s = Slave(fmus[kind, version]).start()
    run(s, kind, 0)
    (tmp_path / "state.bin").write_bytes(s.serialize(s.get_state()))
    args, outs = _master_args(s, kind, tmp_path)
    fmpy_a = [[row[i] for i, n in enumerate(_output_names(s)) if n in outs] for row in run(s, kind, N)]
    s.free()
    proc = subprocess.run([str(_master(version, str(tmp_path))), *args, str(tmp_path / "state.bin")],
                          capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "equal AB 1" in proc.stdout and "equal AC 1" in proc.stdout
    got = _runs(proc.stdout)
    assert got["A"] == fmpy_a            # the same FMU and inputs in another importer: the same numbers
    assert got["D"] == fmpy_a            # fmpy's serialized state, restored by the C master in another process


def _output_names(s: Slave) -> list[str]:
    return [n for n, v in s.vars.items() if v.causality == "output"]


VALGRIND_SUPPRESSIONS = """{
   ld.so reads past the end of an rpath string ($ORIGIN) with a word-sized strncmp (not the FMU's)
   Memcheck:Addr8
   fun:strncmp
   fun:is_dst
}
"""


@pytest.mark.parametrize("kind", ["cpg", "plant"])
def test_valgrind_finds_no_error_in_a_state_round_trip(fmus, kind, tmp_path):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    s = Slave(fmus[kind, 2])
    args, _ = _master_args(s, kind, tmp_path)
    (tmp_path / "ld.supp").write_text(VALGRIND_SUPPRESSIONS)
    proc = subprocess.run(["valgrind", "-q", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=definite",
                           f"--suppressions={tmp_path / 'ld.supp'}", str(_master(2, str(tmp_path))), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "equal AB 1" in proc.stdout and "equal AC 1" in proc.stdout


# --- bad states, in a child process ---------------------------------------------------------------------------------

def _bad_state_cases(paths: dict[str, str]) -> dict:
    """Run in the child: every bad state against one instance; {case: [status, last error message]}."""
    import ctypes

    s = Slave(Path(paths["fmu"])).start()
    run(s, paths["kind"], 0, 5)
    good = s.serialize(s.get_state())
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x40
    blobs = {"flipped": bytes(flipped), "truncated": good[:-1], "padded": good + b"\0", "empty": b"",
             "garbage": bytes(range(256)) * 16, "header only": good[:176]}
    for name in ("other_fmu", "other_version", "other_build"):
        if paths.get(name):
            blobs[name] = Path(paths[name]).read_bytes()
    out = {}
    for case, blob in blobs.items():
        status = fails(s.deserialize, blob)
        out[case] = [status, (s.errors() or [""])[-1]]
    foreign = ctypes.create_string_buffer(256)
    null, cases = ctypes.c_void_p(), {}
    cases["set NULL"] = lambda: s.raw("SetFMUstate" if s.version == 2 else "SetFMUState")(s.fmu.component, null)
    cases["set foreign"] = lambda: s.raw("SetFMUstate" if s.version == 2 else "SetFMUState")(
        s.fmu.component, ctypes.cast(foreign, ctypes.c_void_p))
    state = s.get_state()
    size = ctypes.c_size_t(0)
    cases["size of foreign"] = lambda: s.raw("SerializedFMUstateSize" if s.version == 2 else "SerializedFMUStateSize")(
        s.fmu.component, ctypes.cast(foreign, ctypes.c_void_p), ctypes.byref(size))
    small = ((ctypes.c_char if s.version == 2 else ctypes.c_ubyte) * 8)()
    cases["serialize too small"] = lambda: s.raw("SerializeFMUstate" if s.version == 2 else "SerializeFMUState")(
        s.fmu.component, state, small, 8)
    for case, call in cases.items():
        out[case] = [fails(call), (s.errors() or [""])[-1]]
    s.set_state(state)                              # after all that, a good state still works
    run(s, paths["kind"], 5, 5)
    out["still usable"] = [0, ""]
    s.free()
    return out


@functools.lru_cache(maxsize=None)
def _other_build_cpg(out_dir: str) -> Path:
    """SpikingCPG.fmu from a changed parameter file: the same model, another build (another token)."""
    import dataclasses

    from controller.spiking.params import bundled_params_path, load_params, save_params
    from fmu.cpg.build import build_cpg_fmu

    p = load_params(bundled_params_path())
    f = Path(out_dir) / "p.json"
    save_params(dataclasses.replace(p, genes=p.genes * 1.0001), f)
    return build_cpg_fmu(f, 2, Path(out_dir))


def _state_of(path: Path, kind: str, out: Path) -> str:
    s = Slave(path).start()
    run(s, kind, 0, 2)
    out.write_bytes(s.serialize(s.get_state()))
    s.free()
    return str(out)


EXPECTED = {"flipped": "checksum", "truncated": "truncated", "padded": "padded", "empty": "too few",
            "garbage": "bad tag", "header only": "truncated", "other_fmu": "a state of FMU",
            "other_version": "another build or version", "other_build": "another build or version",
            "set NULL": "not an FMU state", "set foreign": "not an FMU state", "size of foreign": "not an FMU state",
            "serialize too small": "serializes to"}


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_bad_states_are_refused_with_a_reason_never_a_crash(fmus, kind, version, tmp_path):
    other = "plant" if kind == "cpg" else "cpg"
    paths = {"fmu": str(fmus[kind, version]), "kind": kind,
             "other_fmu": _state_of(fmus[other, version], other, tmp_path / "other_fmu.bin"),
             "other_version": _state_of(fmus[kind, 5 - version], kind, tmp_path / "other_version.bin")}
    if kind == "cpg" and version == 2:
        paths["other_build"] = _state_of(_other_build_cpg(str(tmp_path)), "cpg", tmp_path / "other_build.bin")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), str(Path(__file__).parents[1])]))
    proc = subprocess.run([sys.executable, __file__, json.dumps(paths)], capture_output=True, text=True,
                          timeout=CHILD_TIMEOUT_S, env=env)
    assert proc.returncode == 0, f"child exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got.pop("still usable") == [0, ""]
    for case, (status, message) in got.items():
        assert status == 3, (case, status, message)
        assert EXPECTED[case] in message, (case, message)


if __name__ == "__main__":
    print(json.dumps(_bad_state_cases(json.loads(sys.argv[1]))), flush=True)
