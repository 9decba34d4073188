"""Generic FMU builder: modelDescription.xml + gcc shared object + resources -> a zipped co-simulation .fmu.

One call builds one FMU for one FMI version (2.0 or 3.0 co-simulation) from C sources on this machine:

    build_fmu(model_name, sources, variables, fmi_version, out_dir, resources=..., libraries=..., ...) -> Path

What it does, and why:
- writes modelDescription.xml from `Variable`s (unit definitions, ModelStructure outputs and initial unknowns are
  derived, so the description stays consistent with the variables; fmpy.validate checks it);
- compiles the sources with the system gcc against the official FMI headers that fmpy installs (fmpy/c-code,
  2-clause BSD, Modelica Association), into binaries/linux64/<model>.so (FMI 2) or binaries/x86_64-linux/<model>.so
  (FMI 3), rpath $ORIGIN, so shared `libraries` copied beside it are found on a machine without this repo or Python;
- passes the model's identity to C as macros: FMU_MODEL_IDENTIFIER, FMU_INSTANTIATION_TOKEN (the FMI 2 guid / FMI 3
  instantiationToken, which the C side must compare at instantiate), FMU_FMI_VERSION (2 or 3);
- copies `resources` into resources/ and zips the tree (sorted entries, fixed timestamps: the same inputs give the
  same archive).

A model's C sources implement the model interface (fmu/include/model.h); `fmi_layer_sources` gives the shared FMI 2.0
or 3.0 layer (fmu/src/) they are compiled with, and FMI_LAYER_INCLUDE its include directory.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Literal, Sequence
from xml.sax.saxutils import quoteattr

from common import cbuild
from common.cbuild import BuildError  # noqa: F401  (re-exported: the builder's errors)

Causality = Literal["input", "output", "parameter", "local", "independent"]
Variability = Literal["constant", "fixed", "tunable", "discrete", "continuous"]
VarType = Literal["Real", "Float64", "Integer", "Int32", "Boolean"]

PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}
FMI_LAYER_INCLUDE = Path(__file__).resolve().parent / "include"
_FMI_LAYER_SRC = Path(__file__).resolve().parent / "src"
_TYPE_FMI = {  # canonical name -> (FMI 2 element, FMI 3 element)
    "Real": ("Real", "Float64"), "Float64": ("Real", "Float64"),
    "Integer": ("Integer", "Int32"), "Int32": ("Integer", "Int32"),
    "Boolean": ("Boolean", "Boolean"),
}
# Known units as SI base-unit exponents and factor (FMI <BaseUnit>); any other unit is declared without a BaseUnit.
_BASE_UNITS: dict[str, dict[str, float]] = {
    "s": {"s": 1}, "m": {"m": 1}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "m/s": {"m": 1, "s": -1},
    "us": {"s": 1, "factor": 1e-6}, "Hz": {"s": -1}, "deg": {"rad": 1, "factor": math.pi / 180.0},
    "us/deg": {"s": 1, "rad": -1, "factor": 1e-6 * 180.0 / math.pi}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
}


# The declared form of a "> 0" rule (FMI has no open bounds): min = the smallest positive normal double, which the
# C side enforces as `>= min`, so declaration and enforcement are the same closed range.
POSITIVE_MIN = sys.float_info.min
INT32_RANGE = (-2**31, 2**31 - 1)     # an Integer without a declared bound: any int32

# Log categories the FMUs built here use (FMI's recommended names for status messages).
DEFAULT_LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logEvents", "model built, resets and other events (debug logging)"),
    ("logStatusWarning", "calls that return a warning"),
    ("logStatusError", "calls that return an error, with the reason"),
)




@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable. `type` takes the FMI 2 or FMI 3 name (Real/Float64, Integer/Int32, Boolean).

    `initial` defaults by causality: parameter -> exact, output -> calculated (no start), local -> calculated;
    inputs and parameters need a start value. `value_reference` is what the C code switches on. `min`/`max` are the
    range the FMU enforces (a Real input or parameter without them is declared finite: see declared_range). `depends_on` (outputs): the names of the inputs the output depends on directly, written
    as its `dependencies` in ModelStructure (() = none); None leaves the attribute out (FMI: depends on all).
    """

    name: str
    value_reference: int
    causality: Causality
    variability: Variability
    type: VarType = "Real"
    start: float | int | bool | None = None
    unit: str | None = None
    description: str = ""
    initial: Literal["exact", "approx", "calculated"] | None = None
    min: float | int | None = None
    max: float | int | None = None
    depends_on: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.type not in _TYPE_FMI:
            raise BuildError(f"variable {self.name!r}: type {self.type!r}: allowed {sorted(_TYPE_FMI)}")
        if self.causality not in ("input", "output", "parameter", "local", "independent"):
            raise BuildError(f"variable {self.name!r}: causality {self.causality!r} not allowed")
        if self.variability not in ("constant", "fixed", "tunable", "discrete", "continuous"):
            raise BuildError(f"variable {self.name!r}: variability {self.variability!r} not allowed")
        if self.variability == "continuous" and self.type not in ("Real", "Float64"):
            raise BuildError(f"variable {self.name!r}: only Real/Float64 may be continuous")
        if self.causality in ("input", "parameter") and self.start is None:
            raise BuildError(f"variable {self.name!r}: an {self.causality} needs a start value")
        if self.effective_initial == "calculated" and self.start is not None:
            raise BuildError(f"variable {self.name!r}: initial 'calculated' must not have a start value")
        if self.depends_on is not None and self.causality != "output":
            raise BuildError(f"variable {self.name!r}: only outputs declare depends_on")
        if self.min is not None and self.max is not None and not self.min <= self.max:
            raise BuildError(f"variable {self.name!r}: min {self.min!r} > max {self.max!r}")
        if self.start is not None and self.type != "Boolean" and (
                (self.min is not None and self.start < self.min) or (self.max is not None and self.start > self.max)):
            raise BuildError(f"variable {self.name!r}: start {self.start!r} outside [min, max] = [{self.min}, {self.max}]")
        if not (0 <= int(self.value_reference) < 2**32):
            raise BuildError(f"variable {self.name!r}: value_reference {self.value_reference!r} must be in [0, 2^32)")

    @property
    def effective_initial(self) -> str | None:
        if self.causality in ("input", "independent"):
            return None
        if self.initial is not None:
            return self.initial
        return {"parameter": "exact", "output": "calculated", "local": "calculated"}[self.causality]


@dataclass(frozen=True)
class CoSimOptions:
    """Capability flags written to <CoSimulation>."""

    can_handle_variable_step: bool = True
    can_be_instantiated_only_once_per_process: bool = False
    can_get_and_set_state: bool = False
    can_serialize_state: bool = False


def limits_header(variables: Sequence[Variable], prefix: str) -> str:
    """C arrays indexed by value reference, generated from the same Variables as modelDescription.xml: the start
    value, the declared min and max (declared_range; an unbounded Integer: int32's) and the name of every input and
    parameter (other value references: empty name), as double for every type. The C side takes its start values and the ranges its
    setters enforce from here, so what an FMU declares and what it enforces are one table."""
    settable = [v for v in variables if v.causality in ("input", "parameter")]
    n = max((int(v.value_reference) for v in variables), default=0) + 1
    start, lo, hi, name = [0.0] * n, [0.0] * n, [0.0] * n, [""] * n
    for v in settable:
        k = int(v.value_reference)
        bounds = (0, 1) if v.type == "Boolean" else declared_range(v)
        lo[k], hi[k] = (float(b) if b is not None else float(d) for b, d in zip(bounds, INT32_RANGE))
        start[k], name[k] = float(v.start), v.name

    def arr(ctype: str, key: str, vals) -> str:
        body = ", ".join(json.dumps(x) if isinstance(x, str) else repr(float(x)) for x in vals)
        return f"static const {ctype} {prefix}_{key}[{n}] = {{{body}}};"

    return "\n".join([f"#define {prefix}_N {n}", arr("double", "START", start), arr("double", "MIN", lo),
                      arr("double", "MAX", hi), arr("char *const", "NAME", name)]) + "\n"


def fmi_include_dir() -> Path:
    """The official FMI 2.0 / 3.0 headers installed with fmpy (fmi2Functions.h, fmi3Functions.h, ...)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file() or not (d / "fmi3Functions.h").is_file():
        raise BuildError(f"FMI headers not found in {str(d)!r} (fmpy installs them; reinstall fmpy)")
    return d


def fmi_layer_sources(fmi_version: int) -> list[Path]:
    """The shared FMI layer's C sources for one FMI version: the entry points and the instance they share."""
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    return [_FMI_LAYER_SRC / "instance.c", _FMI_LAYER_SRC / f"fmi{fmi_version}Functions.c"]


def fmi_layer_headers() -> list[Path]:
    """The shared FMI layer's headers (the model interface among them), for `depends` and instantiation tokens."""
    return sorted(FMI_LAYER_INCLUDE.glob("*.h"))


def default_token(model_name: str, fmi_version: int, variables: Sequence[Variable], sources: Sequence[Path],
                  extra: Iterable[bytes] = ()) -> str:
    """A deterministic instantiation token: the same model, variables and sources give the same token."""
    h = hashlib.sha256(f"{model_name}|{fmi_version}".encode())
    for v in variables:
        h.update(repr(v).encode())
    for s in sources:
        h.update(Path(s).read_bytes())
    for e in extra:
        h.update(e)
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def _fmt(value: float | int | bool, vtype: str) -> str:
    if vtype == "Boolean":
        return "true" if value else "false"
    if vtype in ("Integer", "Int32"):
        return str(int(value))
    return repr(float(value))


def _unit_definitions(variables: Sequence[Variable]) -> list[str]:
    units = sorted({v.unit for v in variables if v.unit})
    if not units:
        return []
    lines = ["  <UnitDefinitions>"]
    for u in units:
        base = _BASE_UNITS.get(u)
        if base is None:
            lines.append(f"    <Unit name={quoteattr(u)}/>")
        else:
            attrs = " ".join(f'{k}="{_fmt(val, "Integer" if k != "factor" else "Real")}"' for k, val in base.items())
            lines += [f"    <Unit name={quoteattr(u)}>", f"      <BaseUnit {attrs}/>", "    </Unit>"]
    lines.append("  </UnitDefinitions>")
    return lines


def _common_attrs(v: Variable) -> str:
    a = f"name={quoteattr(v.name)} valueReference=\"{int(v.value_reference)}\""
    if v.description:
        a += f" description={quoteattr(v.description)}"
    a += f' causality="{v.causality}" variability="{v.variability}"'
    if v.effective_initial is not None:
        a += f' initial="{v.effective_initial}"'
    return a


def declared_range(v: Variable) -> tuple[float | int | None, float | int | None]:
    """(min, max) as declared: a Real input or parameter without a bound declares -DBL_MAX / DBL_MAX (finite),
    which is what the setters enforce (limits_header); other types: as given."""
    if v.type in ("Real", "Float64") and v.causality in ("input", "parameter"):
        return (-sys.float_info.max if v.min is None else v.min, sys.float_info.max if v.max is None else v.max)
    return v.min, v.max


def _type_attrs(v: Variable) -> str:
    a = ""
    lo, hi = declared_range(v)
    if v.type in ("Real", "Float64") and v.unit:
        a += f" unit={quoteattr(v.unit)}"
    if lo is not None and v.type != "Boolean":
        a += f' min="{_fmt(lo, v.type)}"'
    if hi is not None and v.type != "Boolean":
        a += f' max="{_fmt(hi, v.type)}"'
    if v.start is not None:
        a += f' start="{_fmt(v.start, v.type)}"'
    return a


def model_description_xml(model_name: str, token: str, variables: Sequence[Variable], fmi_version: int,
                          description: str = "", default_step_s: float | None = None,
                          default_stop_s: float | None = None, options: CoSimOptions = CoSimOptions(),
                          generation_tool: str = "redbot-hil fmu.build",
                          log_categories: Sequence[tuple[str, str]] = ()) -> str:
    """modelDescription.xml for a co-simulation FMU (FMI 2.0 or 3.0)."""
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise BuildError(f"variable names must be unique: {sorted({n for n in names if names.count(n) > 1})}")
    if fmi_version == 3:
        vrs = [("all", int(v.value_reference)) for v in variables]
    else:  # FMI 2: value references are unique per base type
        vrs = [(_TYPE_FMI[v.type][0], int(v.value_reference)) for v in variables]
    if len(set(vrs)) != len(vrs):
        raise BuildError("value references must be unique (per type in FMI 2, over all variables in FMI 3)")
    indep = [v for v in variables if v.causality == "independent"]
    if fmi_version == 3 and len(indep) != 1:
        raise BuildError("FMI 3 needs exactly one variable with causality 'independent' (time)")
    if fmi_version == 2 and indep:
        for v in indep:
            if v.start is not None:
                raise BuildError(f"variable {v.name!r}: an independent variable has no start")
    version = "2.0" if fmi_version == 2 else "3.0"
    token_attr = "guid" if fmi_version == 2 else "instantiationToken"
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="{version}" modelName={quoteattr(model_name)} {token_attr}={quoteattr(token)}'
           + (f" description={quoteattr(description)}" if description else "")
           + f' generationTool={quoteattr(generation_tool)} variableNamingConvention="structured"'
           + (' numberOfEventIndicators="0"' if fmi_version == 2 else "") + ">"]
    b = lambda x: "true" if x else "false"  # noqa: E731
    if fmi_version == 2:
        out.append(f'  <CoSimulation modelIdentifier={quoteattr(model_name)} '
                   f'canHandleVariableCommunicationStepSize="{b(options.can_handle_variable_step)}" '
                   f'canBeInstantiatedOnlyOncePerProcess="{b(options.can_be_instantiated_only_once_per_process)}" '
                   f'canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="{b(options.can_get_and_set_state)}" '
                   f'canSerializeFMUstate="{b(options.can_serialize_state)}" providesDirectionalDerivative="false"/>')
    else:
        out.append(f'  <CoSimulation modelIdentifier={quoteattr(model_name)} '
                   f'canHandleVariableCommunicationStepSize="{b(options.can_handle_variable_step)}" '
                   f'canBeInstantiatedOnlyOncePerProcess="{b(options.can_be_instantiated_only_once_per_process)}" '
                   f'canGetAndSetFMUState="{b(options.can_get_and_set_state)}" '
                   f'canSerializeFMUState="{b(options.can_serialize_state)}" '
                   f'providesDirectionalDerivatives="false" providesAdjointDerivatives="false" '
                   f'hasEventMode="false" providesIntermediateUpdate="false"/>')
    out += _unit_definitions(variables)
    if log_categories:
        out.append("  <LogCategories>")
        out += [f"    <Category name={quoteattr(n)} description={quoteattr(d)}/>" for n, d in log_categories]
        out.append("  </LogCategories>")
    if default_step_s is not None or default_stop_s is not None:
        attrs = 'startTime="0.0"'
        if default_stop_s is not None:
            attrs += f' stopTime="{float(default_stop_s)!r}"'
        if default_step_s is not None:
            attrs += f' stepSize="{float(default_step_s)!r}"'
        out.append(f"  <DefaultExperiment {attrs}/>")
    out.append("  <ModelVariables>")
    for v in variables:
        if fmi_version == 2:
            out.append(f"    <ScalarVariable {_common_attrs(v)}>")
            out.append(f"      <{_TYPE_FMI[v.type][0]}{_type_attrs(v)}/>")
            out.append("    </ScalarVariable>")
        else:
            out.append(f"    <{_TYPE_FMI[v.type][1]} {_common_attrs(v)}{_type_attrs(v)}/>")
    out.append("  </ModelVariables>")
    outputs = [(i, v) for i, v in enumerate(variables, 1) if v.causality == "output"]
    initial = [(i, v) for i, v in outputs if v.effective_initial in ("approx", "calculated")]
    by_name = {v.name: (i, v) for i, v in enumerate(variables, 1)}

    def deps(v: Variable) -> str:
        if v.depends_on is None:
            return ""
        for n in v.depends_on:
            if n not in by_name or by_name[n][1].causality != "input":
                raise BuildError(f"variable {v.name!r}: depends_on {n!r} is not an input")
        refs = [by_name[n][0] if fmi_version == 2 else int(by_name[n][1].value_reference) for n in v.depends_on]
        return f' dependencies="{" ".join(map(str, refs))}"'

    out.append("  <ModelStructure>")
    if fmi_version == 2:
        if outputs:
            out.append("    <Outputs>")
            out += [f'      <Unknown index="{i}"{deps(v)}/>' for i, v in outputs]
            out.append("    </Outputs>")
        if initial:
            out.append("    <InitialUnknowns>")
            out += [f'      <Unknown index="{i}"/>' for i, _ in initial]
            out.append("    </InitialUnknowns>")
    else:
        out += [f'    <Output valueReference="{int(v.value_reference)}"{deps(v)}/>' for _, v in outputs]
        out += [f'    <InitialUnknown valueReference="{int(v.value_reference)}"/>' for _, v in initial]
    out.append("  </ModelStructure>")
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def compile_shared(sources: Sequence[Path], out_so: Path, include_dirs: Sequence[Path] = (),
                   libraries: Sequence[Path] = (), defines: dict[str, str] | None = None,
                   cflags: Sequence[str] = (), cc: str | None = None) -> str:
    """common.cbuild.compile_shared with the official FMI headers on the include path."""
    return cbuild.compile_shared(sources, out_so, [fmi_include_dir(), *include_dirs], libraries, defines, cflags, cc)


def _soname(lib: Path) -> str:
    """The SONAME recorded in a shared library (its file name if it has none)."""
    try:
        out = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return lib.name
    for line in out.splitlines():
        if "(SONAME)" in line and "[" in line:
            return line.split("[", 1)[1].split("]", 1)[0]
    return lib.name


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def zip_tree(root: Path, fmu_path: Path) -> list[str]:
    """Zip root's tree into fmu_path (sorted, fixed timestamps, forward slashes)."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    names = []
    tmp = fmu_path.with_suffix(fmu_path.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in files:
            name = p.relative_to(root).as_posix()
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if p.suffix == ".so" or ".so." in p.name else 0o644) << 16
            zf.writestr(info, p.read_bytes())
            names.append(name)
    os.replace(tmp, fmu_path)
    return names


def build_fmu(model_name: str, sources: Sequence[Path], variables: Sequence[Variable], fmi_version: int,
              out_dir: Path, *, instantiation_token: str | None = None, resources: dict[str, Path] | None = None,
              libraries: Sequence[Path] = (), include_dirs: Sequence[Path] = (), defines: dict[str, str] | None = None,
              cflags: Sequence[str] = (), default_step_s: float | None = None, default_stop_s: float | None = None,
              description: str = "", options: CoSimOptions = CoSimOptions(), fmu_name: str | None = None,
              extra_files: dict[str, bytes] | None = None, depends: Sequence[Path] = (),
              log_categories: Sequence[tuple[str, str]] = DEFAULT_LOG_CATEGORIES) -> Path:
    """Build `<out_dir>/<fmu_name or model_name>.fmu` and return its path.

    model_name       modelIdentifier = the binary's base name (a C identifier)
    sources          C files (the FMI entry points and everything they need)
    variables        the model's variables (Variable); the C code must switch on the same value references
    fmi_version      2 (FMI 2.0 CS) or 3 (FMI 3.0 CS; needs one 'independent' variable, usually 'time')
    resources        archive name under resources/ -> file to copy (e.g. {"model.xml": Path(...)})
    libraries        shared libraries linked and copied beside the binary under their SONAME ($ORIGIN rpath)
    defines          extra -D macros (value used verbatim, quote C strings yourself)
    extra_files      archive path -> bytes, written as is (documentation/..., sources/...)
    depends          files not compiled but part of the binary (headers): hashed into the default token
    log_categories   (name, description) pairs declared in <LogCategories>
    Macros given to C: FMU_MODEL_IDENTIFIER, FMU_INSTANTIATION_TOKEN (string literals), FMU_FMI_VERSION (2|3).
    Raises BuildError naming what is wrong.
    """
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    if not model_name.isidentifier():
        raise BuildError(f"model_name {model_name!r} must be a C identifier (it names the binary)")
    sources = [Path(s) for s in sources]
    resources = dict(resources or {})
    for name, src in resources.items():
        if not Path(src).is_file():
            raise BuildError(f"resource {name!r}: file {str(src)!r} does not exist")
    token = instantiation_token or default_token(
        model_name, fmi_version, variables, sources,
        [Path(p).read_bytes() for p in [*resources.values(), *depends]] + [repr(sorted((defines or {}).items())).encode()])
    xml = model_description_xml(model_name, token, variables, fmi_version, description, default_step_s,
                                default_stop_s, options, log_categories=log_categories)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = out_dir / f"{fmu_name or model_name}.fmu"
    with tempfile.TemporaryDirectory(prefix=f"{model_name}-fmi{fmi_version}-") as tmp:
        root = Path(tmp) / "fmu"
        bindir = root / "binaries" / PLATFORM_DIR[fmi_version]
        bindir.mkdir(parents=True)
        (root / "modelDescription.xml").write_text(xml, encoding="utf-8")
        all_defines = {"FMU_MODEL_IDENTIFIER": _c_string(model_name), "FMU_INSTANTIATION_TOKEN": _c_string(token),
                       "FMU_FMI_VERSION": str(fmi_version), **(defines or {})}
        compile_shared(sources, bindir / f"{model_name}.so", include_dirs, libraries, all_defines, cflags)
        for lib in libraries:
            shutil.copyfile(Path(lib).resolve(), bindir / _soname(Path(lib).resolve()))
        if resources:
            (root / "resources").mkdir()
            for name, src in resources.items():
                dst = root / "resources" / name
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
        for name, data in (extra_files or {}).items():
            dst = root / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(data)
        zip_tree(root, fmu_path)
    return fmu_path


def validate(fmu_path: Path) -> list[str]:
    """fmpy's validation of the archive and its modelDescription.xml (empty list: no problems)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu_path)))


def unresolved_libraries(fmu_path: Path) -> list[str]:
    """Shared libraries the FMU's binary needs that neither the archive nor the C runtime provides (ldd on an
    extracted copy); an empty list means it loads on a machine without this repo, Python or MuJoCo."""
    system = ("libc.so", "libm.so", "libdl.so", "libpthread.so", "librt.so", "ld-linux", "linux-vdso",
              "libgcc_s.so", "libstdc++.so")
    missing = []
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(fmu_path) as zf:
        zf.extractall(tmp)
        for so in sorted(Path(tmp, "binaries").rglob("*.so")):
            out = subprocess.run(["ldd", str(so)], capture_output=True, text=True).stdout
            for line in out.splitlines():
                line = line.strip()
                lib = line.split()[0] if line else ""
                if "not found" in line:
                    missing.append(f"{so.name}: {lib} not found")
                elif "=>" in line and not lib.startswith(system):
                    target = line.split("=>", 1)[1].split("(")[0].strip()
                    if target and not Path(target).resolve().is_relative_to(Path(tmp).resolve()):
                        missing.append(f"{so.name}: {lib} resolved outside the FMU ({target})")
    return missing
