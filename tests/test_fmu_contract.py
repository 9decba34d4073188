"""What a co-simulation master may rely on, for both FMUs and both FMI versions: every declared range and start value
is exactly what the FMU enforces and starts with, NaN and infinity are refused by every setter, a refused vector set
stores nothing, Dependencies are declared, every function of the FMI 2.0 / 3.0 headers is exported (model exchange
answering Error with a reason), a step longer than max_step_s is refused at once (1e3 s and 1e16 s), and the C
compiles without a warning under -Wall -Wextra.
"""
from __future__ import annotations

import ctypes
import math
import re
import time
from pathlib import Path

import pytest
from fmu_slave import Slave, fails

pytestmark = pytest.mark.integration   # FMU builds: `pytest -m "not integration"` skips them

KINDS = [("cpg", 2), ("cpg", 3), ("plant", 2), ("plant", 3)]
IDS = [f"{k}-fmi{v}" for k, v in KINDS]
INT32 = (-2**31, 2**31 - 1)


@pytest.fixture(scope="module")
def fmus(cpg_fmus, plant_fmu_builder) -> dict:
    return {**{("cpg", v): cpg_fmus[v] for v in (2, 3)}, **{("plant", v): plant_fmu_builder(v) for v in (2, 3)}}


def _settable(s: Slave):
    return [v for v in s.vars.values() if v.causality in ("input", "parameter")]


def _outside(v) -> list:
    """Values just outside v's declared range (and NaN/inf for Reals)."""
    real = v.type in ("Real", "Float64")
    out = [float("nan"), float("inf"), -float("inf")] if real else []
    if v.min is not None:
        lo = float(v.min)
        out.append(math.nextafter(lo, -math.inf) if real else int(lo) - 1)
    if v.max is not None:
        hi = float(v.max)
        out.append(math.nextafter(hi, math.inf) if real else int(hi) + 1)
    return [x for x in out if real or INT32[0] <= x <= INT32[1]]


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_declared_ranges_are_exactly_what_the_setters_enforce(fmus, kind, version):
    s = Slave(fmus[kind, version]).instantiate()
    checked = 0
    for v in _settable(s):
        if v.type == "Boolean":
            continue
        cast = float if v.type in ("Real", "Float64") else int
        for bound in (v.min, v.max):
            if bound is not None:
                s.set({v.name: cast(bound)})         # the bounds themselves are accepted
        for bad in _outside(v):
            assert fails(s.set, {v.name: cast(bad)}) == 3, (v.name, bad)
            assert v.name in s.errors()[-1], (v.name, s.errors()[-1])
            checked += 1
        s.set({v.name: cast(v.start)})
    assert checked > 50
    s.free()


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_every_input_and_parameter_declares_its_range_and_starts_where_declared(fmus, kind, version):
    s = Slave(fmus[kind, version]).instantiate()
    s.enter_init()
    for v in _settable(s):
        start = {"true": True, "false": False}.get(v.start, v.start) if v.type == "Boolean" else float(v.start)
        assert s.get([v.name]) == [start], v.name
        if v.type != "Boolean" and v.name != "command_seq":   # command_seq: a counter, any Integer
            assert v.min is not None and v.max is not None, v.name
    s.free()


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_a_vector_set_with_one_bad_element_stores_nothing(fmus, kind, version):
    s = Slave(fmus[kind, version]).instantiate()
    reals = [v for v in _settable(s) if v.type in ("Real", "Float64") and v.max is not None]
    good, bad = reals[0], reals[1]
    new = float(good.max)
    assert new != float(good.start)
    assert fails(s.set, {good.name: new, bad.name: float("nan")}) == 3
    assert "nothing of the 2 values was stored" in s.errors()[-1]
    s.enter_init()
    assert s.get([good.name, bad.name]) == [float(good.start), float(bad.start)]
    s.free()


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_outputs_declare_their_dependencies(fmus, kind, version):
    s = Slave(fmus[kind, version])
    deps = {u.variable.name: u.dependencies for u in s.md.outputs}
    assert deps and all(d is not None for d in deps.values())   # declared: masters need not assume all inputs
    if kind == "plant":
        assert {v.name for v in deps.pop("inputs_rejected")} == {n for n, v in s.vars.items()
                                                                 if n.endswith("_pulse_us") or n == "force_safe"}
    assert all(d == [] for d in deps.values())                  # no direct feedthrough: outputs follow the state


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_steps_longer_than_max_step_are_refused_at_once(fmus, kind, version):
    s = Slave(fmus[kind, version]).start()
    for h in (1e3, 1e16):
        t0 = time.perf_counter()
        assert fails(s.step, 0.0, h) == 3
        assert time.perf_counter() - t0 < 1.0
        assert "max_step_s" in s.errors()[-1]
    for t, h in ((0.0, math.nan), (0.0, math.inf), (math.nan, 0.02), (math.inf, 0.02), (0.0, -math.inf)):
        assert fails(s.step, t, h) == 3, (t, h)     # NaN and infinity: refused with a reason, as any bad step
        assert "communication" in s.errors()[-1].lower(), s.errors()[-1]
    s.set({"max_step_s": 0.05})                                  # tunable: between steps
    assert fails(s.step, 0.0, 0.1) == 3
    s.step(0.0, 0.04)
    s.set({"max_step_s": 3600.0})
    assert fails(s.step, 0.04, 1e16) == 3
    s.free()


def test_a_step_count_past_2_53_is_refused(fmus):
    """The tiniest physics step the plant accepts makes any step more physics steps than it counts exactly."""
    s = Slave(fmus["plant", 3]).instantiate()
    s.set({"physics_dt_s": float(s.vars["physics_dt_s"].min)})
    s.enter_init()
    s.fmu.exitInitializationMode()
    assert fails(s.step, 0.0, 1.0) == 3 and "2^53" in s.errors()[-1]
    s.free()


def _header_functions(version: int) -> list[str]:
    from fmu.build import fmi_include_dir

    text = (fmi_include_dir() / f"fmi{version}Functions.h").read_text()
    return re.findall(rf"#define\s+(fmi{version}\w+)\s+fmi{version}FullName\(", text)


@pytest.mark.parametrize("kind,version", KINDS, ids=IDS)
def test_the_binary_exports_every_function_of_the_fmi_headers(fmus, kind, version):
    """A strict loader (one that resolves every symbol, as fmuloader does) finds them all."""
    s = Slave(fmus[kind, version])
    names = _header_functions(version)
    assert len(names) == (44 if version == 2 else 75)
    lib = ctypes.CDLL(str(next(Path(s.dir, "binaries").rglob(f"{s.md.coSimulation.modelIdentifier}.so"))))
    missing = [n for n in names if not hasattr(lib, n)]
    assert not missing


@pytest.mark.parametrize("kind", ["cpg", "plant"])
def test_fmi2_model_exchange_functions_answer_error_with_a_reason(fmus, kind):
    s = Slave(fmus[kind, 2]).start()
    lib = ctypes.CDLL(str(next(Path(s.dir, "binaries").rglob(f"{s.md.coSimulation.modelIdentifier}.so"))))
    lib.fmi2SetTime.argtypes, lib.fmi2SetTime.restype = [ctypes.c_void_p, ctypes.c_double], ctypes.c_int
    lib.fmi2EnterEventMode.argtypes, lib.fmi2EnterEventMode.restype = [ctypes.c_void_p], ctypes.c_int
    assert lib.fmi2SetTime(s.fmu.component, 0.0) == 3
    assert "model exchange" in s.errors()[-1]
    assert lib.fmi2EnterEventMode(s.fmu.component) == 3
    s.step(0.0, 0.02)                                            # still fine
    s.free()


def test_the_c_sources_compile_without_a_warning(tmp_path, monkeypatch):
    """-Wall -Wextra (the builder's flags, unused parameters aside: the FMI signatures have them)."""
    import fmu.build
    from fmu.cpg.build import build_cpg_fmu
    from fmu.plant.build import build_plant_fmu

    warnings = []
    compile_shared = fmu.build.compile_shared
    monkeypatch.setattr(fmu.build, "compile_shared", lambda *a, **k: warnings.append(compile_shared(*a, **k)))
    for v in (2, 3):
        build_plant_fmu(tmp_path / f"p{v}", v)
        build_cpg_fmu(None, v, tmp_path / f"c{v}")
    assert warnings == [""] * 4
