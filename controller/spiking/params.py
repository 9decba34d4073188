"""Versioned parameter file (JSON) that holds one evolved network; the controller process loads it.

Layout (format "redbot-hil-params", version 2): everything needed to re-simulate the network.
    topology        : an inline topology object (controller.spiking.network; what `evolve` writes) or a
                      built-in topology name ("redbot")
    topology_name   : the topology's name; topology_sha256: SHA-256 of its canonical JSON (topology_hash),
                      required with a topology given by name, checked when present
    genes           : {gene name: value} for every gene of that topology (names as in Network.gene_names)
    t_reset_s, tau_s, c, dt_s, t_ref_s : simulation constants (t_ref_s: the refractory period)
    target          : {frequency_hz, phase_deg, profile, profile_shift_samples}   what was asked for
    achieved        : every figure at dt_s and at reference_dt_s (REFERENCE_FIGURES; stages.achieved_figures)
    servo_map       : {joint name: {servo, gain, offset_deg}}     servo angle = gain * joint angle + offset_deg
    stages          : [{name, generations, fitness, wall_s, converged}]; the walk stage adds its seed, settings and walk
    seed            : GA seed
Version 1 files (no refractory period, topology "redbot" meaning the knee-from-hip layout now called
"redbot_v1", no reference-step figures) load with a one-line warning, as does a file whose network fires at
the step's ceiling. A file that cannot be re-simulated (unknown topology, hash mismatch) and every other
problem raise ParamsError (a UsageError: one line, exit code 2) naming the field.
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.errors import UsageError
from controller.cpgs import ServoMap
from controller.spiking import ifa
from controller.spiking.network import GENE_PARAMS, Network, Topology, TopologyError, load_topology, topology_from_dict

PARAMS_FORMAT = "redbot-hil-params"
PARAMS_VERSION = 2
V1_TOPOLOGIES = {"redbot": "redbot_v1"}   # what a version-1 file's topology name meant
_POSITIVE = ("tau", "v_thresh")   # must be > 0
_NON_NEGATIVE = ("b", "ginc")     # must be >= 0
# the figures a file must carry to say its network is defined by the model, not by its step
REFERENCE_FIGURES = ("reference_dt_s", "frequency_hz_at_reference_dt", "phase_deg_at_reference_dt", "max_rate_hz")
PROFILE_REFERENCE_FIGURES = ("mse_hip_deg2_at_reference_dt", "mse_knee_deg2_at_reference_dt")
log = logging.getLogger(__name__)


class ParamsError(UsageError, ValueError):
    """A parameter file is missing, malformed, cannot be re-simulated or holds a value that is not allowed;
    names the field."""


def topology_hash(topology: Topology) -> str:
    """SHA-256 (hex) of a topology's canonical JSON (sorted keys, no whitespace)."""
    text = json.dumps(topology.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def params_sha256(params: "NetworkParams") -> str:
    """SHA-256 (hex) of a parameter file's dict as saved (sorted keys): how a derived file names its base."""
    return hashlib.sha256(json.dumps(params.to_dict(), sort_keys=True).encode()).hexdigest()


@dataclass
class NetworkParams:
    """An evolved network plus what it was evolved for."""

    topology: Topology
    genes: np.ndarray
    t_reset_s: float
    tau_s: float = ifa.DEFAULTS.tau_s
    c: float = ifa.DEFAULTS.c
    dt_s: float = ifa.DEFAULTS.dt_s
    t_ref_s: float = ifa.DEFAULTS.t_ref
    topology_ref: str | None = "redbot"      # built-in name, or None to store the topology inline
    topology_name: str | None = None         # informational (default: the topology's own name)
    target: dict = field(default_factory=dict)
    achieved: dict = field(default_factory=dict)
    servo_map: dict[str, ServoMap] = field(default_factory=dict)
    stages: list[dict] = field(default_factory=list)
    seed: int | None = None
    format_version: int = PARAMS_VERSION   # the version of the file it was read from
    feedback: dict = field(default_factory=dict)   # sensory pathways and reflexes (controller.feedback, .inputs)

    @property
    def network(self) -> Network:
        return Network(self.topology)

    def population(self) -> ifa.Population:
        """The one-network ifa.Population (all neurons, topology order)."""
        pop, _ = self.network.population(self.genes[None, :], self.t_reset_s, tau_s=self.tau_s, c=self.c,
                                         t_ref_s=self.t_ref_s)
        return pop

    def to_dict(self) -> dict:
        net = self.network
        return {
            "format": PARAMS_FORMAT, "version": PARAMS_VERSION,
            "topology": self.topology_ref if self.topology_ref else self.topology.to_dict(),
            "topology_name": self.topology_name or self.topology.name,
            "topology_sha256": topology_hash(self.topology),
            "genes": {n: float(v) for n, v in zip(net.gene_names, self.genes)},
            "t_reset_s": self.t_reset_s, "tau_s": self.tau_s, "c": self.c, "dt_s": self.dt_s,
            "t_ref_s": self.t_ref_s,
            "target": self.target, "achieved": self.achieved,
            "servo_map": {j: {"servo": m.servo, "gain": m.gain, "offset_deg": m.offset_deg}
                          for j, m in self.servo_map.items()},
            "stages": self.stages, "seed": self.seed,
            **({"feedback": self.feedback} if self.feedback else {}),
        }


def default_servo_map(topology: Topology) -> dict[str, ServoMap]:
    """Each joint drives the servo of the same name (common.config default names), unit gain."""
    return {j.name: ServoMap(servo=j.name) for j in topology.joints}


def _number(d: dict, key: str, where: str, positive: bool = False, non_negative: bool = False,
            default=None) -> float:
    if key not in d:
        if default is not None:
            return default
        raise ParamsError(f"{where}: field {key!r} is missing")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ParamsError(f"{where}: field {key!r} must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise ParamsError(f"{where}: field {key!r} must be > 0, got {v!r}")
    if non_negative and v < 0:
        raise ParamsError(f"{where}: field {key!r} must be >= 0, got {v!r}")
    return float(v)


def params_from_dict(d: dict, source: str = "<params>") -> NetworkParams:
    """Validate a parameter-file object; every error names the field."""
    if not isinstance(d, dict):
        raise ParamsError(f"{source}: top level must be an object")
    if d.get("format") != PARAMS_FORMAT:
        raise ParamsError(f"{source}: field 'format' must be {PARAMS_FORMAT!r}, got {d.get('format')!r}")
    version = d.get("version")
    if version not in (1, PARAMS_VERSION):
        raise ParamsError(f"{source}: field 'version' must be 1 or {PARAMS_VERSION}, got {version!r}")
    topo = d.get("topology")
    try:
        if isinstance(topo, str):
            name = V1_TOPOLOGIES.get(topo, topo) if version == 1 else topo
            topology, ref = load_topology(name), name
        elif isinstance(topo, dict):
            topology, ref = topology_from_dict(topo, f"{source}: topology"), None
        else:
            raise ParamsError(f"{source}: field 'topology' must be a built-in name or an object, got {topo!r}")
    except TopologyError as e:
        raise ParamsError(f"{source}: field 'topology' cannot be re-simulated: {e}") from None
    want = d.get("topology_sha256")
    if version >= 2 and isinstance(topo, str) and want is None:
        raise ParamsError(f"{source}: field 'topology_sha256' is missing: a topology given by name "
                          f"({topo!r}) needs its hash, or the network cannot be re-simulated")
    if want is not None and want != topology_hash(topology):
        raise ParamsError(f"{source}: field 'topology_sha256' does not match topology {topology.name!r} "
                          f"(it has changed since): the network cannot be re-simulated")
    net = Network(topology)
    genes_in = d.get("genes")
    if not isinstance(genes_in, dict):
        raise ParamsError(f"{source}: field 'genes' must be an object of gene name -> number")
    unknown = [k for k in genes_in if k not in net.gene_names]
    if unknown:
        raise ParamsError(f"{source}: genes.{unknown[0]} is not a gene of topology {topology.name!r}")
    genes = np.empty(len(net.gene_names))
    for i, name in enumerate(net.gene_names):
        param = name.split(".", 1)[1] if not name.startswith(("w.", "gain.", "offset.")) else ""
        genes[i] = _number(genes_in, name, f"{source}: genes", positive=param in _POSITIVE,
                           non_negative=param in _NON_NEGATIVE)
    servo_in = d.get("servo_map", {})
    if not isinstance(servo_in, dict):
        raise ParamsError(f"{source}: field 'servo_map' must be an object")
    joints = {j.name for j in topology.joints}
    servo_map = default_servo_map(topology)
    for jn, spec in servo_in.items():
        if jn not in joints:
            raise ParamsError(f"{source}: servo_map.{jn} is not a joint of topology {topology.name!r}; joints: {sorted(joints)}")
        if not isinstance(spec, dict) or not isinstance(spec.get("servo"), str):
            raise ParamsError(f"{source}: servo_map.{jn} must be {{servo: name, gain, offset_deg}}")
        servo_map[jn] = ServoMap(spec["servo"], _number(spec, "gain", f"{source}: servo_map.{jn}", default=1.0),
                                 _number(spec, "offset_deg", f"{source}: servo_map.{jn}", default=0.0))
    for k in ("target", "achieved"):
        if not isinstance(d.get(k, {}), dict):
            raise ParamsError(f"{source}: field {k!r} must be an object")
    stages = d.get("stages", [])
    if not isinstance(stages, list):
        raise ParamsError(f"{source}: field 'stages' must be a list")
    dt_s = _number(d, "dt_s", source, positive=True, default=ifa.DEFAULTS.dt_s)
    if dt_s > 0.01:
        raise ParamsError(f"{source}: field 'dt_s' must be <= 0.01 s, got {dt_s}")
    feedback = d.get("feedback", {})
    try:
        from controller.feedback import feedback_from_dict
        from controller.spiking.inputs import SensoryInputs

        feedback_from_dict(feedback, f"{source}: feedback")
        SensoryInputs(feedback.get("inputs"), topology.neurons, dt_s)
    except ValueError as e:
        raise ParamsError(str(e) if str(e).startswith(source) else f"{source}: {e}") from None
    if version >= 2:
        t_ref_s = _number(d, "t_ref_s", source, non_negative=True)
    else:   # version 1: the model had no refractory period
        t_ref_s = 0.0
    params = NetworkParams(topology=topology, genes=genes, t_reset_s=_number(d, "t_reset_s", source, positive=True),
                           tau_s=_number(d, "tau_s", source, positive=True, default=ifa.DEFAULTS.tau_s),
                           c=_number(d, "c", source, default=ifa.DEFAULTS.c), dt_s=dt_s, t_ref_s=t_ref_s,
                           topology_ref=ref, topology_name=d.get("topology_name"),
                           target=d.get("target", {}), achieved=d.get("achieved", {}), servo_map=servo_map,
                           stages=stages, seed=d.get("seed"), feedback=feedback)
    params.format_version = version
    return params


def step_warning(params: NetworkParams, version: int = PARAMS_VERSION) -> str | None:
    """Why a loadable file's figures may belong to its step rather than to its network (one line), or None:
    a version-1 file, missing reference-step figures, or a network that fires at the step's ceiling."""
    a = params.achieved or {}
    want = REFERENCE_FIGURES + (PROFILE_REFERENCE_FIGURES if (params.target or {}).get("profile") else ())
    missing = [k for k in want if a.get(k) is None]
    rate = a.get("max_rate_hz")
    if version < 2:
        return (f"format version 1 (no refractory period, no reference-step figures: {', '.join(missing)}); "
                f"its figures were measured at dt_s {params.dt_s * 1e3:g} ms only")
    if missing:
        return f"no reference-step figures ({', '.join(missing)}): its figures hold at dt_s {params.dt_s * 1e3:g} ms only"
    if isinstance(rate, (int, float)) and rate * 1.5 * params.dt_s >= 1.0:
        return (f"max_rate_hz {rate:.0f}: a neuron that feeds a joint fires at the step's ceiling (an inter-spike "
                f"interval under 1.5 steps of dt_s {params.dt_s * 1e3:g} ms), a step artefact")
    return None


_WARNED: set[str] = set()


def load_params(path: str | Path) -> NetworkParams:
    """Read and validate a parameter file; step_warning's line is logged once per file and process."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ParamsError(f"parameter file {str(p)!r}: cannot read ({e.strerror})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParamsError(f"parameter file {str(p)!r}: not valid JSON ({e.msg} at line {e.lineno})") from None
    params = params_from_dict(d, str(p))
    warning = step_warning(params, params.format_version)
    key = str(p.resolve())
    if warning and key not in _WARNED:
        _WARNED.add(key)
        log.warning(f"{p}: {warning}")
    return params


def save_params(params: NetworkParams, path: str | Path) -> None:
    """Write a parameter file (validated by a round trip first, so a bad object never reaches disk)."""
    d = params.to_dict()
    params_from_dict(json.loads(json.dumps(d)), "<to be saved>")
    Path(path).write_text(json.dumps(d, indent=1) + "\n")


def period_of(params: NetworkParams) -> float:
    """Walking period (s) the params were evolved for (achieved frequency, else target, else 1 Hz)."""
    for d in (params.achieved or {}, params.target or {}):
        f = d.get("frequency_hz")
        if f:
            return 1.0 / float(f)
    return 1.0


def bundled_params_path(name: str = "gait_1p5hz_human.json") -> Path:
    """Path of a parameter file shipped in controller/data/."""
    from importlib import resources

    return Path(str(resources.files("controller") / "data" / name))


__all__ = ["GENE_PARAMS", "NetworkParams", "ParamsError", "ServoMap", "load_params", "save_params",
           "params_from_dict", "default_servo_map", "bundled_params_path", "period_of", "step_warning",
           "topology_hash"]
