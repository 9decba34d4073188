"""Build SpikingCPG.fmu: the evolved IFA network of a parameter file as a standalone co-simulation FMU.

    build_cpg_fmu(params_path_or_obj=None, fmi_version=2, out_dir=".", calibrations=None) -> Path

The parameter file (controller/spiking/params.py; default: the bundled controller/data/gait_1p5hz_human.json) fixes
the network's shape, which is compiled into a generated header (cpg_model.h: neurons, edges in the CSR order
of controller/spiking/ifa.py, joints, value references, start values); its values become the FMU's parameters, so an
importer may change any gene, the simulation constants, the servo map and the servo calibrations (default
common.robot.ServoCalibration per servo) before initialisation without rebuilding. The model (cpg_core.c, a C twin of
controller/spiking/ifa.py's per-network step and of the controller's servo mapping) implements fmu/include/model.h and is
compiled with the shared FMI layer; fmu.build.build_fmu compiles and zips (docs/fmu-cpg.md lists the variables).
"""
from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from common import robot
from common.robot import ServoCalibration
from controller.spiking import ifa
from controller.spiking.network import GENE_PARAMS
from controller.spiking.params import NetworkParams, bundled_params_path, load_params
from fmu.build import (
    FMI_LAYER_INCLUDE,
    POSITIVE_MIN,
    BuildError,
    CoSimOptions,
    Variable,
    build_fmu,
    default_token,
    fmi_layer_headers,
    fmi_layer_sources,
    limits_header,
)

MODEL_NAME = "SpikingCPG"
SRC_DIR = Path(__file__).resolve().parent
CORE_SOURCES = ("cpg_core.c",)
_GENE_RULE = {"tau": 1, "v_thresh": 1, "b": 2, "ginc": 2}   # 1: > 0, 2: >= 0 (as controller/spiking/params.py)
_RULE_MIN = {0: None, 1: POSITIVE_MIN, 2: 0.0}              # the declared (and enforced) min of each rule
SIM_CONST_MAX = 1e6                                         # t_reset_s, tau_s: in (0, 1e6]
DT_MAX = 0.01
T_REF_MAX = 1.0   # s, the refractory period's declared (and enforced) range is [0, T_REF_MAX]
MAX_STEP_RANGE, DEFAULT_MAX_STEP_S = (0.0, 3600.0), 10.0
LEAD_RANGE = (0.0, 1.0)


@dataclass(frozen=True)
class Layout:
    """Value references of every variable group (one number space for all types, as FMI 3 requires)."""

    n_neurons: int
    n_genes: int
    n_joints: int

    def __post_init__(self) -> None:
        N, G, J = self.n_neurons, self.n_genes, self.n_joints
        o = {"TIME": 0, "GENE0": 1}
        o["T_RESET"] = 1 + G
        o["TAU_S"] = o["T_RESET"] + 1
        o["C"] = o["TAU_S"] + 1
        o["DT"] = o["C"] + 1
        o["T_REF"] = o["DT"] + 1
        o["MAX_STEP"] = o["T_REF"] + 1
        o["LEAD"] = o["MAX_STEP"] + 1
        o["JGAIN0"] = o["LEAD"] + 1
        o["JOFFSET0"] = o["JGAIN0"] + J
        o["CENTRE0"] = o["JOFFSET0"] + J
        o["USPERDEG0"] = o["CENTRE0"] + J
        o["MIN0"] = o["USPERDEG0"] + J
        o["MAX0"] = o["MIN0"] + J
        o["PULSE0"] = o["MAX0"] + J
        o["ANGLE0"] = o["PULSE0"] + J
        o["LAST0"] = o["ANGLE0"] + J
        o["REAL_END"] = o["LAST0"] + N
        o["REVERSED0"] = o["REAL_END"]     # Boolean, kept in the Integer block (0/1)
        o["COUNT0"] = o["REVERSED0"] + J
        o["END"] = o["COUNT0"] + N
        object.__setattr__(self, "vr", o)


def _load(params) -> NetworkParams:
    if params is None:
        return load_params(bundled_params_path())
    if isinstance(params, NetworkParams):
        return params
    return load_params(params)


def cpg_variables(params: NetworkParams, calibrations: Sequence[ServoCalibration] | None = None
                  ) -> tuple[list[Variable], Layout, list[str]]:
    """The FMU's variables in value-reference order, their layout and the servo names (one per joint)."""
    topo = params.topology
    net = params.network
    joints = [j.name for j in topo.joints]
    servos = [params.servo_map[j].servo for j in joints]
    if len(set(servos)) != len(servos):
        raise BuildError(f"servo_map drives one servo from several joints: {dict(zip(joints, servos))}")
    # servos no joint drives (e.g. locked ankles of a 6-servo config) get no output: the plant holds its own start
    cals = {c.name: c for c in (calibrations or ())}
    cal = [cals.get(s) or ServoCalibration(name=s) for s in servos]
    lay = Layout(len(topo.neurons), len(net.gene_names), len(joints))
    vr = lay.vr
    V = []
    V.append(Variable("time", 0, "independent", "continuous", unit="s", description="simulation time"))
    for k, (name, value) in enumerate(zip(net.gene_names, params.genes)):
        V.append(Variable(name, vr["GENE0"] + k, "parameter", "fixed", start=float(value),
                          min=_RULE_MIN[_gene_rule(name)], description="evolved gene (controller/spiking/network.py genome)"))
    V.append(Variable("t_reset_s", vr["T_RESET"], "parameter", "fixed", start=params.t_reset_s, unit="s",
                      min=POSITIVE_MIN, max=SIM_CONST_MAX,
                      description="adaptation reset after this long without a spike (seed A)"))
    V.append(Variable("tau_s", vr["TAU_S"], "parameter", "fixed", start=params.tau_s, unit="s", min=POSITIVE_MIN,
                      max=SIM_CONST_MAX, description="synaptic time constant"))
    V.append(Variable("c", vr["C"], "parameter", "fixed", start=params.c, description="membrane reset value"))
    V.append(Variable("dt_s", vr["DT"], "parameter", "fixed", start=params.dt_s, unit="s", min=POSITIVE_MIN,
                      max=DT_MAX, description="internal integration step; a communication step must be a whole multiple"))
    V.append(Variable("t_ref_s", vr["T_REF"], "parameter", "fixed", start=params.t_ref_s, unit="s", min=0.0,
                      max=T_REF_MAX, description="absolute refractory period: v held at c this long after each spike"))
    V.append(Variable("max_step_s", vr["MAX_STEP"], "parameter", "tunable", start=DEFAULT_MAX_STEP_S, unit="s",
                      min=MAX_STEP_RANGE[0], max=MAX_STEP_RANGE[1],
                      description="a longer communication step is refused (Error)"))
    V.append(Variable("lead_s", vr["LEAD"], "parameter", "fixed", start=0.0, unit="s", min=LEAD_RANGE[0],
                      max=LEAD_RANGE[1], description="the network runs this far ahead: the outputs at time t are the "
                                                     "network's at t + lead_s (a whole multiple of dt_s)"))
    for k, j in enumerate(joints):
        m = params.servo_map[j]
        V.append(Variable(f"joint.{j}.servo_gain", vr["JGAIN0"] + k, "parameter", "fixed", start=m.gain,
                          description=f"servo {m.servo} angle = gain * joint angle + offset"))
    for k, j in enumerate(joints):
        m = params.servo_map[j]
        V.append(Variable(f"joint.{j}.servo_offset_deg", vr["JOFFSET0"] + k, "parameter", "fixed",
                          start=m.offset_deg, unit="deg", description=f"servo {m.servo} angle offset"))
    env = (robot.PULSE_MIN_US, robot.PULSE_MAX_US)
    for key, field, unit, (lo, hi) in (("CENTRE0", "centre_us", "us", env),
                                       ("USPERDEG0", "us_per_deg", "us/deg", (POSITIVE_MIN, robot.US_PER_DEG_MAX)),
                                       ("MIN0", "min_us", "us", env), ("MAX0", "max_us", "us", env)):
        for k, s in enumerate(servos):
            V.append(Variable(f"servo.{s}.{field}", vr[key] + k, "parameter", "fixed", start=getattr(cal[k], field),
                              unit=unit, min=lo, max=hi, description="servo calibration (common.robot.ServoCalibration)"))
    none: tuple[str, ...] = ()      # no inputs: no output depends on one
    for k, s in enumerate(servos):
        V.append(Variable(f"servo.{s}.pulse_us", vr["PULSE0"] + k, "output", "discrete", unit="us", depends_on=none,
                          description="commanded pulse width, 1 us resolution, clamped to [min_us, max_us]"))
    for k, j in enumerate(joints):
        V.append(Variable(f"joint.{j}.angle_rad", vr["ANGLE0"] + k, "output", "discrete", unit="rad", depends_on=none,
                          description="joint angle: offset + sum gain * low-pass(spikes)"))
    for i, n in enumerate(topo.neurons):
        V.append(Variable(f"neuron.{n}.last_spike_s", vr["LAST0"] + i, "output", "discrete", unit="s",
                          depends_on=none, description="time of the latest spike (-1 before the first)"))
    for k, s in enumerate(servos):
        V.append(Variable(f"servo.{s}.reversed", vr["REVERSED0"] + k, "parameter", "fixed", type="Boolean",
                          start=cal[k].sign == -1, description="servo direction: true = sign -1"))
    for i, n in enumerate(topo.neurons):
        V.append(Variable(f"neuron.{n}.spike_count", vr["COUNT0"] + i, "output", "discrete", type="Integer",
                          depends_on=none, description="spikes since initialisation"))
    assert [v.value_reference for v in V] == list(range(vr["END"])), "layout and variable list disagree"
    return V, lay, servos


def _gene_rule(gene: str) -> int:
    """0: any finite value, 1: > 0, 2: >= 0 (controller/spiking/params.py's rules of a group gene)."""
    if gene.startswith(("w.", "gain.", "offset.")):
        return 0
    return _GENE_RULE.get(gene.split(".", 1)[1], 0)


def _c_array(ctype: str, name: str, values) -> str:
    vals = list(values) or [0]
    if ctype == "double":
        body = ", ".join(repr(float(x)) if np.isfinite(x) else "0.0" for x in vals)
    elif ctype == "char *const":
        body = ", ".join(json.dumps(str(x)) for x in vals)
    else:
        body = ", ".join(str(int(x)) for x in vals)
    return f"static const {ctype} {name}[{len(vals)}] = {{{body}}};\n"


def model_header(params: NetworkParams, variables: list[Variable], lay: Layout) -> str:
    """cpg_model.h: the network's shape and the variables' value references and start values."""
    topo = params.topology
    net = params.network
    pop, names = net.population(params.genes[None, :], params.t_reset_s, tau_s=params.tau_s, c=params.c)
    assert names == list(topo.neurons)
    col = {n: k for k, n in enumerate(names)}
    edges = [(col[a], col[b], net.gene(f"w.{w}")) for a, b, w in topo.edges]
    N, E = len(names), len(edges)
    in_starts, in_order = ifa._csr(pop.post, N)     # the order controller/spiking/ifa.py sums inputs in
    out_starts, out_order = ifa._csr(pop.pre, N)
    neuron_gene = [net.gene(f"{topo.neuron_group[i]}.{p}") for i in range(N) for p in GENE_PARAMS]
    assert GENE_PARAMS == ("a", "b", "ginc", "d", "tau", "v_thresh")
    term_start, term_neuron, term_gain = [0], [], []
    for j in topo.joints:
        for n, gname in j.terms:
            term_neuron.append(col[n])
            term_gain.append(net.gene(f"gain.{gname}"))
        term_start.append(len(term_neuron))
    vr = lay.vr
    real_start = [0.0] * vr["REAL_END"]
    int_start = [0] * (vr["END"] - vr["REAL_END"])
    for v in variables:
        if v.start is None:
            continue
        if v.type in ("Integer", "Int32", "Boolean"):
            int_start[v.value_reference - vr["REAL_END"]] = int(v.start)
        else:
            real_start[v.value_reference] = float(v.start)
    h = ["/* Generated by fmu/cpg/build.py from a parameter file; do not edit. */",
         "#ifndef CPG_MODEL_H", "#define CPG_MODEL_H", "#include <stdint.h>",
         f"#define CPG_N {N}", f"#define CPG_E {E}", f"#define CPG_NG {len(net.gene_names)}",
         f"#define CPG_NJ {len(topo.joints)}", f"#define CPG_NT {max(len(term_neuron), 1)}"]
    h += [f"#define CPG_VR_{k} {v}" for k, v in vr.items()]
    src = "".join([
        _c_array("int", "cpg_pre", pop.pre), _c_array("int", "cpg_post", pop.post),
        _c_array("int", "cpg_edge_gene", [e[2] for e in edges]),
        _c_array("int", "cpg_in_starts", in_starts), _c_array("int", "cpg_in_order", in_order),
        _c_array("int", "cpg_out_starts", out_starts), _c_array("int", "cpg_out_order", out_order),
        _c_array("int", "cpg_neuron_gene", neuron_gene), _c_array("double", "cpg_v0", pop.v0[0]),
        _c_array("int", "cpg_joint_offset_gene", [net.gene(f"offset.{j.offset}") for j in topo.joints]),
        _c_array("double", "cpg_joint_lpf_tau_s", [j.lpf_tau_s for j in topo.joints]),
        _c_array("int", "cpg_joint_term_start", term_start), _c_array("int", "cpg_term_neuron", term_neuron),
        _c_array("int", "cpg_term_gain_gene", term_gain),
        _c_array("double", "cpg_real_start", real_start), _c_array("int32_t", "cpg_int_start", int_start),
        _c_array("char *const", "cpg_var_name", [v.name for v in variables]),
    ])
    return "\n".join(h) + "\n" + src + limits_header(variables, "CPG_LIM") + "#endif\n"


def build_cpg_fmu(params_path_or_obj=None, fmi_version: int = 2, out_dir: str | Path = ".",
                  calibrations: Sequence[ServoCalibration] | None = None) -> Path:
    """Build SpikingCPG.fmu (FMI 2.0 or 3.0 co-simulation) into out_dir from a parameter file path, a
    controller.spiking.params.NetworkParams, or None (the bundled gait); returns the .fmu path.

    calibrations: start values of the servo calibration parameters (e.g. common.config Config.servos); a driven
    servo without one gets ServoCalibration's defaults, calibrations of servos no joint drives are ignored.
    Raises BuildError (or controller.spiking.params.ParamsError for a bad parameter file) naming what is wrong."""
    if fmi_version not in (2, 3):
        raise BuildError(f"fmi_version = {fmi_version!r}: allowed 2 or 3")
    params = _load(params_path_or_obj)
    variables, lay, _ = cpg_variables(params, calibrations)
    header = model_header(params, variables, lay)
    if fmi_version == 2:  # optional in FMI 2, and FMI Library (libcosim) logs an error for it; VR 0 stays time
        variables = [v for v in variables if v.causality != "independent"]
    sources = [*fmi_layer_sources(fmi_version), *(SRC_DIR / s for s in CORE_SOURCES)]
    params_json = json.dumps(params.to_dict(), indent=1).encode()
    token = default_token(MODEL_NAME, fmi_version, variables, sources,
                          [header.encode(), params_json, *(h.read_bytes() for h in fmi_layer_headers())])
    with tempfile.TemporaryDirectory(prefix="spikingcpg-") as tmp:
        (Path(tmp) / "cpg_model.h").write_text(header)
        (Path(tmp) / "params.json").write_bytes(params_json)
        return build_fmu(MODEL_NAME, sources, variables, fmi_version, Path(out_dir), instantiation_token=token,
                         resources={"params.json": Path(tmp) / "params.json"}, include_dirs=[Path(tmp), SRC_DIR, FMI_LAYER_INCLUDE],
                         cflags=["-ffp-contract=off"], default_step_s=params.dt_s * 20, default_stop_s=10.0,
                         options=CoSimOptions(can_get_and_set_state=True, can_serialize_state=True),
                         description=f"Spiking CPG (IFA network, topology {params.topology.name!r}) -> servo pulses")
