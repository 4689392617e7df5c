"""The evolve command: real evolution, determinism, resume (also after kill -9), bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import last_wins

from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.evaluation import Rollout
from ens3_mj.evolve import main

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["task=obstacle", "population=10", "steps=150", "log=none"]


def _run(out: Path, *extra: str) -> int:
    return main([*SMALL, f"out={out}", *extra])


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ens3_mj.evolve", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_short_obstacle_evolution_improves(tmp_path):
    out = tmp_path / "run"
    assert main(["task=obstacle", "population=12", "generations=10", "steps=200", "workers=1",
                 "log=none", "seed=1", f"out={out}"]) == 0
    hist = (out / "history.csv").read_text().splitlines()
    assert len(hist) == 11 and hist[0].startswith("generation,")
    # Judge on common ground: the first and the last best genome from the same 4 starts.
    rollout = Rollout(load_spec("obstacle", ["steps=200"]))
    first = Genome.load(out / "genomes" / "gen_0000.json")
    last = Genome.load(out / "best.json")
    seeds = [101, 102, 103, 104]
    f_first = np.mean([rollout.run(first, s).fitness for s in seeds])
    f_last = np.mean([rollout.run(last, s).fitness for s in seeds])
    assert f_last > f_first + 20, (f_first, f_last)
    for name in ("config.yaml", "timing.csv", "checkpoint.json", "best.json"):
        assert (out / name).is_file()
    assert len(list((out / "genomes").glob("gen_*.json"))) == 10


def test_history_does_not_depend_on_worker_count(tmp_path):
    assert _run(tmp_path / "w1", "generations=3", "workers=1") == 0
    assert _run(tmp_path / "w2", "generations=3", "workers=2") == 0
    a = (tmp_path / "w1" / "history.csv").read_bytes()
    b = (tmp_path / "w2" / "history.csv").read_bytes()
    assert a == b


def test_resume_equals_uninterrupted(tmp_path):
    assert _run(tmp_path / "full", "generations=5", "workers=1") == 0
    assert _run(tmp_path / "part", "generations=2", "workers=1") == 0
    assert main([f"resume={tmp_path / 'part'}", "generations=5"]) == 0
    full = (tmp_path / "full" / "history.csv").read_bytes()
    assert (tmp_path / "part" / "history.csv").read_bytes() == full
    a, b = (json.loads((tmp_path / d / "best.json").read_text()) for d in ("part", "full"))
    # the same network, generation and fitness; only the run id (another run) differs
    assert a.pop("meta").pop("run_id") != b.pop("meta").pop("run_id")
    assert a == b


def _wait_for_generation(ck: Path, generation: int, proc: subprocess.Popen, limit: float = 120):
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


def test_resume_after_kill_9_mid_generation(tmp_path):
    args = ["task=obstacle", "population=10", "steps=400", "log=none", "workers=1",
            "generations=5"]
    assert main([*args, f"out={tmp_path / 'full'}"]) == 0
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", *args, f"out={out}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    _wait_for_generation(out / "checkpoint.json", 2, proc)
    time.sleep(0.2)  # into the next generation
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    done = json.loads((out / "checkpoint.json").read_text())["generation"]
    assert done < 5, "the run finished before it could be killed"
    assert main([f"resume={out}"]) == 0
    assert (out / "history.csv").read_bytes() == (tmp_path / "full" / "history.csv").read_bytes()


def test_ctrl_c_checkpoints_and_exits_cleanly(tmp_path):
    out = tmp_path / "int"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve",
                             *last_wins([*SMALL, "workers=1", "generations=50", "steps=400",
                                         f"out={out}"])],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for_generation(out / "checkpoint.json", 1, proc)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=30)[1]
    assert proc.returncode == 130
    assert "Traceback" not in err and f"resume={out}" in err
    ck = json.loads((out / "checkpoint.json").read_text())
    assert ck["generation"] >= 1
    assert len((out / "history.csv").read_text().splitlines()) == ck["generation"] + 1


@pytest.mark.parametrize("args, message", [
    (["task=swimming"], "unknown task 'swimming'; known tasks:"),
    (["task=light", "population=1"], "population=1 must be a whole number in [2,"),
    (["task=light", "seed=="], "bad override"),
    (["task=light", "nonsense=3"], "unknown key 'nonsense'"),
    (["resume=/nonexistent/run"], "holds no run"),
])
def test_bad_input_one_line_exit_2(args, message):
    # as after the README's main command: a finished default run folder exists in the cwd
    Path("runs/light-seed0").mkdir(parents=True)
    Path("runs/light-seed0/checkpoint.json").write_text("{}")
    r = _cli(*args, "log=none", timeout=60)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], r.stderr


def test_corrupt_checkpoint_and_invalid_genome_are_named(tmp_path):
    out = tmp_path / "run"
    assert _run(out, "generations=1", "workers=1") == 0
    ck = out / "checkpoint.json"
    good = ck.read_text()
    ck.write_text(good[: len(good) // 2])
    r = _cli(f"resume={out}")
    assert r.returncode == 2 and "checkpoint" in r.stderr and "corrupt" in r.stderr
    state = json.loads(good)
    state["state"]["population"][0]["genome"]["synapses"] = [
        {"source": 9, "target": 0, "weight": 1.0}]
    ck.write_text(json.dumps(state))
    r = _cli(f"resume={out}")
    assert r.returncode == 2 and "input" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_existing_run_is_not_overwritten(tmp_path):
    out = tmp_path / "run"
    assert _run(out, "generations=1", "workers=1") == 0
    before = (out / "history.csv").read_bytes()
    r = _cli(*SMALL, f"out={out}", "generations=1")
    assert r.returncode == 2 and f"resume={out}" in r.stderr
    assert (out / "history.csv").read_bytes() == before


def test_help_lists_keys_with_their_comments():
    r = _cli("task=obstacle", "--help")
    assert r.returncode == 0
    lines = r.stdout.splitlines()
    for key, comment in (("generations=200", ""), ("population=50", "target mean population"),
                         ("workers=0", "one per core"),
                         ("variation.p_delete_neuron=0.01", "per hidden neuron"),
                         ("variation.evolve_bias=false", "paper fixes every bias at zero")):
        line = next((ln for ln in lines if ln.strip().startswith(key)), None)
        assert line is not None, key
        assert comment in line, line


def test_run_dir_env_independent_of_cwd(tmp_path):
    # the package finds tasks/ and models/ from any working directory
    r = subprocess.run([sys.executable, "-c", "import ens3_mj; print(ens3_mj.known_tasks())"],
                       cwd=tmp_path, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert "obstacle" in r.stdout
