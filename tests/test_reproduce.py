"""The reproduce command end to end on a tiny scale (quick=true): real evolution, real rollouts,
a report whose numbers come from the run directories it names."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

from ens3_mj.reproduce import main


def test_quick_reproduce_writes_report_figures_and_numbers_from_the_runs(tmp_path):
    runs, docs, report = tmp_path / "runs", tmp_path / "docs", tmp_path / "REPORT.md"
    docs.mkdir()
    (docs / "discussion.md").write_text("## What we learned\n\nhand-written notes\n")
    args = ["quick=true", "seeds=1", f"runs={runs}", f"docs={docs}", f"report={report}",
            "workers=1"]
    assert main(args) == 0
    text = report.read_text()
    for c in range(1, 8):
        assert f"## Claim {c}:" in text
    assert text.rstrip().endswith("hand-written notes")  # the discussion survives a rerun
    assert "obstacle seed 0:" in text and "light seed 0:" in text  # evolution wall times
    for fig in ("fig1_obstacle", "fig1_light", "fig2", "fig3", "fig4", "fig5", "fig6"):
        assert (docs / f"{fig}.png").stat().st_size > 5000
    results = json.loads((docs / "results.json").read_text())
    with open(runs / "obstacle-seed0" / "history.csv") as f:
        hist = list(csv.DictReader(f))
    assert len(hist) == 12
    rows = results["1"]["rows"]
    assert [r["run"] for r in rows[:2]] == ["reference: braitenberg_explorer",
                                            "reference: wall_follower"]
    (row,) = [r for r in rows if r.get("which") == "last"]
    assert len([r for r in rows if r.get("which") == "winner"]) == 1  # measured beside it
    assert row["best_F1"] == float(hist[-1]["best_task_fitness"])
    assert 0.0 <= row["coverage_short"] <= row["coverage_long"] <= 1.0
    assert row["starts"] == 2 and row["resembles"] in ("braitenberg_explorer", "wall_follower")
    assert "ideal sweep" in results["1"]["curves"] and "resemble" in results["1"]["metric"]
    claim6 = results["6"]["rows"]
    assert all(r["gens_with_bistable"].endswith(("/12", "/8")) for r in claim6)
    light = results["4"]["rows"][0]
    # claims 4 and 5 are measured on the light run's validated winner (best.json)
    won = json.loads((runs / "light-seed0" / "best.json").read_text())["meta"]
    assert won["selected_by"] == "validation"
    assert 0.0 <= light["reach_fraction"] <= 1.0 and light["generation"] == won["generation"]
    assert 0.0 <= light["backwards_share"] <= 1.0 and 0.03 <= light["F2_optimal_circle_m"] <= 0.3
    assert results["1"]["runs"] == [(runs / "obstacle-seed0").as_posix()]
    transfer = results["7"]["rows"]
    assert [r["run"] for r in transfer] == ["light-seed0", "obstacle-seed0"]
    assert all(r["starts"] == 2 and r["ratio_p10"] <= r["ratio_median"] <= r["ratio_p90"]
               for r in transfer)
    # a second call reuses the finished runs (no evolution) and keeps earlier claims
    before = (runs / "obstacle-seed0" / "history.csv").stat().st_mtime_ns
    assert main([*args, "claims=6"]) == 0
    assert (runs / "obstacle-seed0" / "history.csv").stat().st_mtime_ns == before
    assert "## Claim 7:" in report.read_text()
    # measure=false rewrites the report from results.json: an edited discussion shows, no
    # claim is measured again (results.json and the figures are left as they are)
    (docs / "discussion.md").write_text("## What we learned\n\nedited notes\n")
    kept = {p.name: p.stat().st_mtime_ns for p in docs.glob("fig*.png")}
    measured = json.loads((docs / "results.json").read_text())
    assert main([*args, "measure=false"]) == 0
    text = report.read_text()
    assert text.rstrip().endswith("edited notes")
    assert all(f"## Claim {c}:" in text for c in range(1, 8))
    assert {p.name: p.stat().st_mtime_ns for p in docs.glob("fig*.png")} == kept
    assert json.loads((docs / "results.json").read_text()) == measured
    # with nothing measured on the runs named, measure=false names the fix
    err = _one_line_exit_2(["quick=true", "seeds=1", f"runs={runs}",
                            f"docs={tmp_path / 'none'}", f"report={tmp_path / 'N.md'}",
                            "measure=false"])
    assert "drop measure=false" in err and not (tmp_path / "N.md").exists()
    err = _one_line_exit_2(["quick=true", "seeds=1", f"runs={tmp_path / 'empty'}",
                            f"docs={docs}", f"report={tmp_path / 'N.md'}", "measure=false"])
    assert "not a finished run" in err and not (tmp_path / "empty" / "obstacle-seed0").exists()
    # a corrupt results cache beside finished runs: one line, exit 2, nothing written
    bad = tmp_path / "bad_docs"
    bad.mkdir()
    (bad / "results.json").write_text('{"1": {"rows": [')  # cut short
    err = _one_line_exit_2(["quick=true", "seeds=1", f"runs={runs}", f"docs={bad}",
                            f"report={tmp_path / 'R.md'}", "workers=1", "claims=6"])
    assert "results.json is not valid JSON" in err
    assert not (tmp_path / "R.md").exists()  # nothing written


def _one_line_exit_2(args: list[str]) -> str:
    p = subprocess.run([sys.executable, "-m", "ens3_mj.reproduce", *args],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, args
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    return p.stderr


def test_bad_arguments_give_one_line_and_exit_2():
    for bad in ("seeds=three", "claims=9", "colour=red"):
        _one_line_exit_2([bad])


