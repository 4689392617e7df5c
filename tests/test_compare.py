"""`python -m ens3_mj.compare` end to end at a tiny scale: real evolve runs of the three
algorithms, their final bests measured with the factor study's measures (real rollouts and
virtual-Khepera checks), COMPARISON.md from those numbers, and a rerun that neither evolves
nor measures again."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ens3_mj.analysis import bistable_elements, exploration
from ens3_mj.compare import METRICS_FILE, measure_block, measure_of, parse_args
from ens3_mj.config import TaskSpec
from ens3_mj.errors import UserError
from ens3_mj.paths import tasks_dir
from ens3_mj.rundir import RunDir
from ens3_mj.study import load_grid, measure_settings, winner

ROOT = Path(__file__).resolve().parents[1]
MEASURE = ["starts=2", "horizons=60,150", "dark_starts=1", "dark_steps=60", "transfer=0.3",
           "transfer_starts=2"]
WANT = {"horizons": [60, 150], "starts": 2, "light_starts": 2, "dark_starts": 1,
        "dark_steps": 60, "transfer_starts": 2, "transfer_duration": 0.3}


def _compare(*args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ens3_mj.compare", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_compare_measures_with_the_study_and_reuses_runs_and_measurements(tmp_path):
    out = tmp_path / "cmp"
    args = [f"out={out}", "seeds=0", "steps=40", "generations=2", "population=4", *MEASURE,
            "workers=1"]  # one seed: the suite's time (seeds are the study's business)
    r = _compare(*args)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("running ") == 6 and r.stdout.count("measuring ") == 6
    md = (out / "COMPARISON.md").read_text()
    for text in ("**Scale:** obstacle: population 4 x 2 generations x 40 steps, a budget of 8 "
                 "evaluations per run", "**Command:** `python -m ens3_mj.compare out=",
                 " ".join(MEASURE), "## obstacle", "## light", "coverage 60", "coverage 150",
                 "collisions / 2", "gens with bistable", "longest persistence (gens)",
                 "light ring radius m", "dark radius m", "dark radius ablated m",
                 "transfer ratio", "wall time per run (s)", "fig_fitness.png", "fig_size.png",
                 json.dumps(WANT, sort_keys=True)):
        assert text in md, text
    for algo in ("ens3", "neat", "cmaes"):
        assert md.count(f"| {algo} | 1 |") == 4  # fitness and claim tables of both tasks
    for fig in ("fig_fitness.png", "fig_size.png"):
        assert (out / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((out / "comparison.json").read_text())
    assert data["measure"] == WANT
    by = {s["run"]: s for s in data["runs"]}
    assert len(by) == 6
    for task in ("obstacle", "light"):
        for seed in (0,):
            e = (out / "runs" / f"{task}-ens3-seed{seed}" / "history.csv").read_text()
            for algo in ("ens3", "neat", "cmaes"):
                run = out / "runs" / f"{task}-{algo}-seed{seed}"
                s = by[run.name]
                if algo != "ens3":
                    assert s["evaluations"] == s["budget"] == 8  # population x generations
                    h = (run / "history.csv").read_text()
                    assert [ln.split(",")[1] for ln in h.splitlines()] == \
                        [ln.split(",")[1] for ln in e.splitlines()]  # the same episode seeds
                cache = json.loads((run / METRICS_FILE).read_text())
                assert cache["measure"] == WANT
                for k, v in cache["metrics"].items():
                    assert s["claims"][k] == v or (v != v and s["claims"][k] != s["claims"][k])
                c = s["claims"]
                rd = RunDir(run)
                # measured on the validated winner (best.json), as the study measures
                g, genome, _ = winner(run)
                assert c[f"generation_{task}"] == g and g in (0, 1)
                assert genome.to_dict() == rd.best().to_dict()
                # claim 6 counts the elements of the last generation's best (element_history)
                last = rd.genome(rd.generations()[-1])
                assert c["bistable_last"] == len(bistable_elements(last))
                assert 0.0 <= c["bistable_generations"] <= 1.0
                assert (c["bistable_population"] == c["bistable_population"]) == (algo == "ens3")
                assert len(c[f"transfer_{task}_p10_p90"]) == 2
                assert math.isfinite(c[f"transfer_{task}"])
                if task == "obstacle":
                    # the same numbers as the study's measure, from the winner
                    ex = exploration(genome, TaskSpec.from_config(rd.load_config()), 2,
                                     (60, 150))
                    assert c["coverage_long"] == float(np.median([x.coverage[1] for x in ex]))
                    assert c["collisions"] == sum(x.collided for x in ex) and c["starts"] == 2
                    row = next(ln for ln in md.splitlines() if ln.startswith(f"| {run.name} |"))
                    assert f"| {c['coverage_short']:.2f} | {c['coverage_long']:.2f} | " \
                        f"{c['collisions']} |" in row
                else:
                    assert c["ring_radius_m"] > 0 and "dark_radius_m" in c
    # a second call reuses every run and every measurement, and appends the discussion
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob(METRICS_FILE)}
    assert len(stamps) == 6
    (out / "discussion.md").write_text("## What the comparison says\n\nnotes\n")
    r2 = _compare(*args)
    assert r2.returncode == 0, r2.stderr
    assert "running " not in r2.stdout and r2.stdout.count("reusing ") == 12
    assert r2.stdout.count("reusing the measurement of ") == 6 and "measuring" not in r2.stdout
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())
    again = json.loads((out / "comparison.json").read_text())
    assert [{k: v for k, v in s.items() if k != "wall_s"} for s in again["runs"]] == \
        [{k: v for k, v in s.items() if k != "wall_s"} for s in data["runs"]]
    assert (out / "COMPARISON.md").read_text().endswith(
        "## What the comparison says\n\nnotes\n")
    # other measure settings measure again (transfer=0: none), on the same evolved runs
    r3 = _compare(f"out={out}", "tasks=obstacle", "seeds=0", "steps=40", "generations=2",
                  "population=4", *MEASURE[:-2], "transfer=0", "workers=1")
    assert r3.returncode == 0, r3.stderr
    assert "running " not in r3.stdout and r3.stdout.count("measuring ") == 3
    cache = json.loads((out / "runs" / "obstacle-neat-seed0" / METRICS_FILE).read_text())
    assert cache["measure"]["transfer_starts"] == 0
    assert cache["metrics"]["transfer_obstacle"] != cache["metrics"]["transfer_obstacle"]
    row = next(ln for ln in (out / "COMPARISON.md").read_text().splitlines()
               if ln.startswith("| neat | 1 |") and "n/m" in ln)
    assert row.rstrip().endswith("| n/m |")  # the transfer ratio: not measured
    # other evolution settings in the same folder: one line, exit 2
    r4 = _compare(f"out={out}", "seeds=0,1", "steps=41", "generations=2", "population=4",
                  "transfer=0", "workers=1", timeout=120)
    assert r4.returncode == 2 and "made with a different steps" in r4.stderr
    assert len(r4.stderr.strip().splitlines()) == 1


def test_the_measure_settings_are_the_studys_block_with_compares_keys():
    block = measure_settings(load_grid(tasks_dir() / "_study.yaml"), {})
    assert measure_block() == block
    # the coordinator's invocation on finished reduced-scale runs: the study's reduced block
    a = parse_args(["out=runs/compare-reduced", "generations=80", "population=40", "steps=2000",
                    "workers=1"])
    assert a.overrides == ["generations=80", "population=40", "steps=2000"]
    assert measure_of(a) == block
    assert block["horizons"] == [5000, 20000] and block["starts"] >= 10
    assert block["transfer_starts"] >= 10 and block["transfer_duration"] == 10.0
    m = measure_of(parse_args(["starts=3", "horizons=100,400", "transfer=2", "dark_steps=50"]))
    assert m == {**block, "starts": 3, "light_starts": 3, "horizons": [100, 400],
                 "transfer_duration": 2.0, "dark_steps": 50}
    for none in (["transfer=0"], ["transfer_starts=0"]):
        m = measure_of(parse_args(none))
        assert m["transfer_starts"] == 0 and m["transfer_duration"] == 0.0
    with pytest.raises(UserError, match="horizons=100 must be two step counts"):
        parse_args(["horizons=100"])
    with pytest.raises(UserError, match="the shorter first"):
        parse_args(["horizons=400,100"])


def test_bad_measure_keys_are_one_line_before_anything_runs(tmp_path):
    for arg, says in (("horizons=5000", "must be two step counts"),
                      ("starts=0", "starts=0 is out of range"),
                      ("transfer=-1", "transfer=-1 is out of range")):
        r = _compare(f"out={tmp_path / 'c'}", arg, timeout=120)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and says in lines[0], r.stderr
        assert "Traceback" not in r.stderr and not (tmp_path / "c").exists()


def test_help_documents_the_measure_keys_and_their_defaults():
    r = _compare("--help", timeout=120)
    assert r.returncode == 0, r.stderr
    for key in ("starts=", "horizons=", "dark_starts=", "dark_steps=", "transfer=",
                "transfer_starts=", "compare_metrics.json", "discussion.md"):
        assert key in r.stdout, key
    assert "measure settings by default (tasks/_study.yaml measure:): horizons=[5000, 20000]" \
        in r.stdout
