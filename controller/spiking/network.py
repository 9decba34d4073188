"""Networks as data: a declarative topology (JSON) and the flat genome that parameterises it.

A topology names neurons, the parameter group each belongs to (neurons of one group share their six IFA
genes, e.g. CPG1/CPG2), named weights (edges that share a name share a weight, e.g. the two half-centre
inhibitions), and joints (a convergence pool of motor neurons whose low-pass-filtered spike trains, each
times a named gain, add to an offset to give the joint angle). `roles` says which neurons the staged
fitness reads (hip oscillator pair and knee neuron). Adding an ankle or motor neurons is an edit of the
file, not of code.

The genome is one flat vector of named genes:
    "<group>.<param>" for param in GENE_PARAMS, "w.<weight>", "gain.<gain>", "offset.<offset>" (deg).
`Network.population(genes, ...)` turns a (P, n_genes) batch into an ifa.Population; `Network.joint_angles`
turns spikes into joint angles.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from controller.spiking import ifa

GENE_PARAMS = ("a", "b", "ginc", "d", "tau", "v_thresh")
ROLE_NAMES = ("hip_left", "hip_right", "knee_left", "knee_right")
TOPOLOGY_FORMAT = "redbot-hil-topology"
TOPOLOGY_VERSION = 1


class TopologyError(ValueError):
    """A topology description is malformed; the message names the field."""


@dataclass(frozen=True)
class Joint:
    """One joint output: angle_deg = offset + sum_k gain_k * LPF(spikes of neuron_k) [Hz]."""

    name: str
    offset: str                     # name of the offset gene (deg)
    lpf_tau_s: float                # first-order unit-area low-pass filter time constant
    terms: tuple[tuple[str, str], ...]  # (neuron name, gain name); gain in deg per Hz of filtered rate


@dataclass(frozen=True)
class Topology:
    """A validated network description (see module docstring)."""

    name: str
    label: str
    neurons: tuple[str, ...]
    neuron_group: tuple[str, ...]
    v0: tuple[float, ...]
    groups: dict[str, dict[str, float]]
    weights: dict[str, float]
    edges: tuple[tuple[str, str, str], ...]
    gains: dict[str, float]
    offsets: dict[str, float]
    joints: tuple[Joint, ...]
    roles: dict[str, str]

    def index(self, neuron: str) -> int:
        try:
            return self.neurons.index(neuron)
        except ValueError:
            raise TopologyError(f"unknown neuron {neuron!r}; known: {list(self.neurons)}") from None

    def upstream(self, names) -> list[str]:
        """`names` plus every neuron that feeds them (directly or indirectly), in topology order."""
        need = set(names)
        for n in need:
            self.index(n)
        changed = True
        while changed:
            changed = False
            for pre, post, _ in self.edges:
                if post in need and pre not in need:
                    need.add(pre)
                    changed = True
        return [n for n in self.neurons if n in need]

    def to_dict(self) -> dict:
        """The JSON-ready description (inverse of topology_from_dict)."""
        return {
            "format": TOPOLOGY_FORMAT, "version": TOPOLOGY_VERSION, "name": self.name, "label": self.label,
            "groups": self.groups,
            "neurons": {n: {"group": g, "v0": v} for n, g, v in zip(self.neurons, self.neuron_group, self.v0)},
            "weights": self.weights,
            "edges": [list(e) for e in self.edges],
            "gains": self.gains, "offsets": self.offsets,
            "joints": {j.name: {"offset": j.offset, "lpf_tau_s": j.lpf_tau_s, "terms": [list(t) for t in j.terms]}
                       for j in self.joints},
            "roles": self.roles,
        }


def _num(value, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TopologyError(f"{where} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise TopologyError(f"{where} must be finite, got {value!r}")
    if positive and not v > 0:
        raise TopologyError(f"{where} must be > 0, got {value!r}")
    return v


def _mapping(d, where: str) -> dict:
    if not isinstance(d, dict):
        raise TopologyError(f"{where} must be an object, got {type(d).__name__}")
    return d


def topology_from_dict(d: dict, source: str = "<topology>") -> Topology:
    """Validate a topology description; every error names the offending field."""
    _mapping(d, source)
    if d.get("format", TOPOLOGY_FORMAT) != TOPOLOGY_FORMAT:
        raise TopologyError(f"{source}: field 'format' must be {TOPOLOGY_FORMAT!r}, got {d.get('format')!r}")
    if d.get("version") != TOPOLOGY_VERSION:
        raise TopologyError(f"{source}: field 'version' must be {TOPOLOGY_VERSION}, got {d.get('version')!r}")
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise TopologyError(f"{source}: field 'name' must be a non-empty string")
    groups = {}
    for g, params in _mapping(d.get("groups"), f"{source}: field 'groups'").items():
        _mapping(params, f"groups.{g}")
        if g in ("w", "gain", "offset") or "." in g:
            raise TopologyError(f"{source}: groups.{g}: a group may not be named w, gain or offset or contain '.'")
        missing = [p for p in GENE_PARAMS if p not in params]
        extra = [p for p in params if p not in GENE_PARAMS]
        if missing or extra:
            raise TopologyError(f"{source}: groups.{g} needs exactly {list(GENE_PARAMS)}; missing {missing}, unknown {extra}")
        groups[g] = {p: _num(params[p], f"groups.{g}.{p}", positive=p in ("tau", "v_thresh")) for p in GENE_PARAMS}
        if groups[g]["b"] < 0 or groups[g]["ginc"] < 0:
            raise TopologyError(f"{source}: groups.{g}.b and .ginc must be >= 0")
    neurons, ngroup, v0 = [], [], []
    for n, spec in _mapping(d.get("neurons"), f"{source}: field 'neurons'").items():
        _mapping(spec, f"neurons.{n}")
        g = spec.get("group")
        if g not in groups:
            raise TopologyError(f"{source}: neurons.{n}.group {g!r} is not a known group; known: {list(groups)}")
        neurons.append(n)
        ngroup.append(g)
        v0.append(_num(spec.get("v0", 0.0), f"neurons.{n}.v0"))
    weights = {k: _num(v, f"weights.{k}") for k, v in _mapping(d.get("weights", {}), "weights").items()}
    gains = {k: _num(v, f"gains.{k}") for k, v in _mapping(d.get("gains", {}), "gains").items()}
    offsets = {k: _num(v, f"offsets.{k}") for k, v in _mapping(d.get("offsets", {}), "offsets").items()}
    edges = []
    for k, e in enumerate(d.get("edges", [])):
        if not (isinstance(e, (list, tuple)) and len(e) == 3 and all(isinstance(x, str) for x in e)):
            raise TopologyError(f"{source}: edges[{k}] must be [pre, post, weight_name], got {e!r}")
        pre, post, wn = e
        for role, node in (("pre", pre), ("post", post)):
            if node not in neurons:
                raise TopologyError(f"{source}: edges[{k}] {role} names unknown node {node!r}; known: {neurons}")
        if wn not in weights:
            raise TopologyError(f"{source}: edges[{k}] names unknown weight {wn!r}; known: {list(weights)}")
        edges.append((pre, post, wn))
    joints = []
    for jn, spec in _mapping(d.get("joints", {}), "joints").items():
        _mapping(spec, f"joints.{jn}")
        off = spec.get("offset")
        if off not in offsets:
            raise TopologyError(f"{source}: joints.{jn}.offset {off!r} is not a known offset; known: {list(offsets)}")
        terms = []
        for k, t in enumerate(spec.get("terms", [])):
            if not (isinstance(t, (list, tuple)) and len(t) == 2):
                raise TopologyError(f"{source}: joints.{jn}.terms[{k}] must be [neuron, gain_name], got {t!r}")
            if t[0] not in neurons:
                raise TopologyError(f"{source}: joints.{jn}.terms[{k}] names unknown node {t[0]!r}; known: {neurons}")
            if t[1] not in gains:
                raise TopologyError(f"{source}: joints.{jn}.terms[{k}] names unknown gain {t[1]!r}; known: {list(gains)}")
            terms.append((t[0], t[1]))
        if not terms:
            raise TopologyError(f"{source}: joints.{jn}.terms must list at least one [neuron, gain_name]")
        joints.append(Joint(jn, off, _num(spec.get("lpf_tau_s", 0.05), f"joints.{jn}.lpf_tau_s", positive=True),
                            tuple(terms)))
    roles = {}
    for role, node in _mapping(d.get("roles", {}), "roles").items():
        if role not in ROLE_NAMES:
            raise TopologyError(f"{source}: roles.{role} is not a known role; known: {list(ROLE_NAMES)}")
        if node not in neurons:
            raise TopologyError(f"{source}: roles.{role} names unknown node {node!r}; known: {neurons}")
        roles[role] = node
    return Topology(name=name, label=str(d.get("label", "")), neurons=tuple(neurons), neuron_group=tuple(ngroup),
                    v0=tuple(v0), groups=groups, weights=weights, edges=tuple(edges), gains=gains, offsets=offsets,
                    joints=tuple(joints), roles=roles)


def builtin_topologies() -> list[str]:
    """Names of the topology files shipped in controller/spiking/topologies/."""
    root = resources.files("controller.spiking") / "topologies"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".json"))


def load_topology(name_or_path: str | Path) -> Topology:
    """A shipped topology by name ("redbot", "lewis12") or a JSON file path."""
    p = Path(name_or_path)
    if p.suffix == ".json" or p.exists():
        try:
            text = p.read_text()
        except OSError as e:
            raise TopologyError(f"cannot read topology file {str(p)!r}: {e.strerror}") from None
        source = str(p)
    else:
        f = resources.files("controller.spiking") / "topologies" / f"{name_or_path}.json"
        if not f.is_file():
            raise TopologyError(f"unknown topology {str(name_or_path)!r}; built-in: {builtin_topologies()}")
        text = f.read_text()
        source = f"topologies/{name_or_path}.json"
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise TopologyError(f"{source}: not valid JSON ({e.msg} at line {e.lineno})") from None
    return topology_from_dict(d, source)


class Network:
    """A topology plus its genome layout; maps gene batches to populations and spikes to joint angles."""

    def __init__(self, topology: Topology) -> None:
        self.topology = topology
        t = topology
        names, values = [], []
        for g, params in t.groups.items():
            for p in GENE_PARAMS:
                names.append(f"{g}.{p}")
                values.append(params[p])
        for kind, table in (("w", t.weights), ("gain", t.gains), ("offset", t.offsets)):
            for k, v in table.items():
                names.append(f"{kind}.{k}")
                values.append(v)
        self.gene_names: tuple[str, ...] = tuple(names)
        self.default_genes = np.array(values, dtype=np.float64)
        self._gi = {n: i for i, n in enumerate(names)}

    def gene(self, name: str) -> int:
        """Index of a gene by name."""
        try:
            return self._gi[name]
        except KeyError:
            raise TopologyError(f"unknown gene {name!r}; known: {list(self.gene_names)}") from None

    def genes_of(self, prefixes) -> np.ndarray:
        """Indices of the genes whose names start with any of `prefixes` (e.g. "osc.", "w.w_osc")."""
        return np.array([i for i, n in enumerate(self.gene_names) if any(n == p or n.startswith(p) for p in prefixes)],
                        dtype=np.int64)

    def population(self, genes: np.ndarray, t_reset_s: float, neurons=None, tau_s: float = ifa.DEFAULTS.tau_s,
                   c: float = ifa.DEFAULTS.c, t_ref_s: float = ifa.DEFAULTS.t_ref) -> tuple[ifa.Population, list[str]]:
        """An ifa.Population for a (P, n_genes) batch, restricted to `neurons` (default: all).

        Returns the population and the neuron names in its column order."""
        genes = np.atleast_2d(np.asarray(genes, dtype=np.float64))
        if genes.shape[1] != len(self.gene_names):
            raise ValueError(f"genes must have {len(self.gene_names)} columns, got {genes.shape[1]}")
        t = self.topology
        names = list(t.neurons) if neurons is None else [n for n in t.neurons if n in set(neurons)]
        col = {n: k for k, n in enumerate(names)}
        P, N = genes.shape[0], len(names)
        arrays = {}
        for p in GENE_PARAMS:
            idx = [self._gi[f"{t.neuron_group[t.index(n)]}.{p}"] for n in names]
            arrays[p] = genes[:, idx]
        # Physical constraints enforced here so a GA child can never make the integrator ill-posed.
        arrays["b"] = np.abs(arrays["b"])
        arrays["ginc"] = np.abs(arrays["ginc"])
        arrays["tau"] = np.maximum(np.abs(arrays["tau"]), 1e-3)
        arrays["v_thresh"] = np.maximum(arrays["v_thresh"], 1e-3)
        edges = [(col[a], col[b], self._gi[f"w.{w}"]) for a, b, w in t.edges if a in col and b in col]
        pre = np.array([e[0] for e in edges], dtype=np.int64)
        post = np.array([e[1] for e in edges], dtype=np.int64)
        w = genes[:, [e[2] for e in edges]] if edges else np.zeros((P, 0))
        v0 = np.array([t.v0[t.index(n)] for n in names])
        pop = ifa.Population(**arrays, c=np.full((P, N), c), t_reset=np.full((P, N), t_reset_s),
                             v0=np.broadcast_to(v0, (P, N)), pre=pre, post=post, w=w, tau_s=tau_s,
                             t_ref=np.full((P, N), t_ref_s))
        return pop, names

    def joint_neurons(self, joints=None) -> list[str]:
        """Neurons needed to compute the given joints (default: all), with everything upstream."""
        js = [j for j in self.topology.joints if joints is None or j.name in joints]
        return self.topology.upstream({n for j in js for n, _ in j.terms})

    def joint_angles(self, genes_row: np.ndarray, spikes: ifa.Spikes, net: int, names: list[str],
                     sample_times_s: np.ndarray, joints=None) -> dict[str, np.ndarray]:
        """Joint angles (deg) at `sample_times_s` of network `net` of `spikes` (columns named by `names`)."""
        from controller.spiking.stepper import lpf_sample

        out = {}
        col = {n: k for k, n in enumerate(names)}
        for j in self.topology.joints:
            if joints is not None and j.name not in joints:
                continue
            angle = np.full(len(sample_times_s), genes_row[self._gi[f"offset.{j.offset}"]])
            for neuron, gain in j.terms:
                angle += genes_row[self._gi[f"gain.{gain}"]] * lpf_sample(spikes.train(net, col[neuron]),
                                                                            sample_times_s, j.lpf_tau_s)
            out[j.name] = angle
        return out
