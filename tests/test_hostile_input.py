"""Hostile input, round three (issue 26): command-line shapes, worlds that make no sense,
numbers and YAML that no run writes, and SIGTERM / SIGHUP, each ending in one line and exit 2
(or the signal's code) with nothing lost."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ens3_mj
from ens3_mj.errors import run_guarded
from ens3_mj.evolve import main

GOLDEN = Path(__file__).resolve().parent / "golden" / "obstacle"
SMALL = ["task=obstacle", "population=4", "steps=20", "generations=1", "log=none",
         "workers=1"]


def _refused(argv: list[str], capsys) -> str:
    code = run_guarded(main, argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("arg, words", [
    ("seed=${seed}", "values are literal"),
    ("seed=${oc.env:NOPE}", "values are literal"),
    ("=5", "is not a config key"),
    ("x" * 100_000 + "=1", "is not a config key"),
    ("seed=1 seed=2", "seed is given twice"),
    ("task=light task=obstacle", "task is given twice"),
    ("hydra.run.dir=X", "does nothing in ens3-mj"),
    ("robot.noise.motor=0.1,0.2", "gives several values"),
    ("seed=0,x", "lists whole numbers"),
    ("seed=1,1", "different seeds"),
    ("populaton=5", "did you mean population?"),
    ("robot.nosie.motor=0.1", "did you mean robot.noise.motor?"),
    ("arena.lamps=[]", None),  # obstacle has none: fine
])
def test_command_line_shapes(tmp_path, capsys, arg, words):
    argv = [*SMALL, *arg.split(" "), f"out={tmp_path / 'run'}"]
    if words is None:
        assert run_guarded(main, argv) == 0
        return
    line = _refused(argv, capsys)
    assert words in line and "--multirun" not in line, line
    assert not (tmp_path / "run" / "checkpoint.json").exists()


@pytest.mark.parametrize("args, words", [
    (["task=light", "arena.lamps=[]"], "needs a lamp"),
    (["task=obstacle", "inputs=[proximity,light]"], "no lamp"),
    (["task=obstacle", "inputs=[light]"], "inputs"),
    (["task=light", "arena.lamps=[{pos:[50,50]}]"], "outside the walls"),
    (["task=obstacle", "arena.obstacles=[{shape:cylinder,pos:[0.6,0],radius:0.05}]"],
     "outside the walls"),
    (["task=light_moving", "arena.lamp_motion={radius:0.6,period:10}"], "outside the walls"),
])
def test_worlds_that_make_no_sense(tmp_path, capsys, args, words):
    line = _refused([*args, "population=4", "steps=20", "log=none", f"out={tmp_path / 'r'}"],
                    capsys)
    assert words in line, line


def test_env_step_takes_exactly_two_finite_signals():
    env = ens3_mj.load("obstacle", seed=0, overrides=["steps=5"])
    env.reset()
    for bad in (0.5, [0.1, 0.2, 0.3], [[0.1, 0.2]], "ab", [0.1, float("nan")]):
        with pytest.raises(ValueError, match="motor signals"):
            env.step(bad)
    env.step([0.5, -0.5])


def _golden_copy(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(GOLDEN, run)
    return run


def test_numbers_no_run_writes_are_refused(tmp_path, capsys):
    d = json.loads((GOLDEN / "best.json").read_text())
    big = dict(d, synapses=[dict(d["synapses"][0], weight=int("9" * 401)), *d["synapses"][1:]])
    f = tmp_path / "big.json"
    f.write_text(json.dumps(big))
    from ens3_mj.ens3.genome import Genome
    from ens3_mj.errors import UserError

    with pytest.raises(UserError, match="401-digit"):
        Genome.load(f)
    f.write_text(json.dumps(d).replace('"weight": ', '"weight": 1e400, "w": ', 1))
    with pytest.raises(UserError, match="beyond the range"):
        Genome.load(f)
    f.write_text(json.dumps(dict(d, next_id=10**30)))
    with pytest.raises(UserError, match="next_id"):
        Genome.load(f)


def test_config_yaml_with_an_alias_bomb_or_a_python_tag_is_refused_at_once(tmp_path, capsys):
    run = _golden_copy(tmp_path)
    text = (run / "config.yaml").read_text()
    bomb = 'a: &a ["x","x","x","x","x","x","x","x","x"]\n' + "".join(
        f"{c}: &{c} [" + ",".join([f"*{p}"] * 9) + "]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True))
    (run / "config.yaml").write_text(bomb + text)
    t0 = time.monotonic()
    assert "anchor or alias" in _refused([f"resume={run}"], capsys)
    assert time.monotonic() - t0 < 1.0
    (run / "config.yaml").write_text('x: !!python/object/apply:os.system ["echo pwned"]\n'
                                     + text)
    assert "not a valid config" in _refused([f"resume={run}"], capsys)
    (run / "config.yaml").write_text(text.replace("seed: 3", "seed: ${oc.env:HOME}"))
    assert "interpolation" in _refused([f"resume={run}"], capsys)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_stop_evolve_like_ctrl_c(tmp_path, sig, code):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
                             "population=10", "steps=400", "log=none", "workers=1",
                             "generations=50", f"out={out}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ck = out / "checkpoint.json"
    t0 = time.time()
    while not (ck.is_file() and json.loads(ck.read_text() or "{}").get("generation", 0) >= 1):
        assert proc.poll() is None and time.time() - t0 < 120, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(sig)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == code, err
    assert "Traceback" not in err and f"resume={out}" in err
    assert f"stopped by {signal.Signals(sig).name}" in err
    done = json.loads(ck.read_text())["generation"]
    assert len((out / "history.csv").read_text().splitlines()) == done + 1


@pytest.mark.parametrize("edit, words", [
    (lambda ck: ck["best"].update(fitness=1e308), "best.fitness"),
    (lambda ck: ck.pop("config_sha256"), "config_sha256 is missing"),
    (lambda ck: ck["state"]["config"].update(population=10**9), "state.config.population"),
])
def test_a_checkpoint_cannot_disagree_with_its_run(tmp_path, capsys, edit, words):
    run = tmp_path / "run"
    args = [a for a in SMALL if not a.startswith("generations=")]
    assert run_guarded(main, [*args, "generations=2", f"out={run}"]) == 0
    capsys.readouterr()
    ck = json.loads((run / "checkpoint.json").read_text())
    edit(ck)
    (run / "checkpoint.json").write_text(json.dumps(ck))
    line = _refused([f"resume={run}", "generations=3"], capsys)
    assert words in line, line


@pytest.mark.parametrize("args, words", [
    (["robot.control_period=10", "robot.physics_timestep=1e-5"], "physics steps per control"),
    (["algorithm=cmaes", "cmaes.hidden=1000000"], "parameters, more than"),
])
def test_work_per_step_is_bounded_by_the_schema(tmp_path, capsys, args, words):
    t0 = time.monotonic()
    line = _refused(["task=obstacle", *args, "population=4", "steps=20", "log=none",
                     f"out={tmp_path / 'r'}"], capsys)
    assert words in line and time.monotonic() - t0 < 10, line


def _file_size_limit(limit: int):
    import resource

    def set_limit() -> None:  # in the child: writes beyond `limit` bytes fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return set_limit


def test_a_recording_past_the_file_size_limit_ends_in_one_line_and_resumes(tmp_path):
    """The recording's file writer dies mid-run (ulimit -f): one line that says what the
    recording holds and how to go on, exit 2 within the flush bound, no hang at exit; the
    checkpoint is intact and the same run resumes to its end."""
    out = tmp_path / "run"
    args = ["task=obstacle", "population=6", "generations=8", "steps=300", "workers=1",
            "log.replay_every=1", f"out={out}"]
    proc = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", *args],
                          preexec_fn=_file_size_limit(150_000), capture_output=True, text=True,
                          timeout=120)
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(errors) == 1 and "the recording stopped at" in errors[0], proc.stderr
    assert "file-size limit" in errors[0] and f"resume={out}" in errors[0]
    done = json.loads((out / "checkpoint.json").read_text())["generation"]
    assert 0 < done < 8  # it failed mid-run, after at least one checkpoint
    rows = (out / "history.csv").read_text().splitlines()
    assert len(rows) == done + 1  # header + one row per checkpointed generation
    r = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", f"resume={out}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    again = (out / "history.csv").read_text().splitlines()
    assert len(again) == 9 and again[:len(rows)] == rows
    assert (out / "recording_part2.rrd").stat().st_size > 0


@pytest.mark.parametrize("target", ["/proc/x.rrd", "FILE/x.rrd"])
def test_replay_into_an_unwritable_place_is_one_line_before_any_work(tmp_path, target):
    run = _golden_copy(tmp_path)
    target = target.replace("FILE", str(run / "best.json"))  # a path through a file
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "ens3_mj.replay", str(run), "starts=50",
                        f"out={target}"], capture_output=True, text=True, timeout=120)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: cannot write the recording {target}"), lines
    assert time.monotonic() - t0 < 30  # refused before 50 rollouts ran


def test_a_seed_sweep_runs_one_folder_per_seed_each_the_run_of_its_seed(tmp_path, capsys):
    """seed=0,1 (Hydra's sweep syntax) runs one folder per seed in sequence; each folder's
    history is the one a single run with that seed writes."""
    sweep = tmp_path / "sweep"
    argv = [a for a in SMALL if not a.startswith("generations")] + ["generations=2"]
    assert run_guarded(main, [*argv, "seed=range(0,2)", f"out={sweep}"]) == 0
    out = capsys.readouterr().out
    assert "seed sweep: 2 runs" in out and f"seed 1: {sweep / 'seed1'}" in out
    assert run_guarded(main, [*argv, "seed=1", f"out={tmp_path / 'one'}"]) == 0
    assert (sweep / "seed1" / "history.csv").read_bytes() == \
        (tmp_path / "one" / "history.csv").read_bytes()
    assert (sweep / "seed0" / "history.csv").read_bytes() != \
        (sweep / "seed1" / "history.csv").read_bytes()


def test_a_task_file_outside_the_package(tmp_path, capsys):
    """task=path/x.yaml composes a user's file with the package's tasks (here it builds on
    obstacle); the run folder's config.yaml is the whole config, so replay and resume work
    after the file is gone; a task: that is not the file's stem is one line."""
    f = tmp_path / "my_arena.yaml"
    f.write_text("defaults:\n  - obstacle\n  - _self_\nsteps: 40\n"
                 "arena: {obstacles: [{shape: cylinder, pos: [0.2, 0.2], radius: 0.04}]}\n")
    run = tmp_path / "run"
    assert run_guarded(main, [f"task={f}", "population=4", "generations=1", "log=none",
                              "workers=1", f"out={run}"]) == 0
    from ens3_mj.rundir import RunDir

    cfg = RunDir(run).load_config()
    assert cfg["task"] == "my_arena" and cfg["steps"] == 40 and cfg["experiment"] == "obstacle"
    assert len(cfg["arena"]["obstacles"]) == 1
    f.unlink()
    assert run_guarded(main, [f"resume={run}", "generations=2"]) == 0
    assert len((run / "history.csv").read_text().splitlines()) == 3
    capsys.readouterr()
    for text, words in (("task: other\n", "task: my_arena"), ("[1, 2]\n", "not a mapping")):
        f.write_text(text)
        assert words in _refused([f"task={f}", f"out={tmp_path / 'r2'}"], capsys)
    assert "not found" in _refused([f"task={tmp_path / 'nope.yaml'}"], capsys)
