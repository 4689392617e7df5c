"""Genome structure, JSON round trip, byte-identical files and every validation message."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ens3_mj.ens3.genome import FORMAT, VERSION, Genome
from ens3_mj.ens3.variation import VariationParams, mutate
from ens3_mj.errors import UserError

INPUTS = [f"ir{k}" for k in range(8)]
OUTPUTS = ["motor_left", "motor_right"]


def grown(seed: int = 0, generations: int = 40) -> Genome:
    """A genome with hidden neurons, recurrence and biases, made by chained mutation."""
    rng = np.random.default_rng(seed)
    params = VariationParams(p_insert_neuron=0.2, p_insert_synapse=0.5, p_delete_synapse=0.01,
                             evolve_bias=True)
    g = Genome.initial(INPUTS, OUTPUTS)
    for _ in range(generations):
        g = mutate(g, params, rng)
    assert g.n_hidden >= 2 and g.n_synapses >= 5
    return g


def test_initial_genome_has_only_buffers_and_outputs():
    g = Genome.initial(INPUTS, OUTPUTS)
    assert g.input_ids == list(range(8))
    assert g.output_ids == [8, 9]
    assert g.hidden == [] and g.synapses == {} and g.n_hidden == 0 and g.n_synapses == 0
    assert g.bias == {8: 0.0, 9: 0.0}
    assert g.next_id == 10
    assert g.label(0) == "ir0" and g.label(9) == "motor_right" and g.label(12) == "h12"
    g.validate()


def test_copy_is_deep():
    g = grown()
    c = g.copy()
    assert c == g
    c.hidden.append(999)
    c.bias[8] = 5.0
    c.synapses[(0, 8)] = 1.234
    c.inputs[0] = "changed"
    assert c != g
    assert g.bias[8] != 5.0 and "changed" not in g.inputs and 999 not in g.hidden


def test_dict_round_trip_and_format_fields():
    g = grown()
    g.meta = {"fitness": 12.5, "generation": 40}
    d = g.to_dict()
    assert d["format"] == FORMAT and d["version"] == VERSION
    assert [e["id"] for e in d["inputs"]] == list(range(8))
    assert [e["id"] for e in d["outputs"]] == [8, 9]
    keys = [(s["source"], s["target"]) for s in d["synapses"]]
    assert keys == sorted(keys)
    assert Genome.from_dict(json.loads(json.dumps(d))) == g


def test_save_load_and_byte_identical_resave(tmp_path):
    g = grown(3)
    p1, p2 = tmp_path / "a.json", tmp_path / "b.json"
    g.save(p1)
    loaded = Genome.load(p1)
    assert loaded == g
    loaded.save(p2)
    assert p1.read_bytes() == p2.read_bytes()
    # same network, different dict insertion order -> same bytes
    shuffled = g.copy()
    shuffled.synapses = dict(reversed(list(g.synapses.items())))
    shuffled.bias = dict(reversed(list(g.bias.items())))
    assert shuffled.dumps() == g.dumps()
    # atomic write leaves no temporary files and overwrites in place
    g2 = grown(4)
    g2.save(p1)
    assert Genome.load(p1) == g2
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.json", "b.json"]


def test_weights_survive_exactly():
    g = Genome.initial(["a"], ["b"])
    g.synapses[(0, 1)] = 0.1 + 0.2  # not representable as a short decimal
    g.synapses[(1, 1)] = -1e-300
    assert Genome.from_dict(json.loads(g.dumps())).synapses == g.synapses


def _base() -> dict:
    g = Genome.initial(["ir0", "ir1", "ir2"], ["m0", "m1"])
    g.hidden = [5]
    g.bias[5] = 0.3
    g.synapses = {(0, 3): 1.5, (1, 5): -0.5, (5, 4): 2.0, (5, 5): 1.2, (3, 3): -0.4}
    g.next_id = 6
    return g.to_dict()


def _set(path, value):
    def apply(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return apply


def _delete(key):
    def apply(d):
        del d[key]

    return apply


CASES = [
    ("wrong format", _set(["format"], "something"), "format is 'something'"),
    ("future version", _set(["version"], 2), "newer than this ens3-mj"),
    ("old version", _set(["version"], 0), "unsupported genome format version 0"),
    ("missing key", _delete("synapses"), "missing key 'synapses'"),
    ("unknown key", _set(["synapse"], []), "unknown key 'synapse'"),
    (
        "synapse into input",
        _set(["synapses", 3, "target"], 2),
        "synapse 3 targets input neuron 2 (inputs take no synapses)",
    ),
    (
        "unknown synapse source",
        _set(["synapses", 0, "source"], 42),
        "synapse 0 source 42 is not a known neuron id",
    ),
    (
        "duplicate synapse",
        _set(["synapses", 1], {"source": 0, "target": 3, "weight": 1.0}),
        "synapse 1 duplicates the synapse 0->3",
    ),
    (
        "duplicate hidden id",
        _set(["hidden"], [{"id": 5, "bias": 0.0}, {"id": 5, "bias": 1.0}]),
        "hidden 1 has duplicate id 5",
    ),
    ("hidden id of an output", _set(["hidden", 0, "id"], 4), "hidden 0 has id 4, which belongs"),
    ("input id out of order", _set(["inputs", 1, "id"], 7), "input 1 has id 7, expected 1"),
    ("output id wrong", _set(["outputs", 0, "id"], 0), "output 0 has id 0, expected 3"),
    (
        "infinite weight",
        _set(["synapses", 0, "weight"], float("inf")),
        "synapse 0 'weight' must be a finite number",
    ),
    (
        "bool weight",
        _set(["synapses", 0, "weight"], True),
        "synapse 0 'weight' must be a finite number",
    ),
    ("string bias", _set(["hidden", 0, "bias"], "0.3"), "hidden 0 'bias' must be a finite number"),
    (
        "missing weight",
        lambda d: d["synapses"][2].pop("weight"),
        "synapse 2 is missing key 'weight'",
    ),
    ("next_id too small", _set(["next_id"], 5), "next_id 5 must be larger than every neuron id"),
    ("duplicate label", _set(["outputs", 1, "label"], "ir0"), "label 'ir0' is used twice"),
    ("synapses not a list", _set(["synapses"], {}), "'synapses' must be a list"),
    ("meta not an object", _set(["meta"], [1]), "meta must be an object"),
]


@pytest.mark.parametrize("name,change,message", CASES, ids=[c[0] for c in CASES])
def test_from_dict_rejects_with_a_precise_message(name, change, message):
    d = _base()
    Genome.from_dict(d)  # the unmodified dict is valid
    change(d)
    with pytest.raises(UserError) as err:
        Genome.from_dict(d, where="genome best.json")
    text = str(err.value)
    assert text.startswith("genome best.json: ")
    assert message in text
    assert "\n" not in text
    assert "fix or regenerate the file" in text or "upgrade ens3-mj" in text


def test_load_reports_nan_in_file(tmp_path):
    p = tmp_path / "best.json"
    p.write_text(json.dumps(_base()).replace('"weight": 1.5', '"weight": NaN'))
    with pytest.raises(UserError, match=r"best.json: holds the non-JSON number NaN"):
        Genome.load(p)  # refused by the strict JSON reader (ens3_mj.files)


def test_load_reports_broken_json_and_missing_file(tmp_path):
    p = tmp_path / "best.json"
    p.write_text('{"format": "ens3-mj-genome",')
    with pytest.raises(UserError, match=r"best.json: not valid JSON .* line 1"):
        Genome.load(p)
    with pytest.raises(UserError, match="not found; check the path"):
        Genome.load(tmp_path / "missing.json")
    p.write_text("[1, 2]")
    with pytest.raises(UserError, match="top level must be a JSON object"):
        Genome.load(p)


def test_validate_catches_in_memory_mistakes():
    g = Genome.initial(["a", "b"], ["out"])
    g.synapses[(2, 1)] = 1.0
    with pytest.raises(UserError, match="targets input neuron 1"):
        g.validate()
    g = Genome.initial(["a"], ["out"])
    g.hidden.append(2)
    g.next_id = 3
    with pytest.raises(UserError, match="bias must have exactly one entry"):
        g.validate()
    with pytest.raises(UserError, match="at least one output"):
        Genome.initial(["a"], [])


def test_with_inputs_keeps_the_network_and_adds_unwired_inputs():
    import numpy as np

    from ens3_mj.ens3.network import Network

    labels = [f"ir{i}" for i in range(8)]
    g = Genome.initial(labels, ["motor_left", "motor_right"])
    h = g.next_id
    g.next_id += 1
    g.hidden.append(h)
    g.bias[h] = 0.3
    g.synapses.update({(0, h): 2.0, (h, 8): -1.5, (9, 9): 1.2, (7, 9): 0.5})
    w = g.with_inputs([*labels, "c0"])
    w.validate()
    assert w.inputs[-1] == "c0" and w.n_synapses == g.n_synapses and w.hidden == [h + 1]
    a, b = Network(g), Network(w)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.uniform(0, 1, 8)
        assert np.array_equal(a.step(x), b.step(np.append(x, 1.0)))  # c0 unwired
