"""ENS3 ask/tell loop: config validation, schedules, costs, elitism, learning, exact resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ens3_mj.ens3.algorithm import ENS3, SEED_LIMIT, ENS3Config
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import Network
from ens3_mj.ens3.variation import VariationParams
from ens3_mj.errors import UserError


def delayed_echo(episode_seed: int, genomes: list[Genome]) -> list[float]:
    """Toy task: output half of the previous input. Needs a hidden neuron (one-step delay)."""
    rng = np.random.default_rng(episode_seed)
    x = rng.uniform(-1, 1, size=(40, 1))
    target = np.concatenate([[0.0], 0.5 * x[:-1, 0]])
    return [-float(np.mean((Network(g).run(x)[:, 0] - target) ** 2)) for g in genomes]


def make(seed: int = 0, **config) -> ENS3:
    config.setdefault("population", 20)
    # these tests exercise bias evolution too (the task default, tasks/_defaults.yaml, is off)
    config["variation"] = {"evolve_bias": True, **config.get("variation", {})}
    return ENS3(ENS3Config.from_mapping(config), ["x"], ["y"], seed=seed)


# ------------------------------------------------------------------------ config


def test_config_defaults_and_round_trip():
    cfg = ENS3Config.from_mapping(
        {"population": 30, "schedule": {50: {"p_delete_neuron": 0.1}}, "neuron_cost": 0.5}
    )
    again = ENS3Config.from_mapping(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg
    assert again.schedule == {50: {"p_delete_neuron": 0.1}}
    assert ENS3Config.from_mapping(None) == ENS3Config()


@pytest.mark.parametrize(
    "mapping,message",
    [
        ({"population": 1}, "population must be a whole number >= 2"),
        ({"population": 20.0}, "population must be a whole number >= 2"),
        ({"populaton": 20}, "unknown key 'populaton'"),
        ({"pressure": -1}, "pressure must be >= 0"),
        ({"neuron_cost": "a"}, "neuron_cost must be a finite number"),
        ({"variation": {"p_delete_neuron": 2}}, "variation.p_delete_neuron is a probability"),
        ({"schedule": {"fifty": {}}}, "schedule key 'fifty' must be a generation number"),
        ({"schedule": {50: {"p_delete": 0.1}}}, "schedule.50: unknown key 'p_delete'"),
        ({"schedule": {50: {"p_delete_neuron": 1.1}}}, "schedule.50.p_delete_neuron is a prob"),
        ({"schedule": {50: 0.1}}, "schedule.50 must be a mapping"),
        ({"schedule": "50"}, "schedule must list start generations"),
    ],
)
def test_config_rejects(mapping, message):
    with pytest.raises(UserError) as err:
        ENS3Config.from_mapping(mapping)
    assert message in str(err.value)


def test_schedule_list_form():
    cfg = ENS3Config.from_mapping(
        {
            "schedule": [
                {"generation": 50, "p_delete_neuron": 0.05},
                {"generation": "80", "p_delete_synapse": 0.1},
                {"generation": 50, "p_delete_synapse": 0.06},
            ]
        }
    )
    assert cfg.schedule == {
        50: {"p_delete_neuron": 0.05, "p_delete_synapse": 0.06},
        80: {"p_delete_synapse": 0.1},
    }
    with pytest.raises(UserError, match=r"schedule\[0\] must be a mapping with a 'generation'"):
        ENS3Config.from_mapping({"schedule": [{"p_delete_neuron": 0.05}]})
    with pytest.raises(UserError, match="schedule key -1 must be a generation number"):
        ENS3Config.from_mapping({"schedule": [{"generation": -1}]})


def test_schedule_later_keys_win():
    cfg = ENS3Config.from_mapping(
        {
            "variation": {"p_delete_neuron": 0.01, "p_delete_synapse": 0.02},
            "schedule": {
                "100": {"p_delete_neuron": 0.2},
                "50": {"p_delete_neuron": 0.1, "p_delete_synapse": 0.1},
            },
        }
    )
    assert cfg.variation_at(49).p_delete_neuron == 0.01
    assert cfg.variation_at(50).p_delete_neuron == 0.1
    assert cfg.variation_at(50).p_delete_synapse == 0.1
    assert cfg.variation_at(150).p_delete_neuron == 0.2
    assert cfg.variation_at(150).p_delete_synapse == 0.1
    assert cfg.variation.p_delete_neuron == 0.01  # the base is untouched


# ------------------------------------------------------------------------ ask / tell


def test_generation_zero_and_elitism():
    es = make(seed=1)
    seed, genomes = es.ask()
    assert 0 <= seed < SEED_LIMIT
    assert len(genomes) == 20
    assert genomes[0] == Genome.initial(["x"], ["y"])  # protected start network
    assert all(g != genomes[0] for g in genomes[1:])  # everybody else is mutated
    assert es.ask() == (seed, genomes)  # ask is idempotent until tell
    for _ in range(25):
        seed, genomes = es.ask()
        result = es.tell(delayed_echo(seed, genomes))
        assert result.population_size == len(genomes)
        assert result.best_fitness == max(result.fitness)
        _, nxt = es.ask()
        assert nxt[0] == result.best_genome  # the best survives unchanged ...
        assert [p for _, p in es.population] == [True] + [False] * (len(nxt) - 1)
        assert sum(result.offspring) == result.next_population_size == len(nxt)


def test_tell_misuse():
    es = make()
    with pytest.raises(RuntimeError):
        es.tell([0.0] * 20)
    es.ask()
    with pytest.raises(ValueError, match="one fitness per genome"):
        es.tell([0.0] * 3)
    with pytest.raises(ValueError, match="NaN"):
        es.tell([float("nan")] * 20)


def test_costs_are_subtracted():
    es = make(
        neuron_cost=0.5,
        synapse_cost=0.1,
        variation={"p_insert_neuron": 0.5, "p_insert_synapse": 0.5},
    )
    for _ in range(3):
        seed, genomes = es.ask()
        task = np.arange(len(genomes), dtype=float)
        r = es.tell(task)
    expected = task - 0.5 * np.array(r.n_hidden) - 0.1 * np.array(r.n_synapses)
    assert np.allclose(r.fitness, expected)
    assert r.task_fitness == task.tolist()
    assert any(r.n_hidden) and any(r.n_synapses)


def test_evolve_bias_false_keeps_all_biases_zero():
    es = make(variation={"evolve_bias": False, "p_insert_neuron": 0.2})
    for _ in range(15):
        seed, genomes = es.ask()
        es.tell(delayed_echo(seed, genomes))
    _, genomes = es.ask()
    assert any(g.n_hidden for g in genomes)
    assert all(b == 0.0 for g in genomes for b in g.bias.values())


def test_schedule_applies_in_the_loop():
    es = make(
        variation={"p_insert_neuron": 0.3},
        schedule={5: {"p_delete_neuron": 1.0, "p_insert_neuron": 0.0}},
    )
    for _ in range(5):
        seed, genomes = es.ask()
        r = es.tell(delayed_echo(seed, genomes))
    assert r.variation["p_delete_neuron"] != 1.0
    seed, genomes = es.ask()
    r = es.tell(delayed_echo(seed, genomes))
    assert r.variation["p_delete_neuron"] == 1.0
    assert all(n == 0 for n, p in zip(r.n_hidden, r.protected, strict=True) if not p)


def test_population_size_fluctuates_around_target():
    es = make(population=30)
    results = es.run(delayed_echo, 40)
    sizes = np.array([r.population_size for r in results[1:]])
    assert abs(sizes.mean() - 30) < 3.0
    assert sizes.min() != sizes.max()


def test_toy_problem_fitness_rises():
    es = make(seed=3, variation={"p_insert_neuron": 0.05})
    results = es.run(delayed_echo, 60)
    held_out = [10_001, 10_002, 10_003]

    def score(g: Genome) -> float:
        return float(np.mean([delayed_echo(s, [g])[0] for s in held_out]))

    start = score(Genome.initial(["x"], ["y"]))
    final = score(results[-1].best_genome)
    assert final > 0.2 * start  # squared error down by more than 80 %
    assert results[-1].best_genome.n_hidden >= 1  # found the delay neuron
    assert results[-1].best_fitness > results[0].best_fitness


# ------------------------------------------------------------------------ determinism / resume


def test_same_seed_same_run_different_seed_different_run():
    a = make(seed=5).run(delayed_echo, 8)
    b = make(seed=5).run(delayed_echo, 8)
    c = make(seed=6).run(delayed_echo, 8)
    assert a == b
    assert [r.episode_seed for r in a] != [r.episode_seed for r in c]


def test_resume_from_checkpoint_equals_uninterrupted_run():
    config = dict(
        population=15,
        variation={"p_insert_neuron": 0.1},
        schedule={20: {"p_delete_neuron": 0.2}},
        synapse_cost=0.001,
    )
    straight = make(seed=42, **config).run(delayed_echo, 30)

    es = make(seed=42, **config)
    first = es.run(delayed_echo, 12)
    blob = json.dumps(es.state_dict())
    del es
    resumed = ENS3.from_state_dict(json.loads(blob))
    assert resumed.generation == 12
    rest = resumed.run(delayed_echo, 18)
    assert first + rest == straight
    for x, y in zip(first + rest, straight, strict=True):
        assert x.best_genome.dumps() == y.best_genome.dumps()


def test_resume_between_ask_and_tell():
    es = make(seed=9)
    es.run(delayed_echo, 3)
    seed, genomes = es.ask()
    state = json.loads(json.dumps(es.state_dict()))
    expected = es.tell(delayed_echo(seed, genomes))
    resumed = ENS3.from_state_dict(state)
    seed2, genomes2 = resumed.ask()
    assert (seed2, genomes2) == (seed, genomes)
    assert resumed.tell(delayed_echo(seed2, genomes2)) == expected


def test_bad_checkpoint_is_a_user_error():
    with pytest.raises(UserError, match="not an ENS3 state"):
        ENS3.from_state_dict({"format": "other"})
    state = make().state_dict()
    del state["population"]
    with pytest.raises(UserError, match="malformed state"):
        ENS3.from_state_dict(state)
    state = make().state_dict()
    state["population"][0]["genome"]["synapses"] = [{"source": 1, "target": 0, "weight": 1.0}]
    with pytest.raises(UserError, match="checkpoint population 0: synapse 0 targets input"):
        ENS3.from_state_dict(state)


def test_result_to_dict_is_json():
    es = make()
    r = es.run(delayed_echo, 2)[-1]
    d = json.loads(json.dumps(r.to_dict()))
    assert Genome.from_dict(d["best_genome"]) == r.best_genome
    assert d["generation"] == 1


def test_variation_params_object_accepted():
    cfg = ENS3Config(population=4, variation=VariationParams(evolve_bias=False))
    es = ENS3(cfg, ["a", "b"], ["l", "r"], seed=0)
    seed, genomes = es.ask()
    assert len(genomes) == 4 and all(g.inputs == ["a", "b"] for g in genomes)
    with pytest.raises(UserError, match="seed must be"):
        ENS3(cfg, ["a"], ["b"], seed=-1)


def test_schedule_hints_name_one_form():
    """Every message about a malformed schedule suggests the list form the task files use."""
    from ens3_mj.ens3.algorithm import SCHEDULE_EXAMPLE, parse_schedule

    for bad in (5, {"x": {}}, [3], [{"generation": "abc"}]):
        with pytest.raises(UserError) as e:
            parse_schedule(bad)
        assert str(e.value).endswith(f"e.g. schedule={SCHEDULE_EXAMPLE}"), str(e.value)
