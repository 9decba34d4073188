"""Topologies as data: validation errors name the field, genome layout, sub-networks, joint read-out."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from controller.spiking import ifa
from controller.spiking.network import Network, TopologyError, load_topology, topology_from_dict


@pytest.fixture
def redbot_dict() -> dict:
    return load_topology("redbot").to_dict()


def test_redbot_has_the_seed_structure():
    t = load_topology("redbot")
    assert t.roles == {"hip_left": "cpg1", "hip_right": "cpg2", "knee_left": "cpg3", "knee_right": "cpg4"}
    # CPG1/CPG2 share one parameter group and one inhibitory weight (seed A Fig. 4: 7 genes)
    assert t.neuron_group[t.index("cpg1")] == t.neuron_group[t.index("cpg2")]
    osc = {e[2] for e in t.edges if {e[0], e[1]} == {"cpg1", "cpg2"}}
    assert len(osc) == 1 and t.weights[osc.pop()] < 0
    assert ("cpg1", "cpg3", "w_knee") in t.edges and ("cpg2", "cpg4", "w_knee") in t.edges
    assert [j.name for j in t.joints] == ["left_hip", "left_knee", "right_hip", "right_knee"]
    # left/right pools share parameters: the same gains in the same order
    left = next(j for j in t.joints if j.name == "left_hip")
    right = next(j for j in t.joints if j.name == "right_hip")
    assert [g for _, g in left.terms] == [g for _, g in right.terms]


def test_lewis_style_graph_has_the_seeds_counts_and_says_it_is_a_guess():
    t = load_topology("lewis12")
    assert len(t.neurons) == 12 and len(t.edges) == 34
    assert "not published" in t.label.lower() or "NOT published" in t.label
    pop, _ = Network(t).population(Network(t).default_genes, t_reset_s=0.5)
    assert ifa.simulate(pop, 0.5).counts.sum() > 0


def test_unknown_node_in_an_edge_is_named(redbot_dict):
    redbot_dict["edges"].append(["cpg1", "ankle_m1", "w_knee"])
    with pytest.raises(TopologyError, match="ankle_m1"):
        topology_from_dict(redbot_dict)


def test_unknown_node_in_a_joint_is_named(redbot_dict):
    redbot_dict["joints"]["left_hip"]["terms"].append(["nobody", "g_hip_m1"])
    with pytest.raises(TopologyError, match="nobody"):
        topology_from_dict(redbot_dict)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(version=7), "version"),
    (lambda d: d["groups"]["osc"].update(tau=-1.0), "groups.osc.tau"),
    (lambda d: d["groups"]["osc"].pop("ginc"), "ginc"),
    (lambda d: d["weights"].update(w_osc=float("nan")), "weights.w_osc"),
    (lambda d: d["neurons"]["cpg3"].update(group="nope"), "neurons.cpg3.group"),
    (lambda d: d["roles"].update(hip_left="ghost"), "ghost"),
])
def test_bad_fields_are_named(redbot_dict, mutate, field):
    mutate(redbot_dict)
    with pytest.raises(TopologyError, match=field.replace(".", r"\.")):
        topology_from_dict(redbot_dict)


def test_user_can_add_an_ankle_by_editing_the_description(redbot_dict, tmp_path):
    d = copy.deepcopy(redbot_dict)
    d["groups"]["ankle_m1"] = dict(d["groups"]["hip_m1"])
    d["neurons"]["left_ankle_m1"] = {"group": "ankle_m1", "v0": 0.0}
    d["weights"]["w_ankle"] = 20.0
    d["edges"].append(["cpg3", "left_ankle_m1", "w_ankle"])
    d["gains"]["g_ankle"] = 0.1
    d["offsets"]["ankle_offset"] = 0.0
    d["joints"]["left_ankle"] = {"offset": "ankle_offset", "lpf_tau_s": 0.05, "terms": [["left_ankle_m1", "g_ankle"]]}
    path = tmp_path / "with_ankle.json"
    path.write_text(json.dumps(d))
    net = Network(load_topology(path))
    assert "ankle_m1.a" in net.gene_names and "w.w_ankle" in net.gene_names
    assert net.topology.upstream(["left_ankle_m1"]) == ["cpg1", "cpg2", "cpg3", "left_ankle_m1"]


def test_population_maps_shared_genes_and_restricts_to_a_sub_network():
    net = Network(load_topology("redbot"))
    genes = np.repeat(net.default_genes[None], 3, axis=0)
    genes[1, net.gene("osc.a")] = 200.0
    genes[2, net.gene("w.w_osc")] = -123.0
    pop, names = net.population(genes, t_reset_s=0.5, neurons=["cpg1", "cpg2"])
    assert names == ["cpg1", "cpg2"] and pop.a.shape == (3, 2)
    assert pop.a[1].tolist() == [200.0, 200.0] and pop.a[0].tolist() == [130.0, 130.0]
    assert sorted(zip(pop.pre.tolist(), pop.post.tolist())) == [(0, 1), (1, 0)]
    assert pop.w[2].tolist() == [-123.0, -123.0]
    assert np.all(pop.t_reset == 0.5)


def test_joint_angles_are_offset_plus_gain_times_filtered_rate():
    net = Network(load_topology("redbot"))
    g = net.default_genes.copy()
    g[net.gene("offset.hip_offset")] = 5.0
    n = len(net.topology.neurons)
    spikes = ifa.Spikes(times=np.full((1, n, 1), np.nan), counts=np.zeros((1, n), dtype=np.int64), duration_s=1.0)
    names = list(net.topology.neurons)
    angles = net.joint_angles(g, spikes, 0, names, np.array([0.1, 0.2]))
    assert angles["left_hip"].tolist() == [5.0, 5.0]   # no spikes: the offset alone


def test_unknown_builtin_topology_lists_what_exists():
    with pytest.raises(TopologyError, match="redbot"):
        load_topology("nonesuch")
