"""An SSP 1.0 file of the closed loop SpikingCPG -> RedBotPlant, for masters that run a system from its description.

    write_closed_loop_ssp(cpg_fmu, plant_fmu, out_path, step_s=0.02, stop_s=10.0) -> Path

The archive holds SystemStructure.ssd, both FMUs under resources/ and one parameter set (resources/*.ssv, bound to
each component under the name PARAMETER_SET). Connections go by variable name: every `servo.<s>.pulse_us` of the
CPG to the plant's `<s>_pulse_us`. The parameter set makes the co-simulation the project's lock step: in a master
that steps both FMUs over [t, t + step] with the values exchanged at t, the CPG runs one step ahead (lead_s = step),
as the lock-step controller computes each command over the period it drives; the plant holds its inputs (command
mode 0, servo timeout off). DefaultExperiment carries the stop time and, for libcosim, its fixed-step annotation.
ecospy (`EcosSimulation(ssp_path=..., step_size=...)`, `init(parameter_set=...)`) and libcosimpy
(`CosimExecution.from_ssp_file`) run it; tests/test_fmu_ssp.py checks both against `redbot-hil run --mode lockstep`.
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from fmu.build import BuildError, zip_tree

SYSTEM_NAME = "RedBotClosedLoop"
PARAMETER_SET = "lockstep"
PLANT_OUTPUTS = ("x_m", "torso_height_m", "torso_pitch_rad", "servos_timed_out")
_NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
       'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
       'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
       'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')
_SSC_TYPE = {"Real": "ssc:Real", "Float64": "ssc:Real", "Integer": "ssc:Integer", "Int32": "ssc:Integer",
             "Boolean": "ssc:Boolean"}


def _variables(fmu: Path) -> dict:
    from fmpy import read_model_description

    try:
        md = read_model_description(str(fmu))
    except Exception as e:  # fmpy raises plain Exceptions for a bad archive
        raise BuildError(f"{str(fmu)!r}: not a readable FMU: {e}") from None
    return {v.name: v for v in md.modelVariables}


def _connector(name: str, var) -> str:
    kind = var.causality if var.causality in ("input", "output", "parameter") else "output"
    return f'        <ssd:Connector name={quoteattr(name)} kind="{kind}"><{_SSC_TYPE[var.type]}/></ssd:Connector>'


def _ssv(parameters: dict[str, tuple[str, float | int | bool]]) -> str:
    rows = []
    for name, (vtype, value) in parameters.items():
        text = ("true" if value else "false") if vtype == "Boolean" else repr(value)
        tag = _SSC_TYPE[vtype].replace("ssc:", "ssv:")
        rows.append(f'    <ssv:Parameter name={quoteattr(name)}><{tag} value="{text}"/></ssv:Parameter>')
    return "\n".join(['<?xml version="1.0" encoding="UTF-8"?>',
                      f'<ssv:ParameterSet {_NS} version="1.0" name="{PARAMETER_SET}">', "  <ssv:Parameters>", *rows,
                      "  </ssv:Parameters>", "</ssv:ParameterSet>"]) + "\n"


def closed_loop_parameters(step_s: float) -> dict[str, dict[str, float | int]]:
    """The parameter set, per component: the values that make the co-simulation the project's lock step."""
    return {"cpg": {"lead_s": float(step_s)}, "plant": {"command_mode": 0, "timeout_s": 0.0}}


def write_closed_loop_ssp(cpg_fmu: Path, plant_fmu: Path, out_path: Path, step_s: float = 0.02,
                          stop_s: float = 10.0) -> Path:
    """Write the SSP of the closed loop to out_path (a .ssp zip); returns it. Raises BuildError."""
    cpg, plant = _variables(Path(cpg_fmu)), _variables(Path(plant_fmu))
    if not step_s > 0 or not stop_s > 0:
        raise BuildError(f"step_s = {step_s!r}, stop_s = {stop_s!r}: both must be > 0")
    links = [(n, f"{n.split('.')[1]}_pulse_us") for n in cpg
             if n.startswith("servo.") and n.endswith(".pulse_us") and cpg[n].causality == "output"]
    missing = [dst for _, dst in links if dst not in plant or plant[dst].causality != "input"]
    if not links or missing:
        raise BuildError(f"the CPG drives no plant input or inputs the plant lacks: {missing or 'no servo outputs'}")
    params = closed_loop_parameters(step_s)
    sources = {"cpg": ("SpikingCPG.fmu", cpg, Path(cpg_fmu)), "plant": ("RedBotPlant.fmu", plant, Path(plant_fmu))}
    components = []
    for comp, (file, variables, _) in sources.items():
        names = [a for a, _ in links] if comp == "cpg" else [b for _, b in links] + list(PLANT_OUTPUTS)
        names += list(params[comp])
        for n in names:
            if n not in variables:
                raise BuildError(f"{file} has no variable {n!r}")
        components += [f'    <ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" '
                       f'source="resources/{file}">', "      <ssd:Connectors>",
                       *(_connector(n, variables[n]) for n in names), "      </ssd:Connectors>",
                       "      <ssd:ParameterBindings>",
                       f'        <ssd:ParameterBinding source="resources/{comp}.ssv"/>',
                       "      </ssd:ParameterBindings>", "    </ssd:Component>"]
    connections = [f'      <ssd:Connection startElement="cpg" startConnector={quoteattr(a)} endElement="plant" '
                   f'endConnector={quoteattr(b)}/>' for a, b in links]
    ssd = "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssd:SystemStructureDescription {_NS} version="1.0" name="{SYSTEM_NAME}" '
        'generationTool="redbot-hil fmu.ssp">',
        f'  <ssd:System name="{SYSTEM_NAME}" description="spiking CPG driving the RedBot plant (servo pulses)">',
        "    <ssd:Elements>", *components, "    </ssd:Elements>",
        "    <ssd:Connections>", *connections, "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{float(stop_s)!r}">',
        "    <ssd:Annotations>",
        '      <ssc:Annotation type="com.opensimulationplatform">',
        f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{float(step_s)!r}"/></osp:Algorithm>',
        "      </ssc:Annotation>",
        "    </ssd:Annotations>",
        "  </ssd:DefaultExperiment>",
        "</ssd:SystemStructureDescription>"]) + "\n"
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="redbot-ssp-") as tmp:
        root = Path(tmp)
        (root / "resources").mkdir()
        (root / "SystemStructure.ssd").write_text(ssd, encoding="utf-8")
        for comp, (file, variables, path) in sources.items():
            (root / "resources" / file).write_bytes(path.read_bytes())
            typed = {n: (variables[n].type, x) for n, x in params[comp].items()}
            (root / "resources" / f"{comp}.ssv").write_text(_ssv(typed), encoding="utf-8")
        zip_tree(root, out_path)
    return out_path
