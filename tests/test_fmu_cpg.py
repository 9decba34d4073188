"""SpikingCPG.fmu (fmu/cpg) through fmpy, FMI 2.0 and 3.0 co-simulation: the build and its start values, fmpy
validation, bad step sizes and out-of-order calls answered with an error and a logged reason, independent
instances, reset, no memory growth, NULL and foreign instance pointers. The FMU against the Python controller it
re-implements: tests/parity/test_cpg_core_vs_controller.py.
"""
from __future__ import annotations

import ctypes
import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

from common.config import ServoCalibration
from controller.spiking.params import bundled_params_path, load_params, save_params
from fmu.build import validate
from fmu.cpg.build import build_cpg_fmu

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them


class Log:
    """Collects the FMU's log messages (status, text)."""

    def __init__(self):
        self.messages: list[tuple[int, str]] = []

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= 3]


class Slave:
    """One FMU instance through fmpy with a message-collecting logger; the same calls for FMI 2 and 3."""

    def __init__(self, path, name="cpg", guid=None, unzip_dir=None):
        self.md = read_model_description(str(path))
        self.version = 2 if self.md.fmiVersion.startswith("2") else 3
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = Log()
        self._dir = unzip_dir or extract(str(path))
        kw = dict(guid=guid or self.md.guid, unzipDirectory=self._dir, modelIdentifier="SpikingCPG",
                  instanceName=name)
        if self.version == 2:
            self.fmu = FMU2Slave(**kw)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(ctypes.CDLL(None).calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(ctypes.CDLL(None).free)
            from fmpy.fmi2 import addLoggerProxy
            addLoggerProxy(ctypes.byref(cb))
            self._cb = cb
            self.fmu.instantiate(callbacks=cb)
        else:
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate(logMessage=self._log3)

    def _log2(self, env, name, status, category, message):
        self.log.messages.append((status, message.decode()))

    def _log3(self, env, status, category, message):
        self.log.messages.append((status, message.decode()))

    def init(self, start_s=0.0):
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_s)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_s)

    def exit_init(self):
        self.fmu.exitInitializationMode()

    def start(self, **params):
        self.init()
        self.set_real(params)
        self.exit_init()

    def set_real(self, values: dict):
        if values:
            f = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
            f([self.vr[k] for k in values], list(values.values()))

    def real(self, names):
        f = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return np.array(f([self.vr[n] for n in names]))

    def int(self, names):
        f = self.fmu.getInteger if self.version == 2 else self.fmu.getInt32
        return np.array(f([self.vr[n] for n in names]))

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def free(self):
        self.fmu.freeInstance()


def test_build_takes_start_values_from_the_parameter_file(tmp_path):
    params = load_params(bundled_params_path())
    genes = params.genes.copy()
    genes[params.network.gene("osc.v_thresh")] = 2.75
    f = tmp_path / "p.json"
    save_params(dataclasses.replace(params, genes=genes, dt_s=5e-4), f)
    fmu = build_cpg_fmu(f, 2, tmp_path / "out")
    md = read_model_description(str(fmu))
    start = {v.name: v.start for v in md.modelVariables}
    assert float(start["osc.v_thresh"]) == 2.75
    assert float(start["dt_s"]) == 5e-4
    with zipfile.ZipFile(fmu) as z:
        shipped = json.loads(z.read("resources/params.json"))
    assert shipped["genes"]["osc.v_thresh"] == 2.75
    s = Slave(fmu)
    s.start()
    s.step(0.0, 5e-4)                    # one internal step
    with pytest.raises(FMICallException):
        s.step(5e-4, 1e-3 + 1e-4)        # 2.2 internal steps
    s.free()


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_validate_reports_no_problems(cpg_fmus, version):
    assert validate(cpg_fmus[version]) == []


@pytest.mark.parametrize("version", [2, 3])
def test_bad_step_size_is_an_error_with_a_logged_reason(cpg_fmus, version):
    s = Slave(cpg_fmus[version])
    s.start()
    s.step(0.0, 0.02)
    for bad in (0.0015, 0.0, -0.001, float("nan")):
        with pytest.raises(Exception, match="status 3"):
            s.step(0.02, bad)
        assert "doStep" in s.log.errors()[-1] and "communicationStepSize" in s.log.errors()[-1]
    assert "not a whole multiple of the internal step dt_s" in s.log.errors()[0]
    s.step(0.02, 0.001)                    # still usable after a refused step
    with pytest.raises(Exception, match="status 3"):
        s.step(0.5, 0.001)                 # time jump
    assert "currentCommunicationPoint" in s.log.errors()[-1]
    s.free()


@pytest.mark.parametrize("version", [2, 3])
def test_calls_out_of_order_and_bad_values_are_errors_with_messages(cpg_fmus, version):
    s = Slave(cpg_fmus[version])
    with pytest.raises(FMICallException):
        s.step(0.0, 0.001)                 # before initialisation
    assert "not allowed in state instantiated" in s.log.errors()[-1]
    s.init()
    with pytest.raises(FMICallException):
        s.set_real({"osc.tau": float("nan")})
    assert "'osc.tau'" in s.log.errors()[-1] and "finite" in s.log.errors()[-1]
    with pytest.raises(FMICallException):
        s.set_real({"servo.left_hip.pulse_us": 1500.0})   # an output
    with pytest.raises(FMICallException):  # outside its declared range: refused at the set, nothing stored
        s.set_real({"servo.right_knee.min_us": 2400.0, "dt_s": 0.02})
    errs = " | ".join(s.log.errors())
    assert "'dt_s' = 0.02" in errs and "[2.2250738585072014e-308, 0.01]" in errs and "nothing" in errs
    assert s.real(["servo.right_knee.min_us", "dt_s"]).tolist() == [700.0, 0.001]
    s.set_real({"servo.right_knee.min_us": 2400.0})   # in its range, but above max_us: refused at the exit
    with pytest.raises(FMICallException):
        s.exit_init()
    assert "servo.right_knee.min_us" in s.log.errors()[-1]
    s.set_real({"servo.right_knee.min_us": 700.0})
    s.exit_init()                          # fixed, it initialises
    with pytest.raises(FMICallException):
        s.set_real({"osc.a": 10.0})        # fixed parameter after initialisation
    assert "fixed" in s.log.errors()[-1]
    s.step(0.0, 0.001)
    s.free()


@pytest.mark.parametrize("version", [2, 3])
def test_wrong_token_refused_with_message(cpg_fmus, version):
    with pytest.raises(Exception, match="nstantiate"):
        Slave(cpg_fmus[version], guid="{00000000-0000-0000-0000-000000000000}")


def test_two_instances_do_not_share_state_and_reset_restarts(cpg_fmus):
    params = load_params(bundled_params_path())
    a = Slave(cpg_fmus[2], "a")
    b = Slave(cpg_fmus[2], "b", unzip_dir=a._dir)     # the same shared object, loaded once
    a.start()
    b.start(**{"osc.a": 900.0})
    names = [f"neuron.{n}.spike_count" for n in params.topology.neurons[:2]]
    for k in range(1000):
        a.step(k * 1e-3, 1e-3)
        if k < 500:
            b.step(k * 1e-3, 1e-3)
    ca, cb = a.int(names), b.int(names)
    assert not np.array_equal(ca, cb)
    a.fmu.reset()
    a.start()
    for k in range(1000):
        a.step(k * 1e-3, 1e-3)
    assert np.array_equal(a.int(names), ca)  # reset + same parameters: the same run again
    a.free()
    b.free()


def _rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4


def _fmi2_lib(path):
    """The FMU's shared object loaded once through ctypes, with the FMI 2 prototypes this file calls."""
    so = next(Path(extract(str(path))).rglob("*.so"))
    lib = ctypes.CDLL(str(so))
    P, D, Int, Z = ctypes.c_void_p, ctypes.c_double, ctypes.c_int, ctypes.c_size_t
    protos = {"fmi2Instantiate": (P, [ctypes.c_char_p, Int, ctypes.c_char_p, ctypes.c_char_p, P, Int, Int]),
              "fmi2SetupExperiment": (Int, [P, Int, D, D, Int, D]), "fmi2EnterInitializationMode": (Int, [P]),
              "fmi2ExitInitializationMode": (Int, [P]), "fmi2DoStep": (Int, [P, D, D, Int]), "fmi2Reset": (Int, [P]),
              "fmi2Terminate": (Int, [P]), "fmi2FreeInstance": (None, [P]), "fmi2GetReal": (Int, [P, P, Z, P])}
    for name, (res, args) in protos.items():
        getattr(lib, name).restype = res
        getattr(lib, name).argtypes = args
    return lib


def test_repeated_instantiate_reset_free_does_not_leak(cpg_fmus):
    """500 cycles of instantiate / initialise / step / reset / initialise / step / free, called directly
    (one loaded library, no Python objects per cycle): the resident set stays put (an instance is ~7 kB,
    so leaking one per cycle would add > 3 MB)."""
    lib = _fmi2_lib(cpg_fmus[2])
    guid = read_model_description(str(cpg_fmus[2])).guid.encode()
    log = Log()
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: log.messages.append((status, msg)))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(ctypes.CDLL(None).calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(ctypes.CDLL(None).free)

    def cycle():
        c = lib.fmi2Instantiate(b"leak", 1, guid, b"", ctypes.addressof(cb), 0, 0)
        assert c
        for _ in range(2):
            assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
            assert lib.fmi2EnterInitializationMode(c) == 0
            assert lib.fmi2ExitInitializationMode(c) == 0
            assert lib.fmi2DoStep(c, 0.0, 0.02, 1) == 0
            assert lib.fmi2Terminate(c) == 0
            assert lib.fmi2Reset(c) == 0
        lib.fmi2FreeInstance(c)

    for _ in range(20):
        cycle()
    before = _rss_kb()
    for _ in range(500):
        cycle()
    grown_kb = _rss_kb() - before
    print(f"RSS growth over 500 cycles: {grown_kb} kB")
    assert grown_kb < 512
    assert not log.messages


def test_null_and_foreign_instance_pointers_are_refused_without_crash(cpg_fmus):
    from fmu.build import unresolved_libraries

    assert unresolved_libraries(cpg_fmus[2]) == []    # needs nothing beyond the C runtime
    lib = _fmi2_lib(cpg_fmus[2])
    foreign = ctypes.create_string_buffer(256)           # not an instance of ours
    for ptr in (None, ctypes.addressof(foreign)):
        assert lib.fmi2DoStep(ptr, 0.0, 0.001, 0) == 3
        assert lib.fmi2GetReal(ptr, None, 0, None) == 3
        lib.fmi2FreeInstance(ptr)                        # ignored
    assert lib.fmi2Instantiate(b"x", 1, b"{guid}", b"", None, 0, 0) is None   # no callbacks: refused


def test_build_takes_calibrations_and_ignores_undriven_servos(tmp_path):
    cals = [ServoCalibration(name="left_knee", centre_us=1550.0, sign=-1),
            ServoCalibration(name="left_ankle", centre_us=1600.0)]           # no joint drives the ankle
    fmu = build_cpg_fmu(None, 3, tmp_path, calibrations=cals)
    start = {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}
    assert float(start["servo.left_knee.centre_us"]) == 1550.0 and start["servo.left_knee.reversed"] == "true"
    assert float(start["servo.right_knee.centre_us"]) == 1500.0            # default calibration
    assert not any("ankle" in n for n in start)


@pytest.mark.parametrize("version", [2, 3])
def test_lead_s_runs_the_network_ahead_of_the_fmu_time(cpg_fmus, version):
    """The outputs at t with lead_s = 20 ms are those at t + 20 ms without; a lead that is no multiple of dt_s is
    refused at exitInitializationMode."""
    names = ["servo.left_hip.pulse_us", "servo.right_knee.pulse_us", "joint.left_knee.angle_rad"]
    plain, ahead = Slave(cpg_fmus[version], "plain"), Slave(cpg_fmus[version], "ahead")
    plain.start()
    ahead.start(lead_s=0.02)
    plain.step(0.0, 0.02)
    for k in range(50):
        plain.step(0.02 * (k + 1), 0.02)
        ahead.step(0.02 * k, 0.02)
        assert np.array_equal(plain.real(names), ahead.real(names)), k
    plain.free()
    ahead.free()
    s = Slave(cpg_fmus[version])
    s.init()
    s.set_real({"lead_s": 0.0015})
    with pytest.raises(FMICallException):
        s.exit_init()
    assert "'lead_s' = 0.0015 must be a whole multiple of dt_s" in s.log.errors()[-1]
    s.free()
