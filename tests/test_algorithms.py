"""ENS3, NEAT (neat-python) and CMA-ES (cmaes) behind one protocol: each improves, each resumes
exactly (also after kill -9), their genomes run bit-identically in the fast evaluator and the
composer task, and ENS3's history is what it was before the registry existed."""

from __future__ import annotations

import json
import math
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import neat
import numpy as np
import pytest

import ens3_mj
from ens3_mj.algorithms import create_algorithm, neat_adapter, restore_algorithm
from ens3_mj.algorithms.base import decode, encode
from ens3_mj.algorithms.cmaes_adapter import synapse_keys
from ens3_mj.config import compose, load_spec, to_dict
from ens3_mj.ens3.algorithm import ENS3
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import Network
from ens3_mj.evaluation import LocalEvaluator, Rollout, network_inputs
from ens3_mj.evolve import OUTPUTS, ens3_config, history_row, main

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["task=obstacle", "population=10", "steps=150", "log=none", "workers=1"]
ALGOS = ["ens3", "neat", "cmaes"]


def _history(out: Path) -> bytes:
    return (out / "history.csv").read_bytes()


def _genome_data(path: Path) -> dict:
    """A genome file's network (its meta names the run folder, which differs)."""
    d = json.loads(path.read_text())
    d.pop("meta", None)
    return d


def _cfg(task: str, *overrides: str) -> dict:
    return to_dict(compose(task, list(overrides)))


# -- ENS3 unchanged ----------------------------------------------------------------------------

def test_ens3_history_unchanged_by_the_registry(tmp_path):
    """evolve with algorithm=ens3 (and without the key, as old runs were) writes the history of
    the ENS3 class driven by hand, byte for byte."""
    # validation off: the hand-driven loop below has no validator (val_fitness stays empty)
    args = [*SMALL, "generations=3", "seed=4", "validation.episodes=0"]
    assert main([*args, f"out={tmp_path / 'a'}"]) == 0
    assert main([*args, "algorithm=ens3", f"out={tmp_path / 'b'}"]) == 0
    assert _history(tmp_path / "a") == _history(tmp_path / "b")
    cfg = _cfg("obstacle", "population=10", "steps=150", "seed=4")
    spec = load_spec("obstacle", ["steps=150"])
    algo, ev = ENS3(ens3_config(cfg), spec.input_labels, OUTPUTS, seed=4), LocalEvaluator(spec)
    rows = []
    for _ in range(3):
        seed, genomes = algo.ask()
        rows.append(history_row(algo.tell(ev.evaluate(genomes, seed))))
    lines = (tmp_path / "a" / "history.csv").read_text().splitlines()[1:]
    assert [ln.split(",") for ln in lines] == [[str(v) for v in r.values()] for r in rows]


# -- improvement -------------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ALGOS)
def test_each_algorithm_improves(algorithm):
    """The whole population after 10 generations against the first one, on common ground: the
    same 4 fresh starts for every genome (a generation's best is chosen on one start, so
    comparing bests alone would mostly measure luck)."""
    spec = load_spec("obstacle", ["steps=200"])
    cfg = _cfg("obstacle", "population=12", "steps=200", "seed=1", f"algorithm={algorithm}")
    algo, ev = create_algorithm(cfg, spec.input_labels, OUTPUTS), LocalEvaluator(spec)
    first = algo.ask()[1]
    for _ in range(10):
        seed, genomes = algo.ask()
        algo.tell(ev.evaluate(genomes, seed))
    last = algo.ask()[1]
    assert algo.generation == 10

    def score(population: list[Genome]) -> float:
        return float(np.mean([r.fitness for s in (101, 102, 103, 104)
                              for r in ev.evaluate(population, s)]))

    f_first, f_last = score(first), score(last)
    assert f_last > f_first + 10, (f_first, f_last)


# -- resume ------------------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["neat", "cmaes"])
def test_resume_equals_uninterrupted(tmp_path, algorithm):
    args = [*SMALL, f"algorithm={algorithm}", "seed=2"]
    assert main([*args, "generations=5", f"out={tmp_path / 'full'}"]) == 0
    assert main([*args, "generations=2", f"out={tmp_path / 'part'}"]) == 0
    assert main([f"resume={tmp_path / 'part'}", "generations=5"]) == 0
    assert _history(tmp_path / "part") == _history(tmp_path / "full")
    for name in ("best.json", "genomes/gen_0004.json"):
        assert _genome_data(tmp_path / "part" / name) == _genome_data(tmp_path / "full" / name)
    a = json.loads((tmp_path / "part" / "checkpoint.json").read_text())["state"]
    b = json.loads((tmp_path / "full" / "checkpoint.json").read_text())["state"]
    assert a == b


@pytest.mark.parametrize("algorithm", ["neat", "cmaes"])
def test_state_round_trip_in_process_leaves_global_random_alone(algorithm):
    """JSON state mid-run continues exactly; the caller's `random` is never disturbed."""
    cfg = _cfg("light", f"algorithm={algorithm}", "population=9", "generations=8")
    inputs = [f"ir{i}" for i in range(8)] + [f"ls{i}" for i in range(8)]

    def fitness(genomes, seed):
        r = np.random.default_rng(seed)
        return [sum(g.synapses.values()) + g.n_hidden + r.normal() for g in genomes]

    random.seed(123)
    before = random.getstate()
    a = create_algorithm(cfg, inputs, OUTPUTS)
    assert a.population_size == 9
    seen, state = [], None
    for k in range(6):
        seed, genomes = a.ask()
        seen.append([g.to_dict() for g in genomes])
        a.tell(fitness(genomes, seed))
        if k == 2:
            state = json.loads(json.dumps(a.state_dict()))
    assert random.getstate() == before
    b = restore_algorithm(cfg, state)
    for k in range(3, 6):
        seed, genomes = b.ask()
        assert [g.to_dict() for g in genomes] == seen[k]
        b.tell(fitness(genomes, seed))
    assert json.dumps(b.state_dict()) == json.dumps(a.state_dict())


def _wait_for_generation(ck: Path, generation: int, proc: subprocess.Popen,
                         limit: float = 120) -> None:
    t0 = time.time()
    while time.time() - t0 < limit:
        if proc.poll() is not None:
            pytest.fail(f"evolve ended early: {proc.stderr.read()}")
        try:
            if json.loads(ck.read_text())["generation"] >= generation:
                return
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    pytest.fail("no checkpoint appeared")


def _kill_9_after(args: list[str], out: Path, generation: int, pause: float = 0.0) -> int:
    """Start evolve with `args` into `out`, kill -9 it once its checkpoint stands at
    `generation` (after `pause` s); return the generation its checkpoint holds then."""
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", *args, f"out={out}"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    _wait_for_generation(out / "checkpoint.json", generation, proc)
    time.sleep(pause)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    return int(json.loads((out / "checkpoint.json").read_text())["generation"])


def test_neat_resume_after_kill_9(tmp_path):
    args = ["task=obstacle", "algorithm=neat", "population=10", "steps=400", "log=none",
            "workers=1", "generations=5"]
    assert main([*args, f"out={tmp_path / 'full'}"]) == 0
    out = tmp_path / "killed"
    done = _kill_9_after(args, out, 2, pause=0.2)  # into the next generation
    assert done < 5, "the run finished before it could be killed"
    assert main([f"resume={out}"]) == 0
    assert _history(out) == _history(tmp_path / "full")
    assert _genome_data(out / "best.json") == _genome_data(tmp_path / "full" / "best.json")


# -- fairness: the same episode seeds ----------------------------------------------------------

def test_resume_reads_episode_seeds_from_the_checkpoint_not_the_folder(tmp_path):
    """A NEAT run made with episodes_from=RUN resumes after kill -9 when RUN has moved away:
    its episode seeds are in the checkpoint (the folder may be named relative to another
    working directory, as compare's runs are)."""
    src = tmp_path / "e"
    assert main([*SMALL, "generations=4", f"out={src}"]) == 0
    args = [*SMALL, "generations=4", "algorithm=neat", f"episodes_from={src}"]
    assert main([*args, f"out={tmp_path / 'full'}"]) == 0
    out = tmp_path / "killed"
    if _kill_9_after(args, out, 1) >= 4:
        pytest.skip("the run finished before it could be killed")
    src.rename(tmp_path / "moved")
    assert main([f"resume={out}"]) == 0
    assert _history(out) == _history(tmp_path / "full")

def test_episodes_from_gives_the_ens3_runs_episode_seeds(tmp_path):
    assert main([*SMALL, "generations=3", f"out={tmp_path / 'e'}"]) == 0
    for algorithm in ("neat", "cmaes"):
        out = tmp_path / algorithm
        assert main([*SMALL, "generations=3", f"algorithm={algorithm}",
                     f"episodes_from={tmp_path / 'e'}", f"out={out}"]) == 0
        col = [ln.split(",")[1] for ln in _history(out).decode().splitlines()]
        ref = [ln.split(",")[1] for ln in _history(tmp_path / "e").decode().splitlines()]
        assert col == ref
        lines = _history(out).decode().splitlines()
        k = lines[0].split(",").index("evaluations")
        evals = [int(ln.split(",")[k]) for ln in lines[1:]]
        assert evals == [10, 10, 10]  # population x generations, exactly


# -- the genomes in the fast evaluator and the composer task ---------------------------------

def _composer_fitness(task: str, overrides: list[str], genome: Genome, seed: int) -> float:
    env = ens3_mj.load(task, seed=seed, overrides=overrides)
    spec = env.task.spec
    ts = env.reset()
    net = Network(genome)
    net.reset()
    total = 0.0
    while not ts.last():
        action = net.step(network_inputs(spec, ts.observation["proximity"],
                                         ts.observation["light"]))
        ts = env.step(action)
        total += ts.reward
    return total


def _evolved_neat_genome(cfg: dict, inputs: list[str]) -> tuple[neat.DefaultGenome, neat.Config]:
    """A NEAT genome after some generations of library mutation: hidden nodes, recurrence."""
    algo = create_algorithm(cfg, inputs, OUTPUTS)
    for _ in range(12):
        _, genomes = algo.ask()
        algo.tell([g.n_hidden * 10.0 + g.n_synapses + 0.01 * k for k, g in enumerate(genomes)])
    best = max(algo.pop.population.values(), key=lambda g: len(g.nodes))
    return best, algo.config


@pytest.mark.parametrize(("task", "overrides", "seed"),
                         [("obstacle", ["steps=300"], 3), ("light", ["steps=200"], 5)])
def test_neat_and_cmaes_genomes_fast_equals_composer(task, overrides, seed):
    spec = load_spec(task, overrides)
    inputs = spec.input_labels
    cfg = _cfg(task, *overrides, "algorithm=neat", "population=12", "neat.node_add_prob=0.6",
               "variation.evolve_bias=true")
    ng, _ = _evolved_neat_genome(cfg, inputs)
    from_neat = neat_adapter.to_genome(ng, inputs, OUTPUTS)
    assert from_neat.n_hidden >= 1
    ccfg = _cfg(task, *overrides, "algorithm=cmaes", "population=6", "cmaes.hidden=3")
    cma = create_algorithm(ccfg, inputs, OUTPUTS)
    _, genomes = cma.ask()
    from_cma = genomes[0]
    assert from_cma.n_hidden == 3 and from_cma.n_synapses == len(synapse_keys(len(inputs), 2, 3))
    rollout = Rollout(spec)
    for genome in (from_neat, from_cma):
        fast = rollout.run(genome, seed).fitness
        assert fast == _composer_fitness(task, overrides, genome, seed)
        assert fast == LocalEvaluator(spec).evaluate([genome], seed)[0].fitness


def test_neat_network_semantics_match_ours():
    """neat-python's own RecurrentNetwork and our Network compute the same outputs from the
    converted genome (to rounding: neat sums in Python, we use one dot product)."""
    inputs = [f"ir{i}" for i in range(8)]
    cfg = _cfg("obstacle", "algorithm=neat", "population=12", "neat.node_add_prob=0.6",
               "variation.evolve_bias=true")
    ng, config = _evolved_neat_genome(cfg, inputs)
    ours = Network(neat_adapter.to_genome(ng, inputs, OUTPUTS))
    theirs = neat.nn.RecurrentNetwork.create(ng, config)
    ours.reset()
    xs = np.random.default_rng(0).uniform(0, 1, (60, 8))
    for x in xs:
        a = ours.step(x).copy()
        b = np.array(theirs.activate(list(x)))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert config.genome_config.activation_defs.get("ens3_tanh")(0.5) == math.tanh(0.5)


def test_encode_is_bit_exact():
    rs = np.random.RandomState(3)
    obj = {"a": np.array([np.nan, -0.0, 1e-310, np.inf]), "s": np.float64(0.1), "t": (1, None),
           "f": 1 / 3, "rng": rs.get_state()}
    back = decode(json.loads(json.dumps(encode(obj))))
    assert np.array_equal(back["a"], obj["a"], equal_nan=True)
    assert np.signbit(back["a"][1]) and back["s"] == obj["s"] and back["f"] == obj["f"]
    assert back["t"] == (1, None)
    rs2 = np.random.RandomState()
    rs2.set_state(back["rng"])
    assert rs2.randn() == rs.randn()


# -- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["algorithm=sgd"], "algorithm='sgd' unknown; use one of ens3, neat, cmaes"),
    (["algorithm=neat", "neat.conn_add_prob=high"], "neat.conn_add_prob='high' must be a"),
    (["algorithm=cmaes", "cmaes.hidden=-1"], "cmaes.hidden=-1 must be >= 0"),
    (["episodes_from=/tmp"], "episodes_from applies to algorithm=neat and cmaes"),
    (["algorithm=neat", "episodes_from=/nonexistent"], "history.csv not found"),
])
def test_bad_algorithm_input_one_line_exit_2(tmp_path, args, message):
    out = tmp_path / "never"
    r = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle", "log=none",
                        f"out={out}", *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert not out.exists()  # nothing half-written


# -- recording and replay, as for ENS3 ---------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["neat", "cmaes"])
def test_recording_and_replay(tmp_path, algorithm):
    import csv

    from rerun.chunk import RrdReader

    out = tmp_path / "run"
    assert main(["task=obstacle", "population=6", "steps=120", "workers=1", "generations=2",
                 f"algorithm={algorithm}", f"out={out}"]) == 0
    with (out / "history.csv").open(newline="") as fh:
        hist = list(csv.DictReader(fh))
    best = {}
    for ch in RrdReader(str(out / "recording.rrd")).stream():
        if ch.entity_path == "/evolution/fitness/best":
            rb = ch.to_record_batch()
            if "Scalars:scalars" in rb.schema.names:
                for g, v in zip(rb.column("generation").to_pylist(),
                                rb.column("Scalars:scalars").to_pylist(), strict=True):
                    if v is not None:
                        best[g] = v[0]
    assert [best[g] for g in sorted(best)] == [float(r["best_fitness"]) for r in hist]
    # the best of generation 1, replayed from its file on its episode seed, scores as logged
    genome = Genome.load(out / "genomes" / "gen_0001.json")
    replay = Rollout(load_spec("obstacle", ["steps=120"])).run(genome,
                                                                int(hist[1]["episode_seed"]))
    assert replay.fitness == float(hist[1]["best_task_fitness"])
    rrd = tmp_path / "replay.rrd"
    r = subprocess.run([sys.executable, "-m", "ens3_mj.replay", str(out), "generation=1",
                        f"out={rrd}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert rrd.stat().st_size > 0


def test_missing_library_is_one_line_naming_the_extra(monkeypatch):
    import importlib.util

    from ens3_mj.algorithms import check_algorithm
    from ens3_mj.errors import UserError

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "neat" else real(name, *a))
    with pytest.raises(UserError, match=r"pip install -e '\.\[compare\]'"):
        check_algorithm({"algorithm": "neat"})
