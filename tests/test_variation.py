"""Variation operator invariants over many random mutations, plus parameter validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.variation import VariationParams, mutate
from ens3_mj.errors import UserError

INPUTS = [f"ir{k}" for k in range(8)]
OUTPUTS = ["motor_left", "motor_right"]
ALL_OFF = dict(
    p_insert_neuron=0.0,
    p_delete_neuron=0.0,
    p_insert_synapse=0.0,
    p_delete_synapse=0.0,
    p_change_weight=0.0,
    p_change_bias=0.0,
    require_change=False,
)


def lineage(params: VariationParams, seed: int, steps: int):
    """Yield (parent, child) along a random lineage, sometimes branching from older genomes."""
    rng = np.random.default_rng(seed)
    pool = [Genome.initial(INPUTS, OUTPUTS)]
    for _ in range(steps):
        parent = pool[int(rng.integers(len(pool)))] if rng.random() < 0.3 else pool[-1]
        child = mutate(parent, params, rng)
        yield parent, child
        pool.append(child)


def check_invariants(parent: Genome, child: Genome, params: VariationParams) -> None:
    child.validate()
    n_in = child.n_inputs
    assert child.inputs == parent.inputs and child.outputs == parent.outputs
    assert len(set(child.hidden)) == len(child.hidden)
    assert all(t >= n_in for _, t in child.synapses), "synapse into an input"
    known = set(child.neuron_ids)
    assert all(s in known and t in known for s, t in child.synapses)
    # ids are never reused: a hidden id is either inherited or newer than the parent's next_id
    for h in child.hidden:
        assert h in parent.hidden or h >= parent.next_id
    assert child.next_id >= parent.next_id
    assert child.n_hidden <= max(params.max_hidden, parent.n_hidden)
    assert all(abs(w) <= params.weight_bound for w in child.synapses.values())
    assert all(abs(b) <= params.bias_bound for b in child.bias.values())


@pytest.mark.parametrize("evolve_bias", [True, False])
def test_invariants_over_many_mutations(evolve_bias):
    params = VariationParams(
        p_insert_neuron=0.1,
        p_delete_neuron=0.05,
        p_insert_synapse=0.4,
        p_delete_synapse=0.05,
        p_change_weight=0.5,
        sigma_weight=3.0,  # large steps so the bounds are hit
        p_change_bias=0.5,
        sigma_bias=3.0,
        weight_bound=4.0,
        bias_bound=2.0,
        evolve_bias=evolve_bias,
        max_hidden=6,
    )
    saw_hidden = saw_deleted = saw_self_loop = False
    for parent, child in lineage(params, seed=11, steps=400):
        before = parent.to_dict()
        check_invariants(parent, child, params)
        assert parent.to_dict() == before, "mutate modified its argument"
        if not evolve_bias:
            assert all(b == 0.0 for b in child.bias.values())
        saw_hidden |= child.n_hidden > 0
        saw_deleted |= any(h not in child.hidden for h in parent.hidden)
        saw_self_loop |= any(s == t for s, t in child.synapses)
    assert saw_hidden and saw_deleted and saw_self_loop


def test_deleting_a_neuron_removes_all_its_synapses():
    grow = VariationParams(p_insert_neuron=0.3, p_insert_synapse=0.8, p_delete_synapse=0.0,
                           evolve_bias=True)
    *_, (_, g) = lineage(grow, seed=2, steps=60)
    assert g.n_hidden >= 3
    kill = VariationParams(**{**ALL_OFF, "p_delete_neuron": 1.0})
    child = mutate(g, kill, np.random.default_rng(0))
    assert child.hidden == [] and set(child.bias) == set(g.output_ids)
    assert child.synapses == {
        k: w for k, w in g.synapses.items() if k[0] not in g.hidden and k[1] not in g.hidden
    }


def test_inserted_neuron_is_wired_in_and_capped():
    g = Genome.initial(INPUTS, OUTPUTS)
    params = VariationParams(**{**ALL_OFF, "p_insert_neuron": 1.0, "max_hidden": 3})
    child = mutate(g, params, np.random.default_rng(1))
    assert child.hidden == [10, 11]  # one new neuron per non-input neuron (2 outputs)
    assert child.next_id == 12
    for h, target in zip(child.hidden, child.output_ids, strict=True):
        incoming = [s for s, t in child.synapses if t == h]
        outgoing = [t for s, t in child.synapses if s == h]
        assert len(incoming) == 1 and incoming[0] != h
        assert outgoing == [target]
        assert child.bias[h] == 0.0
    assert all(abs(w) <= params.new_weight for w in child.synapses.values())
    grandchild = mutate(child, params, np.random.default_rng(2))
    assert grandchild.n_hidden == 3  # max_hidden stops further growth


def test_synapse_insertion_never_duplicates():
    g = Genome.initial(["a", "b"], ["o"])
    params = VariationParams(**{**ALL_OFF, "p_insert_synapse": 1.0})
    rng = np.random.default_rng(3)
    for expected in (1, 2, 3, 3):  # sources a, b and the self-loop, then nothing is left
        g = mutate(g, params, rng)
        assert g.n_synapses == expected
    assert set(g.synapses) == {(0, 2), (1, 2), (2, 2)}


def test_weight_steps_are_gaussian_with_sigma():
    g = Genome.initial(["a"], ["o"])
    g.synapses = {(0, 1): 0.0}
    params = VariationParams(**{**ALL_OFF, "p_change_weight": 1.0, "sigma_weight": 0.5})
    rng = np.random.default_rng(4)
    steps = np.array([mutate(g, params, rng).synapses[(0, 1)] for _ in range(4000)])
    assert abs(steps.mean()) < 0.03 and steps.std() == pytest.approx(0.5, rel=0.05)


def test_deterministic_given_genome_and_rng_state():
    params = VariationParams(p_insert_neuron=0.2, p_insert_synapse=0.5)
    *_, (_, g) = lineage(params, seed=8, steps=50)
    reordered = g.copy()
    reordered.synapses = dict(reversed(list(g.synapses.items())))
    reordered.bias = dict(reversed(list(g.bias.items())))
    a = mutate(g, params, np.random.default_rng(99))
    b = mutate(reordered, params, np.random.default_rng(99))
    assert a == b
    assert mutate(g, params, np.random.default_rng(100)) != a


def test_require_change():
    g = Genome.initial(INPUTS, OUTPUTS)
    rng = np.random.default_rng(0)
    params = VariationParams(evolve_bias=False)
    for _ in range(50):
        assert mutate(g, params, rng) != g
    lazy = dataclasses.replace(params, require_change=False)
    unchanged = sum(mutate(g, lazy, rng) == g for _ in range(200))
    assert unchanged > 100  # without it most children of the empty network are plain clones
    off = VariationParams(**{**ALL_OFF, "require_change": True})
    assert mutate(g, off, rng) == g  # nothing can change: gives up instead of looping forever


def test_mutation_drops_meta():
    g = Genome.initial(["a"], ["o"])
    g.meta = {"fitness": 3.0}
    assert mutate(g, VariationParams(), np.random.default_rng(0)).meta == {}
    assert g.meta == {"fitness": 3.0}


def test_from_mapping_accepts_valid_and_coerces():
    p = VariationParams.from_mapping({"p_delete_neuron": 0.1, "sigma_weight": 1, "max_hidden": 7})
    assert p.p_delete_neuron == 0.1 and p.sigma_weight == 1.0 and isinstance(p.sigma_weight, float)
    assert p.max_hidden == 7
    assert VariationParams.from_mapping(None) == VariationParams()
    assert VariationParams.from_mapping(p.to_dict()) == p


@pytest.mark.parametrize(
    "mapping,message",
    [
        ({"p_insert": 0.1}, "variation: unknown key 'p_insert'"),
        ({"p_delete_neuron": 1.5}, "variation.p_delete_neuron is a probability"),
        ({"p_change_weight": -0.1}, "variation.p_change_weight is a probability"),
        ({"sigma_weight": "0.5"}, "variation.sigma_weight must be a number"),
        ({"sigma_bias": -1.0}, "variation.sigma_bias must be >= 0"),
        ({"weight_bound": 0}, "variation.weight_bound must be > 0"),
        ({"new_weight": float("nan")}, "variation.new_weight must be a finite number"),
        ({"evolve_bias": 0}, "variation.evolve_bias must be true or false"),
        ({"max_hidden": 5.5}, "variation.max_hidden must be a whole number"),
        ({"p_insert_neuron": True}, "variation.p_insert_neuron must be a number"),
    ],
)
def test_from_mapping_rejects(mapping, message):
    with pytest.raises(UserError) as err:
        VariationParams.from_mapping(mapping)
    assert message in str(err.value)


def test_nerd_chain_grows_self_loops_with_wide_weights_and_leaves_fixed_biases_alone():
    import numpy as np

    from ens3_mj.ens3.genome import Genome
    from ens3_mj.ens3.variation import VariationParams, mutate

    p = VariationParams(chain="nerd", evolve_bias=False)
    rng = np.random.default_rng(1)
    g = Genome.initial([f"ir{i}" for i in range(8)], ["motor_left", "motor_right"])
    loops, weights = 0, []
    for _ in range(60):
        g = mutate(g, p, rng)
        g.validate()
        assert all(b == 0.0 for b in g.bias.values())
        loops += sum(s == t for s, t in g.synapses)
        weights += list(g.synapses.values())
    assert loops > 0  # self-loops are allowed
    assert max(abs(w) for w in weights) > 5.0 and max(abs(w) for w in weights) <= 10.0
    assert g.n_hidden <= p.max_hidden
    import pytest

    from ens3_mj.errors import UserError
    with pytest.raises(UserError, match="variation.chain must be one of ens3mj, nerd"):
        VariationParams.from_mapping({"chain": "neat"})
