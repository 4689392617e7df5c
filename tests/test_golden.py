"""Golden run folders: a small fixed obstacle run and a light run must write, byte for byte, the
files committed in tests/golden/ (history.csv, every genome file, best.json, the checkpoint, the
config before its provenance block), also when the run is stopped and resumed half-way.

A refactor that claims "behaviour unchanged" is held to this. The golden files were written by
the code of main before the run-folder module existed (see tests/golden/README.md); regenerate
them only for a change that is meant to change the history, with
`ENS3_MJ_WRITE_GOLDEN=1 pytest tests/test_golden.py`, and say why in the commit.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from ens3_mj.evolve import main
from ens3_mj.rundir import HISTORY_COLUMNS, HistoryRow, RunDir, _csv

GOLDEN = Path(__file__).resolve().parent / "golden"
WRITE = os.environ.get("ENS3_MJ_WRITE_GOLDEN") == "1"
ARGS = ["seed=3", "population=8", "steps=150", "workers=1", "log=none"]
GENERATIONS = 4
TASKS = ["obstacle", "light"]


def _normalised(run: Path) -> dict[str, str]:
    """The run's files as text, with what differs between two identical runs replaced: the run
    id (time and random digits), the wall-clock timing kept in the checkpoint and the
    provenance block of config.yaml (versions, date, host)."""
    best = json.loads((run / "best.json").read_text())
    run_id = best["meta"]["run_id"]
    assert isinstance(run_id, str) and run_id.startswith(run.name + "-")

    def text(rel: str) -> str:
        return (run / rel).read_text().replace(run_id, "RUN_ID")

    files = {rel: text(rel) for rel in ["history.csv", "best.json", "best_train.json"]}
    for p in sorted((run / "genomes").glob("gen_*.json")):
        files[f"genomes/{p.name}"] = text(f"genomes/{p.name}")
    ck = json.loads((run / "checkpoint.json").read_text())
    assert [t["generation"] for t in ck["timing"]] == list(range(GENERATIONS))
    ck["timing"] = "WALL_CLOCK"
    files["checkpoint.json"] = json.dumps(ck, allow_nan=False)
    config = text("config.yaml")
    assert "\nprovenance:\n" in config
    files["config.yaml"] = config.split("\nprovenance:\n")[0] + "\n"
    timing = (run / "timing.csv").read_text().splitlines()
    assert timing[0] == "generation,wall_s,evals_per_s" and len(timing) == GENERATIONS + 1
    assert (run / ".lock").is_file()
    return files


def _golden(task: str) -> dict[str, str]:
    root = GOLDEN / task
    return {str(p.relative_to(root)): p.read_text() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("task", TASKS)
def test_run_writes_the_golden_files(task):
    run = Path("run")  # relative (the test's own folder): config.yaml's out is the same each time
    assert main([f"task={task}", *ARGS, f"generations={GENERATIONS}", f"out={run}"]) == 0
    got = _normalised(run)
    if WRITE:
        for rel, text in got.items():
            (GOLDEN / task / rel).parent.mkdir(parents=True, exist_ok=True)
            (GOLDEN / task / rel).write_text(text)
    want = _golden(task)
    assert sorted(got) == sorted(want)
    for rel in want:
        assert got[rel] == want[rel], f"{task}: {rel} differs from tests/golden/{task}/{rel}"


@pytest.mark.parametrize("task", TASKS)
def test_resumed_run_writes_the_golden_files(task):
    run = Path("run")
    assert main([f"task={task}", *ARGS, "generations=2", f"out={run}"]) == 0
    assert main([f"resume={run}", f"generations={GENERATIONS}"]) == 0
    got, want = _normalised(run), _golden(task)
    # the resumed config.yaml says generations=4 as the uninterrupted one does
    assert sorted(got) == sorted(want)
    for rel in want:
        assert got[rel] == want[rel], f"{task} resumed: {rel} differs from tests/golden/{task}"


def test_pool_run_writes_the_golden_files():
    """Two pool workers (persistent processes, each its share of the genomes) write the same
    files as the one-process run: a history depends on the seed and config, never on the
    worker count. config.yaml differs only in its `workers:` line."""
    run = Path("run")
    args = [a for a in ARGS if not a.startswith("workers=")] + ["workers=2"]
    assert main(["task=obstacle", *args, f"generations={GENERATIONS}", f"out={run}"]) == 0
    got, want = _normalised(run), _golden("obstacle")
    assert "\nworkers: 1\n" in want["config.yaml"] and "\nworkers: 2\n" in got["config.yaml"]
    got["config.yaml"] = got["config.yaml"].replace("\nworkers: 2\n", "\nworkers: 1\n")
    assert sorted(got) == sorted(want)
    for rel in want:
        assert got[rel] == want[rel], f"workers=2: {rel} differs from tests/golden/obstacle/{rel}"


@pytest.mark.parametrize("task", TASKS)
def test_rundir_reads_back_the_golden_run(task):
    """The typed readers give back exactly what the golden files hold: history rows that
    write the same history.csv again, the genomes, the best, the checkpoint, the config."""
    run = Path("run")
    assert main([f"task={task}", *ARGS, f"generations={GENERATIONS}", f"out={run}"]) == 0
    rd, golden = RunDir(run), GOLDEN / task
    hist = rd.read_history()
    assert all(isinstance(h, HistoryRow) for h in hist)
    assert [h.generation for h in hist] == list(range(GENERATIONS))
    assert _csv(HISTORY_COLUMNS, [h.as_row() for h in hist]) == (golden / "history.csv").read_text()
    ck = rd.load_checkpoint()
    assert ck["history"] == [h.as_row() for h in hist] and ck["generation"] == GENERATIONS
    assert rd.checkpoint_data() == ck
    assert list(rd.columns()["best_fitness"]) == [h.best_fitness for h in hist]
    assert rd.wall_seconds() > 0 and len(rd.read_timing()) == GENERATIONS
    assert rd.generations() == list(range(GENERATIONS))
    for g in rd.generations():
        want = json.loads((golden / "genomes" / f"gen_{g:04d}.json").read_text())
        got = rd.genome(g)
        assert {k: v for k, v in got.to_dict().items() if k != "meta"} == {
            k: v for k, v in want.items() if k != "meta"}
        assert got.meta["generation"] == g
        assert got.meta["fitness"] == hist[g].best_fitness
    best = json.loads((golden / "best.json").read_text())
    assert {k: v for k, v in rd.best().to_dict().items() if k != "meta"} == {
        k: v for k, v in best.items() if k != "meta"}
    # best.json: the best by validation score; best_train.json: the highest training score
    assert best["meta"]["fitness"] == max(h.val_fitness for h in hist) == ck["best"]["fitness"]
    assert best["meta"]["selected_by"] == "validation"
    train = json.loads((golden / "best_train.json").read_text())
    assert train["meta"]["fitness"] == max(h.best_fitness for h in hist) == ck["best_train"][
        "fitness"]
    cfg = rd.load_config()
    assert cfg["task"] == task and cfg["generations"] == GENERATIONS
    assert rd.provenance["run_id"].startswith("run-") and "provenance" not in cfg
    assert rd.saved_config()["provenance"]["run_id"] == rd.provenance["run_id"]
    assert rd.lock_file.is_file()
