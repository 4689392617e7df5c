"""The factor study end to end at a tiny scale: real evolution through evolve.run, real
measurements, STUDY.md whose numbers are those in the run folders, reuse on a rerun."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from ens3_mj.errors import UserError
from ens3_mj.paths import tasks_dir
from ens3_mj.study import Settings, bootstrap_median, load_grid, main, plans

GRID = """
seeds: 1
scale: tiny
scales:
  tiny:
    obstacle: {generations: 3, population: 4, steps: 60}
    light: {generations: 2, population: 4, steps: 60}
    measure: {horizons: [60, 150], starts: 2, light_starts: 2, dark_starts: 2,
              dark_steps: 100, transfer_starts: 2, transfer_duration: 0.5}
cells:
  default: {}
  nerd_selection: {set: {selection.method: nerd_poisson, selection.pressure: 1.0}}
"""


def test_tiny_study_writes_the_run_folders_numbers_and_reuses_finished_runs(tmp_path):
    (tmp_path / "grid.yaml").write_text(GRID)
    args = [f"grid={tmp_path / 'grid.yaml'}", f"runs={tmp_path / 'runs'}",
            f"report={tmp_path / 'STUDY.md'}", f"docs={tmp_path / 'docs'}", "workers=1"]
    assert main(args) == 0
    text = (tmp_path / "STUDY.md").read_text()
    assert "**Scale: tiny**" in text and (tmp_path / "docs" / "study.png").stat().st_size > 5000
    data = json.loads((tmp_path / "STUDY.json").read_text())
    for cell in ("default", "nerd_selection"):
        assert f"| {cell} | 1 |" in text
        for exp in ("obstacle", "light"):
            run = tmp_path / "runs" / cell / f"{exp}-seed0"
            ck = json.loads((run / "checkpoint.json").read_text())
            assert ck["generation"] == (3 if exp == "obstacle" else 2)
            metrics = json.loads((run / "study_metrics.json").read_text())["metrics"]
            row = data["rows"][cell]["0"]
            for k, v in metrics.items():
                assert row[k] == v, (cell, exp, k)
        with open(tmp_path / "runs" / cell / "obstacle-seed0" / "history.csv") as f:
            best = float(list(csv.DictReader(f))[-1]["best_task_fitness"])
        assert data["rows"][cell]["0"]["best_F1"] == best
        assert data["summary"][cell]["best_F1"] == [best, best, best]  # one seed
        assert f"| {best:.0f} [{best:.0f}, {best:.0f}] |" in text
    cfg = (tmp_path / "runs" / "nerd_selection" / "light-seed0" / "config.yaml").read_text()
    assert "method: nerd_poisson" in cfg and "pressure: 1.0" in cfg
    # the references and the ceiling are in the report
    assert "braitenberg_explorer" in text and "wall_follower" in text and "Ceiling" in text
    # a rerun evolves and measures nothing again
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "runs").rglob("*")
              if p.name in ("history.csv", "study_metrics.json", "references.json")}
    assert len(stamps) == 10
    assert main(args) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())
    assert json.loads((tmp_path / "STUDY.json").read_text())["rows"] == data["rows"]
    # the hand-written reading of the numbers (docs/discussion.md) is kept across reruns
    assert "## What the study says" not in text
    (tmp_path / "docs" / "discussion.md").write_text("## What the study says\n\nnotes\n")
    assert main(args) == 0
    assert (tmp_path / "STUDY.md").read_text().endswith("## What the study says\n\nnotes\n")
    # a folder evolved with another config is not silently reused
    (tmp_path / "grid2.yaml").write_text(GRID.replace("generations: 3, population: 4",
                                                      "generations: 3, population: 5"))
    with pytest.raises(UserError, match="was evolved with another config"):
        main([f"grid={tmp_path / 'grid2.yaml'}", *args[1:]])


def _one_line_exit_2(args: list[str], cwd) -> str:
    p = subprocess.run([sys.executable, "-m", "ens3_mj.study", *args], capture_output=True,
                       text=True, timeout=120, cwd=cwd)
    assert p.returncode == 2, (args, p.stderr)
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    return p.stderr


def test_unknown_keys_and_bad_arguments_are_refused_in_one_line(tmp_path):
    bad = GRID.replace("default: {}", "default: {set: {robot.no_such_key: 1}}")
    (tmp_path / "bad.yaml").write_text(bad)
    err = _one_line_exit_2([f"grid={tmp_path / 'bad.yaml'}", f"runs={tmp_path / 'runs'}",
                            f"report={tmp_path / 'S.md'}"], tmp_path)
    assert "unknown config key 'robot.no_such_key'" in err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "S.md").exists()
    (tmp_path / "grid.yaml").write_text(GRID)
    for args, says in ((["colour=red"], "unknown key 'colour'"), (["seeds=two"], "seeds="),
                       (["cells=nope"], "cell 'nope' is not in"),
                       (["scale=huge"], "scale='huge' unknown")):
        assert says in _one_line_exit_2([f"grid={tmp_path / 'grid.yaml'}", *args], tmp_path)


def test_the_shipped_grid_holds_every_factor_and_plans_runs():
    grid = load_grid(tasks_dir() / "_study.yaml")
    cells = set(grid["cells"])
    assert {"default", "ir_measured", "ir_ksim", "ir_roadnarrows", "motor_noise_off",
            "latency_0", "latency_1", "bias_evolved", "cluttered", "nerd_rates",
            "nerd_selection", "old_world"} <= cells
    s = Settings(cells=["default", "cluttered", "nerd_rates", "bias_evolved"], seeds=3)
    ps = plans(grid, s)
    assert len(ps) == 3 * 2 + 3 + 3 * 2 + 3
    clutter = [p for p in ps if p.cell == "cluttered"]
    assert {p.task for p in clutter} == {"obstacle_cluttered"}
    assert any("variation.chain=nerd" in p.overrides for p in ps if p.cell == "nerd_rates")
    assert all("generations=80" in p.overrides for p in ps if p.experiment == "obstacle")


def test_bootstrap_median_interval():
    assert bootstrap_median([4.0]) == (4.0, 4.0, 4.0)
    med, lo, hi = bootstrap_median([1.0, 2.0, 3.0, 10.0, 11.0])
    assert med == 3.0 and 1.0 <= lo <= med <= hi <= 11.0 and lo < hi
    assert bootstrap_median([1.0, 2.0, 3.0]) == bootstrap_median([1.0, 2.0, 3.0])  # fixed seed


def test_the_cluttered_arena_is_a_task_with_many_small_bricks():
    import numpy as np

    from ens3_mj.analysis import exploration, free_cells, reference
    from ens3_mj.config import load_spec

    spec = load_spec("obstacle_cluttered", ["steps=300"])
    bricks = spec.arena["obstacles"]
    assert len(bricks) == 18 and all(b["size"] == [0.03, 0.015] for b in bricks)
    assert 200 < len(free_cells(spec.arena)) < 0.85 * len(free_cells({"size": 1.0}))
    ex = exploration(reference("braitenberg_explorer"), spec, starts=3, horizons=(300, 900))
    assert all(e.coverage[1] > e.coverage[0] > 0 for e in ex)
    assert float(np.median([e.clearance for e in ex])) < 0.1


def test_the_paper_scale_check_measures_and_evolves_as_the_grid():
    """tasks/_study_paper.yaml's claim that its cells are measured and evolved as the grid's:
    the same measure block, the same paper scale, the same old-world overrides."""
    grid = load_grid(tasks_dir() / "_study.yaml")
    paper = load_grid(tasks_dir() / "_study_paper.yaml")
    assert paper["measure"] == grid["measure"]
    assert paper["scales"]["paper"] == grid["scales"]["paper"]
    assert paper["cells"]["old_world"]["set"] == grid["cells"]["old_world"]["set"]
    assert paper["cells"]["default"] == grid["cells"]["default"] == {}


def test_plan_is_a_dry_run_and_equal_cells_share_their_runs(tmp_path, capsys):
    grid = GRID.replace("default: {}", "default: {}\n  same: {set: {robot.latency_steps: 1}}")
    (tmp_path / "grid.yaml").write_text(grid)
    runs = tmp_path / "runs"
    args = [f"grid={tmp_path / 'grid.yaml'}", f"runs={runs}", "plan=true", "workers=1",
            f"report={tmp_path / 'STUDY.md'}", f"docs={tmp_path / 'docs'}"]
    assert main(args) == 0
    out = capsys.readouterr().out
    lines = [ln.strip() for ln in out.splitlines()]
    # latency_steps: 1 is the default: the cell is the default cell's runs, not new ones
    same = [ln for ln in lines if ln.startswith("same (= cell default) obstacle seed 0")]
    assert same and same[0].endswith("no finished run here to time it by")
    assert (runs / "default" / "obstacle-seed0").as_posix() in same[0]
    assert any(ln.startswith("nerd_selection light seed 0: evolve") for ln in lines)
    assert out.splitlines()[-1].startswith("to evolve: ")
    assert not runs.exists() and not (tmp_path / "STUDY.md").exists()  # nothing was made


def test_committed_results_get_no_new_runs_unasked(tmp_path, monkeypatch):
    from ens3_mj import study
    from ens3_mj.errors import UserError

    monkeypatch.setattr(study, "COMMITTED", tmp_path / "results")
    (tmp_path / "grid.yaml").write_text(GRID)
    args = [f"grid={tmp_path / 'grid.yaml'}", f"runs={tmp_path / 'results' / 'study'}",
            "workers=1", f"report={tmp_path / 'STUDY.md'}", f"docs={tmp_path / 'docs'}"]
    with pytest.raises(UserError, match="holds committed results and 4 runs would be evolved"):
        main(args)
    assert not (tmp_path / "results").exists()
