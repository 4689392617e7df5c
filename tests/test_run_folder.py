"""The run folder explains itself, never collides, and the commands are usable as a person
meets them: first line, progress, summary, provenance, genome metadata, file modes, --help in a
pipe, and the README's sequence (main command, then the suite) in a copy of the repository."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

import ens3_mj
from ens3_mj.ens3.genome import Genome
from ens3_mj.evolve import main
from ens3_mj.rundir import RunDir

ROOT = Path(__file__).resolve().parents[1]
TINY = ["task=light", "population=4", "steps=30", "workers=1", "log=none"]
PROGRESS = re.compile(r"^gen +(\d+) \( *(\d+)/(\d+)\)  best -?\d+\.\d  mean -?\d+\.\d  pop \d+  "
                      r"net best \d+ hidden / \d+ synapses  (?:val -?\d+\.\d  )?eval/s \d+\.\d  "
                      r"ETA \S+$")


def _evolve(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ens3_mj.evolve", *args], capture_output=True,
                          text=True, timeout=300, **kw)


def test_default_folder_is_never_reused(capsys):
    assert main([*TINY, "generations=1"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("ens3-mj evolve: run folder runs/light-seed0  |")
    history = Path("runs/light-seed0/history.csv").read_bytes()
    # the same command again, and one whose overrides change the experiment: new folders
    assert main([*TINY, "generations=1"]) == 0
    assert "run folder runs/light-seed0-2 " in capsys.readouterr().out.splitlines()[0]
    assert main([*TINY, "generations=1", "fitness.gamma=2"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "run folder runs/light-seed0-3 " in first and "overrides: " in first
    assert "fitness.gamma=2" in first
    assert Path("runs/light-seed0/history.csv").read_bytes() == history
    cfg = yaml.safe_load(Path("runs/light-seed0-3/config.yaml").read_text())
    assert cfg["fitness"]["gamma"] == 2 and cfg["out"] == "runs/light-seed0-3"
    assert sorted(p.name for p in Path("runs").iterdir()) == [
        "light-seed0", "light-seed0-2", "light-seed0-3"]


def test_runs_started_together_get_a_folder_each():
    Path("runs/light-seed0").mkdir(parents=True)  # an earlier run, or a folder made by hand
    procs = [subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", *TINY, "generations=1"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e for _, e in outs]
    named = sorted(o.splitlines()[0].split("run folder ")[1].split()[0] for o, _ in outs)
    assert named == ["runs/light-seed0-2", "runs/light-seed0-3"]
    ids = {yaml.safe_load(Path(d, "config.yaml").read_text())["provenance"]["run_id"]
           for d in named}
    assert len(ids) == 2 and not any(Path("runs/light-seed0").iterdir())


def test_run_prints_its_config_first_then_progress_and_a_summary_with_next_commands():
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", *TINY, "generations=2",
                             "log.rrd=true"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    first = proc.stdout.readline()
    first_s = time.perf_counter() - t0
    rest, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    print(f"first line after {first_s:.2f} s")  # measured: 0.5 s on an idle core
    assert first_s < 10
    assert first.startswith("ens3-mj evolve: run folder runs/light-seed0  |  task=light seed=0 "
                            "population=4 generations=2 steps=30 workers=1  |  overrides: ")
    lines = rest.splitlines()
    progress = [ln for ln in lines if ln.startswith("gen ")]
    assert [PROGRESS.match(ln).groups() for ln in progress] == [("0", "1", "2"),
                                                                ("1", "2", "2")], progress
    text = "\n".join(lines)
    best = json.loads(Path("runs/light-seed0/checkpoint.json").read_text())["best"]
    # the winner: validated on the fixed episodes (the default), its training score beside it
    assert (f"winner runs/light-seed0/best.json: validation score {best['fitness']:.1f} (mean "
            f"of 10 fixed episodes; training score {best['training_fitness']:.1f}) from "
            f"generation {best['generation']}" in text), text
    assert all(" val " in ln for ln in progress)
    assert "run folder runs/light-seed0: " in text and "summary.png" in text
    rec = next(ln for ln in lines if "open the recording:" in ln)
    assert rec.split()[-1] == "runs/light-seed0/recording.rrd"
    assert Path(rec.split()[-1]).is_file() and Path(rec.split()[-2]).name == "rerun"
    check = next(ln for ln in lines if "transfer check" in ln)
    assert "genome=runs/light-seed0/best.json task=light port=virtual" in check
    # the replay command it prints works as printed
    replay = next(ln for ln in lines if "replay the best:" in ln).split(":", 1)[1]
    r = subprocess.run(shlex.split(replay), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert Path("runs/light-seed0/replay_best.rrd").is_file()
    png = Path("runs/light-seed0/summary.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_provenance_genome_meta_and_file_modes(tmp_path):
    out = tmp_path / "run"
    r = _evolve(*TINY, "generations=2", f"out={out}", preexec_fn=lambda: os.umask(0o027))
    assert r.returncode == 0, r.stderr
    files = [p for p in out.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"config.yaml", "history.csv", "timing.csv",
                                       "checkpoint.json", "best.json", "gen_0000.json",
                                       "gen_0001.json", "summary.png"}
    modes = {p.name: oct(p.stat().st_mode & 0o777) for p in files}
    assert set(modes.values()) == {"0o640"}, modes  # 0666 less the umask, like any output
    prov = yaml.safe_load((out / "config.yaml").read_text())["provenance"]
    from importlib.metadata import version

    assert prov["ens3_mj"] == ens3_mj.__version__ and prov["mujoco"] == mujoco.__version__
    assert prov["numpy"] == np.__version__ and prov["dm_control"] == version("dm-control")
    assert prov["python"] == ".".join(map(str, sys.version_info[:3]))
    assert prov["host"] and prov["date"].startswith(time.strftime("%Y-", time.gmtime()))
    assert "ens3_mj.evolve" in prov["command"] and f"out={out}" in prov["command"]
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode == 0:
        assert prov["git_commit"].startswith(head.stdout.strip())
    run_id = prov["run_id"]
    assert run_id.startswith("run-")
    rows = [ln.split(",") for ln in (out / "history.csv").read_text().splitlines()]
    history = {int(row[0]): dict(zip(rows[0], row, strict=True)) for row in rows[1:]}
    for g in (0, 1):
        d = json.loads((out / "genomes" / f"gen_{g:04d}.json").read_text())
        assert d["version"] == 1
        meta = d["meta"]
        assert meta["run_id"] == run_id and meta["task"] == "light" and meta["seed"] == 0
        assert meta["generation"] == g
        assert meta["fitness"] == float(history[g]["best_fitness"])
        # the loader ignores the metadata: the same network with or without it
        del d["meta"]
        bare = Genome.from_dict(d)
        loaded = Genome.load(out / "genomes" / f"gen_{g:04d}.json")
        assert loaded.meta["generation"] == g
        loaded.meta = {}
        assert loaded == bare
    best = json.loads((out / "best.json").read_text())["meta"]
    ck = json.loads((out / "checkpoint.json").read_text())["best"]
    assert best["generation"] == ck["generation"] and best["fitness"] == ck["fitness"]
    # resume ignores the provenance block and keeps it, adding its own session
    assert "provenance" not in RunDir(out).load_config()
    assert main([f"resume={out}", "generations=3"]) == 0
    prov2 = yaml.safe_load((out / "config.yaml").read_text())["provenance"]
    assert prov2["run_id"] == run_id and prov2["date"] == prov["date"]
    assert len(prov2["resumed"]) == 1 and "resume=" in prov2["resumed"][0]["command"]
    assert json.loads((out / "genomes" / "gen_0002.json").read_text())["meta"]["run_id"] == run_id


def test_summary_png_is_skipped_with_one_note_without_matplotlib(tmp_path):
    argv = [*TINY, "generations=1", f"out={tmp_path / 'r'}"]
    code = ("import sys, runpy; sys.modules['matplotlib'] = None; "
            f"sys.argv = ['evolve', *{argv!r}]; "
            "runpy.run_module('ens3_mj.evolve', run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    notes = [ln for ln in r.stdout.splitlines() if "summary.png" in ln]
    assert len(notes) == 1 and "no summary.png (matplotlib is missing: pip install" in notes[0]
    assert not (tmp_path / "r" / "summary.png").exists()


def test_calibrate_plot_without_matplotlib_is_one_line_exit_2(tmp_path):
    code = ("import sys, runpy; sys.modules['matplotlib'] = None; "
            f"sys.argv = ['calibrate', 'plot={tmp_path / 'c.png'}']; "
            "runpy.run_module('ens3_mj.calibrate', run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install" in lines[0] and "matplotlib" in lines[0], r.stderr
    assert not (tmp_path / "c.png").exists()


COMMANDS = {  # command: a key comment its --help must show (from tasks/*.yaml)
    "ens3_mj.evolve": "master seed: start poses",
    "ens3_mj.replay": "IR proximity: measured",  # a world key (evolution's are left out)
    "ens3_mj.calibrate": "multiplicative, uniform +-10 %",
    "ens3_mj.reproduce": "deletion probabilities are raised",
    "ens3_mj.bench": "fitness cost per hidden neuron",
}


@pytest.mark.parametrize("module", list(COMMANDS))
def test_help_shows_the_yaml_comments_and_survives_a_closed_pipe(module):
    r = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and not r.stderr, r.stderr
    assert COMMANDS[module] in r.stdout
    if module == "ens3_mj.replay":  # its own out= only, none of evolution's keys
        assert "population=" not in r.stdout and r.stdout.count("  out=") == 1
    # the reader is gone before the command writes anything: no BrokenPipeError, exit 0
    proc = subprocess.Popen([sys.executable, "-m", module, "--help"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(120) == 0 and not err, err


def test_help_piped_to_head_ends_cleanly():
    r = subprocess.run(["bash", "-c", f"set -o pipefail; {shlex.quote(sys.executable)} -m "
                        "ens3_mj.evolve task=obstacle --help | head -3"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and not r.stderr, r.stderr
    assert len(r.stdout.splitlines()) == 3


def _copy_repository(dest: Path) -> Path:
    for name in ("ens3_mj", "tasks", "models", "tests", "docs"):
        shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns(
            "__pycache__", "runs", "*.rrd"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    return dest


def _readme_sequence(repo: Path, main_command: list[str]) -> None:
    """The README's two commands in order, in `repo`: the main command, then the tests that
    use the default run folder, which must pass with its runs/light-seed0 in place."""
    env = {**os.environ, "PYTHONPATH": str(repo)}
    r = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", *main_command], cwd=repo,
                       env=env, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (repo / "runs" / "light-seed0" / "best.json").is_file()
    history = (repo / "runs" / "light-seed0" / "history.csv").read_bytes()
    tests = ["tests/test_evolve.py::test_bad_input_one_line_exit_2",
             "tests/test_run_folder.py::test_default_folder_is_never_reused"]
    t = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests],
                       cwd=repo, env=env, capture_output=True, text=True, timeout=1800)
    assert t.returncode == 0, t.stdout[-3000:]
    assert "6 passed" in t.stdout, t.stdout[-2000:]
    # the suite left the user's run alone and made no other
    assert [p.name for p in (repo / "runs").iterdir()] == ["light-seed0"]
    assert (repo / "runs" / "light-seed0" / "history.csv").read_bytes() == history


def test_readme_main_command_then_the_suite(tmp_path):
    """Shortened main command (1 generation of 4 short episodes)."""
    _readme_sequence(_copy_repository(tmp_path / "repo"),
                     ["task=light", "generations=1", "population=4", "steps=30", "workers=1"])


@pytest.mark.slow
def test_readme_main_command_at_full_scale_then_the_suite(tmp_path):
    """The README's main command with its real population, episode length, workers and
    recording, only 3 of its 50 generations (a few minutes on 2 cores)."""
    _readme_sequence(_copy_repository(tmp_path / "repo"), ["task=light", "generations=3"])


def test_a_refused_start_leaves_no_default_folder_and_a_finished_resume_writes_nothing(
        tmp_path, capsys):
    # a run that ends before its first checkpoint (here a Ray address nobody answers) removes
    # the default folder it claimed, so the next run gets runs/light-seed0 as the README says
    from ens3_mj.errors import UserError

    os.chdir(tmp_path)

    with pytest.raises(UserError, match="no Ray cluster answers"):
        main([*TINY[:-1], "generations=1", "evaluator=ray", "ray_address=127.0.0.1:1"])
    assert not (tmp_path / "runs" / "light-seed0").exists()
    assert main([*TINY, "generations=1"]) == 0
    run = tmp_path / "runs" / "light-seed0"
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    capsys.readouterr()
    assert main(["resume=runs/light-seed0"]) == 0  # finished: nothing to run, nothing written
    assert "has finished its 1 generations; nothing to resume" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before
    assert not list(run.glob("recording_part*.rrd"))
