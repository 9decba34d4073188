"""One FMU instance through fmpy's FMI 2.0 / 3.0 wrappers with the same calls for both versions, variables by name,
the FMU's log messages captured and the FMU state: the master the FMU test modules share."""
from __future__ import annotations

import ctypes
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

_GET = {2: {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean"},
        3: {"Float64": "getFloat64", "Int32": "getInt32", "Boolean": "getBoolean"}}
_SET = {v: {t: n.replace("get", "set", 1) for t, n in m.items()} for v, m in _GET.items()}


class Slave:
    """An instance of the FMU at `path` (unzipped into unzip_dir, once per directory)."""

    def __init__(self, path: Path, name: str = "x", guid: str | None = None, unzip_dir: str | None = None):
        self.md = read_model_description(str(path))
        self.version = 2 if self.md.fmiVersion.startswith("2") else 3
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.dir = unzip_dir or extract(str(path))
        if not (Path(self.dir) / "modelDescription.xml").is_file():
            extract(str(path), unzipdir=self.dir)
        kw = dict(guid=guid or self.md.guid, unzipDirectory=self.dir,
                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.version == 2:
            from fmpy import fmi2
            from fmpy.logging import addLoggerProxy

            self.fmu = fmi2.FMU2Slave(**kw)
            cb = fmi2.fmi2CallbackFunctions()
            cb.logger = fmi2.fmi2CallbackLoggerTYPE(lambda env, n, st, cat, msg: self._log(st, msg))
            cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
            cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
            addLoggerProxy(ctypes.byref(cb))   # formats the FMU's printf-style message in C
            self._cb = cb
        else:
            from fmpy import fmi3

            self.fmu = fmi3.FMU3Slave(**kw)
            self._cb = lambda env, st, cat, msg: self._log(st, msg)

    def _log(self, status, message) -> None:
        self.log.append((int(status), (message or b"").decode(errors="replace")))

    def errors(self) -> list[str]:
        return [m for s, m in self.log if s >= 3]

    # --- life cycle ---------------------------------------------------------------------------------------------

    def instantiate(self) -> "Slave":
        if self.version == 2:
            self.fmu.instantiate(callbacks=self._cb)
        else:
            self.fmu.instantiate(logMessage=self._cb)
        return self

    def enter_init(self, start_s: float = 0.0) -> None:
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_s)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_s)

    def start(self, values: dict | None = None, start_s: float = 0.0) -> "Slave":
        """Instantiate, set `values` (name -> value), initialize."""
        self.instantiate()
        self.set(values or {})
        self.enter_init(start_s)
        self.fmu.exitInitializationMode()
        return self

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)

    def free(self) -> None:
        self.fmu.freeInstance()

    # --- variables ----------------------------------------------------------------------------------------------

    def get(self, names) -> list:
        """Values of `names` (any types, one call per name)."""
        out = []
        for n in names:
            v = self.vars[n]
            out.append(getattr(self.fmu, _GET[self.version][v.type])([v.valueReference])[0])
        return out

    def set(self, values: dict) -> None:
        """Set name -> value, one vector call per type (in the dict's order)."""
        by_type: dict[str, tuple[list, list]] = {}
        for n, x in values.items():
            v = self.vars[n]
            vrs, xs = by_type.setdefault(v.type, ([], []))
            vrs.append(v.valueReference)
            xs.append(x)
        for t, (vrs, xs) in by_type.items():
            getattr(self.fmu, _SET[self.version][t])(vrs, xs)

    def outputs(self) -> list:
        """Every output, in modelDescription order."""
        return self.get([n for n, v in self.vars.items() if v.causality == "output"])

    # --- FMU state ----------------------------------------------------------------------------------------------

    def get_state(self):
        return self.fmu.getFMUstate() if self.version == 2 else self.fmu.getFMUState()

    def set_state(self, state) -> None:
        (self.fmu.setFMUstate if self.version == 2 else self.fmu.setFMUState)(state)

    def free_state(self, state) -> None:
        (self.fmu.freeFMUstate if self.version == 2 else self.fmu.freeFMUState)(state)

    def serialize(self, state) -> bytes:
        return (self.fmu.serializeFMUstate if self.version == 2 else self.fmu.serializeFMUState)(state)

    def deserialize(self, data: bytes):
        return (self.fmu.deSerializeFMUstate if self.version == 2 else self.fmu.deserializeFMUState)(data)

    def raw(self, fn: str):
        """The FMI function `fn` with the version's prefix (fmi2/fmi3), as fmpy loaded it (status-checked)."""
        return getattr(self.fmu, f"fmi{self.version}{fn}")


def fails(call, *args) -> int:
    """The FMI status of a call fmpy refused (it raises for a status > warning); AssertionError if it passed."""
    try:
        call(*args)
    except FMICallException as e:
        return e.status
    raise AssertionError(f"{getattr(call, '__name__', call)}{args!r} did not fail")
