"""Bad input and faults, as a hostile user would try them (issue 14): each case runs the real
command line in a temporary folder and must end in exit 2 (or the documented code) with one
line on stderr naming the problem, no traceback, and no byte of an existing run changed."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import last_wins

from ens3_mj.config import compose, to_dict
from ens3_mj.ens3.genome import Genome
from ens3_mj.evaluation import DIE_ENV, LocalEvaluator, Rollout, worst_fitness
from ens3_mj.safety import LOCK_NAME

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["task=obstacle", "population=4", "steps=20", "workers=1", "log=none"]


def _cli(module: str, *args: str, timeout: float = 60, env: dict | None = None
         ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", f"ens3_mj.{module}", *last_wins(args)],
                          cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def _tree_hash(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != LOCK_NAME}


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    """One finished 2-generation run that every case gets a fresh copy of."""
    out = tmp_path_factory.mktemp("base") / "run"
    r = _cli("evolve", *SMALL, "generations=2", f"out={out}")
    assert r.returncode == 0, r.stderr
    return out


# -- setups: each edits the copy of the run before the command runs -------------------------

def _ck(run: Path) -> dict:
    return json.loads((run / "checkpoint.json").read_text())


def _put_ck(run: Path, edit: Callable[[dict], None], raw: str | None = None) -> None:
    ck = _ck(run)
    edit(ck)
    (run / "checkpoint.json").write_text(raw if raw is not None else json.dumps(ck))


def _ck_edit(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    return lambda run: _put_ck(run, edit)


def _set(path: str, value) -> Callable[[dict], None]:
    def edit(ck: dict) -> None:
        node = ck
        *head, last = path.split(".")
        for part in head:
            node = node[int(part)] if isinstance(node, list) else node[part]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return edit


def _ck_text(make: Callable[[str], str]) -> Callable[[Path], None]:
    def setup(run: Path) -> None:
        f = run / "checkpoint.json"
        f.write_text(make(f.read_text()))
    return setup


def _write(name: str, data: bytes | str) -> Callable[[Path], None]:
    def setup(run: Path) -> None:
        f = run / name
        f.write_bytes(data if isinstance(data, bytes) else data.encode())
    return setup


def _huge(name: str) -> Callable[[Path], None]:
    def setup(run: Path) -> None:
        with open(run / name, "r+b") as fh:
            fh.truncate(65 * 2**20)  # sparse: 65 MiB on paper, nothing on disk
    return setup


def _first_byte_ff(name: str) -> Callable[[Path], None]:
    def setup(run: Path) -> None:
        f = run / name
        data = bytearray(f.read_bytes())
        data[5] = 0xFF
        f.write_bytes(bytes(data))
    return setup


def _config_edit(old: str, new: str) -> Callable[[Path], None]:
    def setup(run: Path) -> None:
        f = run / "config.yaml"
        text = f.read_text()
        assert old in text
        f.write_text(text.replace(old, new, 1))
    return setup


def _genome_file(n_outputs: int = 2, hidden: int = 0, weight: float = 1.0) -> str:
    labels = [f"ir{i}" for i in range(8)]
    g = Genome.initial(labels, [f"m{k}" for k in range(n_outputs)])
    d = g.to_dict()
    nid = g.next_id
    d["hidden"] = [{"id": nid + k, "bias": 0.0} for k in range(hidden)]
    d["next_id"] = nid + hidden
    d["synapses"] = [{"source": 0, "target": 8, "weight": weight}]
    return json.dumps(d)


def _history_bad(run: Path) -> None:
    f = run / "history.csv"
    lines = f.read_text().splitlines()
    lines[1] = "x" + lines[1]
    f.write_text("\n".join(lines) + "\n")


def _pending(ck: dict) -> None:
    st = ck["state"]
    st["pending"] = {"episode_seed": "x", "genomes": [st["population"][0]["genome"]],
                     "protected": [True]}


def _pending_len(ck: dict) -> None:
    st = ck["state"]
    st["pending"] = {"episode_seed": 5, "genomes": [st["population"][0]["genome"]],
                     "protected": [True, False]}


def _deep(text: str) -> str:
    return "[" * 100_000 + "]" * 100_000


def _raw_nan(text: str) -> str:
    ck = json.loads(text)
    ck["best"]["fitness"] = float("nan")
    return json.dumps(ck)  # writes the token NaN (what an old ens3-mj could write)


def _raw_inf(text: str) -> str:
    ck = json.loads(text)
    ck["best"]["fitness"] = float("inf")
    return json.dumps(ck)


def _other_locker(run: Path) -> subprocess.Popen:
    """Another process holding the run's lock (as a running evolve does)."""
    code = ("import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT); "
            "fcntl.flock(fd, fcntl.LOCK_EX); os.ftruncate(fd, 0); os.write(fd, b'4242'); "
            "print('held', flush=True); "
            "time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code, str(run / LOCK_NAME)],
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


E, R = "evolve", "replay"
OUT = "out={run}"
LONG = "x" * 300

# (id, command, arguments, setup, expected exit code, text the one line must hold)
CASES: list[tuple] = [
    # -- config values (issue items 6-8): refused at load, before anything is written --------
    ("unknown-task", E, ["task=swimming", OUT], None, 2, "unknown task 'swimming'"),
    ("empty-task", E, ["task=", OUT], None, 2, "unknown task ''"),
    ("no-variation", E, [*SMALL, "~variation", OUT], None, 2, "lacks the key 'variation'"),
    ("schedule-5", E, [*SMALL, "schedule=5", OUT], None, 2, "schedule=5"),
    ("schedule-abc", E, [*SMALL, "schedule=[{generation:abc}]", OUT], None, 2,
     "schedule key 'abc'"),
    ("schedule-neg", E, [*SMALL, "schedule=[{generation:-3}]", OUT], None, 2, "schedule key"),
    ("schedule-bad-key", E, [*SMALL, "schedule=[{generation:3,p_fly:1}]", OUT], None, 2,
     "unknown key 'p_fly'"),
    ("control-period-abc", E, [*SMALL, "robot.control_period=abc", OUT], None, 2,
     "robot.control_period='abc' must be a finite number"),
    ("control-period-odd", E, [*SMALL, "robot.control_period=0.03", OUT], None, 2,
     "whole multiple"),
    ("noise-light-abc", E, [*SMALL, "robot.noise.light=abc", OUT], None, 2,
     "robot.noise.light='abc'"),
    ("noise-proximity-neg", E, [*SMALL, "robot.noise.proximity=-5", OUT], None, 2,
     "robot.noise.proximity=-5 must be a number in [0, 1]"),
    ("max-speed-0", E, [*SMALL, "robot.max_speed=0", OUT], None, 2, "robot.max_speed=0"),
    ("quantize-abc", E, [*SMALL, "robot.quantize_speed=abc", OUT], None, 2,
     "robot.quantize_speed='abc' must be true or false"),
    ("alpha-nan", E, ["task=light", "fitness.alpha=nan", OUT], None, 2,
     "fitness.alpha=nan must be a finite number"),
    ("gamma-inf", E, ["task=light", "fitness.gamma=inf", OUT], None, 2,
     "fitness.gamma=inf must be a finite number"),
    ("fitness-dead", E, ["task=light", "+fitness.delta=1", OUT], None, 2,
     "fitness.delta=1 is not a known key"),
    ("no-gamma", E, ["task=light", "~fitness.gamma", OUT], None, 2, "light fitness needs"),
    ("arena-neg", E, [*SMALL, "arena.size=-1", OUT], None, 2, "arena.size=-1 must be a number in"),
    ("arena-tiny", E, [*SMALL, "arena.size=0.05", OUT], None, 2,
     "arena.size=0.05 must be a number in"),
    ("arena-no-room", E, [*SMALL, "arena.size=0.12", OUT], None, 2, "leaves no room"),
    ("arena-abc", E, [*SMALL, "arena.size=abc", OUT], None, 2, "arena.size='abc'"),
    ("obstacle-shape", E, [*SMALL, "arena.obstacles=[{shape:foo}]", OUT], None, 2,
     "arena.obstacles[0].shape='foo' must be box or cylinder"),
    ("obstacle-no-size", E, [*SMALL, "arena.obstacles=[{shape:box,pos:[0,0]}]", OUT], None, 2,
     "lacks 'size'"),
    ("obstacle-radius", E, [*SMALL, "arena.obstacles=[{shape:cylinder,pos:[0,0],radius:-1}]",
                            OUT], None, 2, "arena.obstacles[0].radius=-1"),
    ("obstacle-pos", E, [*SMALL, "arena.obstacles=[{shape:cylinder,pos:[0],radius:0.1}]",
                         OUT], None, 2, "must be a pair of finite numbers"),
    ("obstacles-5", E, [*SMALL, "arena.obstacles=5", OUT], None, 2, "arena.obstacles=5"),
    ("lamp-pos", E, ["task=light", "arena.lamps=[{pos:[0]}]", OUT], None, 2,
     "arena.lamps[0].pos"),
    ("replay-every-abc", E, [*SMALL, "log.replay_every=abc", OUT], None, 2,
     "log.replay_every='abc' must be a whole number"),
    ("replay-every-neg", E, [*SMALL, "log.replay_every=-1", OUT], None, 2, "log.replay_every=-1"),
    ("log-rrd-abc", E, [*SMALL, "log.rrd=abc", OUT], None, 2, "log.rrd='abc'"),
    ("dead-key", E, [*SMALL, "+foo=1", OUT], None, 2, "unknown key 'foo' (it would be ignored)"),
    ("dead-nested-key", E, [*SMALL, "+robot.foo=1", OUT], None, 2, "unknown key 'robot.foo'"),
    ("steps-float", E, [*SMALL, "steps=1.7", OUT], None, 2, "steps=1.7 must be a whole number"),
    ("steps-0", E, [*SMALL, "steps=0", OUT], None, 2, "steps=0"),
    ("steps-huge", E, [*SMALL, "steps=1000000000", OUT], None, 2, "[1, 100000]"),
    ("collision-abc", E, [*SMALL, "terminate_on_collision=abc", OUT], None, 2,
     "terminate_on_collision='abc' must be true or false"),
    ("seed-2-40", E, [*SMALL, f"seed={2**40}", OUT], None, 2, f"seed={2**40} must be"),
    ("seed-neg", E, [*SMALL, "seed=-1", OUT], None, 2, "seed=-1"),
    ("population-1", E, [*SMALL, "population=1", OUT], None, 2, "population=1 must be"),
    ("population-huge", E, [*SMALL, "population=1000000000", OUT], None, 2, "[2, 10000]"),
    ("generations-0", E, [*SMALL, "generations=0", OUT], None, 2, "generations=0"),
    ("workers-1000", E, [*SMALL, "workers=1000", OUT], None, 2, "workers=1000 is more than"),
    ("workers-neg", E, [*SMALL, "workers=-1", OUT], None, 2, "workers=-1"),
    ("evaluator-foo", E, [*SMALL, "evaluator=foo", OUT], None, 2, "evaluator='foo' must be"),
    ("max-hidden-huge", E, [*SMALL, "variation.max_hidden=1000000", OUT], None, 2,
     "variation.max_hidden=1000000 must be at most 1000"),
    ("weight-bound-huge", E, [*SMALL, "variation.weight_bound=1e300", OUT], None, 2,
     "variation.weight_bound"),
    ("probability-2", E, [*SMALL, "variation.p_insert_neuron=2", OUT], None, 2, "probability"),
    ("sigma-nan", E, [*SMALL, "variation.sigma_weight=nan", OUT], None, 2, "finite number"),
    ("pressure-abc", E, [*SMALL, "selection.pressure=abc", OUT], None, 2, "selection.pressure"),
    ("cost-neg", E, [*SMALL, "costs.neuron=-1", OUT], None, 2, "costs.neuron=-1"),
    ("inputs-foo", E, [*SMALL, "inputs=[foo]", OUT], None, 2, "inputs=['foo']"),
    ("experiment-foo", E, [*SMALL, "experiment=swim", OUT], None, 2, "experiment='swim'"),
    ("out-empty", E, [*SMALL, "out="], None, 2, "out='' must be a non-empty string"),
    ("override-syntax", E, [*SMALL, "seed==", OUT], None, 2, "bad override"),
    ("override-unknown", E, [*SMALL, "nonsense=3", OUT], None, 2, "unknown key 'nonsense'"),
    ("option-unknown", E, ["--fast", OUT], None, 2, "unknown option '--fast'"),
    # -- the run folder ----------------------------------------------------------------------
    ("existing-run", E, [*SMALL, OUT], None, 2, "already holds a run"),
    ("out-is-file", E, [*SMALL, "out={run}/history.csv"], None, 2, "cannot use"),
    ("out-long-name", E, [*SMALL, f"out={{run}}/{LONG}"], None, 2, "File name too long"),
    ("locked-new", E, [*SMALL, OUT], _other_locker, 2, "in use by another ens3-mj evolve"),
    ("locked-resume", E, ["resume={run}", "generations=5"], _other_locker, 2,
     "in use by another ens3-mj evolve (pid 4242)"),
    ("ray-unreachable", E, [*SMALL, "evaluator=ray", "ray_address=127.0.0.1:1",
                            "out={run}/ray"], None, 2, "no Ray cluster answers"),
    ("ray-bad-address", E, [*SMALL, "evaluator=ray", "ray_address=nonsense",
                            "out={run}/ray"], None, 2, "is not host:port"),
    # -- resume and its config.yaml (item 8: edited under a checkpoint) -----------------------
    ("resume-changes-key", E, ["resume={run}", "population=5"], None, 2,
     "resume cannot change 'population=5'"),
    ("resume-other-task", E, ["resume={run}", "task=light"], None, 2, "is a task=obstacle run"),
    ("resume-no-run", E, ["resume={run}/nothing"], None, 2, "holds no run"),
    ("config-edited", E, ["resume={run}"], _config_edit("population: 4", "population: 5"), 2,
     "was changed after the checkpoint"),
    ("config-empty", E, ["resume={run}"], _write("config.yaml", ""), 2, "is empty"),
    ("config-list", E, ["resume={run}"], _write("config.yaml", "- 1\n- 2\n"), 2, "is a list"),
    ("config-ff", E, ["resume={run}"], _first_byte_ff("config.yaml"), 2, "not UTF-8"),
    ("config-huge", E, ["resume={run}"], _huge("config.yaml"), 2, "MiB"),
    ("config-dead-key", E, ["resume={run}"], _config_edit("population: 4",
                                                          "population: 4\npopulaton: 5"), 2,
     "unknown key 'populaton'"),
    ("config-bad-value", E, ["resume={run}"], _config_edit("steps: 20", "steps: abc"), 2,
     "steps='abc'"),
    ("config-yaml-syntax", E, ["resume={run}"], _write("config.yaml", "a: [\n"), 2,
     "is not a valid config"),
    # -- checkpoint fields (items 7-8) --------------------------------------------------------
    ("ck-ff", E, ["resume={run}"], _first_byte_ff("checkpoint.json"), 2, "not UTF-8"),
    ("ck-deep", E, ["resume={run}"], _ck_text(_deep), 2, "nested too deeply"),
    ("ck-truncated", E, ["resume={run}"], _ck_text(lambda t: t[: len(t) // 2]), 2,
     "not valid JSON"),
    ("ck-huge", E, ["resume={run}"], _huge("checkpoint.json"), 2, "MiB"),
    ("ck-list", E, ["resume={run}"], _ck_text(lambda t: "[1, 2]"), 2, "not an ens3-mj checkpoint"),
    ("ck-version", E, ["resume={run}"], _ck_edit(_set("version", 99)), 2, "checkpoint version"),
    ("ck-pending-seed", E, ["resume={run}"], _ck_edit(_pending), 2,
     "state.pending.episode_seed is 'x'"),
    ("ck-pending-len", E, ["resume={run}"], _ck_edit(_pending_len), 2,
     "state.pending.protected has 2 entries, expected 1"),
    ("ck-best-null", E, ["resume={run}"], _ck_edit(_set("best", None)), 2,
     "best is None, not an object"),
    ("ck-best-nan", E, ["resume={run}"], _ck_text(_raw_nan), 2, "non-JSON number NaN"),
    ("ck-best-inf", E, ["resume={run}"], _ck_text(_raw_inf), 2, "non-JSON number Infinity"),
    ("ck-best-fitness-str", E, ["resume={run}"], _ck_edit(_set("best.fitness", "1")), 2,
     "best.fitness is '1', not a finite number"),
    ("ck-best-generation", E, ["resume={run}"], _ck_edit(_set("best.generation", 7)), 2,
     "best.generation is 7"),
    ("ck-generation-huge", E, ["resume={run}"], _ck_edit(_set("state.generation", 10**9)), 2,
     "state.generation is 1000000000"),
    ("ck-generation-top", E, ["resume={run}"], _ck_edit(_set("generation", 10**9)), 2,
     "generation is 1000000000"),
    ("ck-history-short", E, ["resume={run}"], _ck_edit(lambda ck: ck["history"].pop()), 2,
     "history has 1 entries, expected 2"),
    ("ck-history-row", E, ["resume={run}"], _ck_edit(_set("history.1.best_fitness", "nan")), 2,
     "history[1].best_fitness"),
    ("ck-timing-row", E, ["resume={run}"], _ck_edit(_set("timing.0.wall_s", None)), 2,
     "timing[0].wall_s"),
    ("ck-population-empty", E, ["resume={run}"], _ck_edit(_set("state.population", [])), 2,
     "fewer than 2"),
    ("ck-huge-weight", E, ["resume={run}"], _ck_edit(
        _set("state.population.0.genome.outputs.0.bias", 1e308)), 2, "must be a finite number in"),
    ("ck-protected-str", E, ["resume={run}"], _ck_edit(
        _set("state.population.0.protected", "yes")), 2, "protected is not true or false"),
    ("ck-seed", E, ["resume={run}"], _ck_edit(_set("state.seed", 5)), 2, "state.seed is 5"),
    ("ck-rng", E, ["resume={run}"], _ck_edit(_set("state.rng", {"bit_generator": "x"})), 2,
     "random generator state"),
    ("ck-fingerprint", E, ["resume={run}"], _ck_edit(_set("config_sha256", "abc")), 2,
     "not a sha256"),
    ("ck-wrong-input", E, ["resume={run}"], _ck_edit(
        _set("state.population.0.genome.synapses", [{"source": 9, "target": 0, "weight": 1}])),
     2, "input"),
    # -- replay (items 7 and 4) ---------------------------------------------------------------
    ("replay-1-output", R, ["{run}"], _write("best.json", _genome_file(1)), 2, "1 outputs"),
    ("replay-3-outputs", R, ["{run}"], _write("best.json", _genome_file(3)), 2, "3 outputs"),
    ("replay-huge-weight", R, ["{run}"], _write("best.json", _genome_file(weight=1e308)), 2,
     "must be a finite number in [-1e+06, 1e+06]"),
    ("replay-too-many-hidden", R, ["{run}"], _write("best.json", _genome_file(hidden=60)), 2,
     "more than the run's variation.max_hidden=50"),
    ("replay-hidden-limit", R, ["{run}"], _write("best.json", _genome_file(hidden=1001)), 2,
     "more than the limit 1000"),
    ("replay-genome-ff", R, ["{run}"], _first_byte_ff("best.json"), 2, "not UTF-8"),
    ("replay-genome-deep", R, ["{run}"], _write("best.json", "[" * 100_000), 2,
     "nested too deeply"),
    ("replay-seed-2-40", R, ["{run}", f"seed={2**40}"], None, 2, "seed="),
    ("replay-seed-top", R, ["{run}", f"seed={2**32 - 1}", "starts=2"], None, 2,
     "runs past the largest episode seed"),
    ("replay-starts-0", R, ["{run}", "starts=0"], None, 2, "starts=0 is out of range"),
    ("replay-starts-huge", R, ["{run}", "starts=100000"], None, 2,
     "starts=100000 is out of range: it must be a whole number in [1, 1000]"),
    ("replay-steps-abc", R, ["{run}", "steps=abc"], None, 2, "steps='abc'"),
    ("replay-steps-float", R, ["{run}", "steps=1.7"], None, 2, "steps='1.7'"),
    ("replay-generation-99", R, ["{run}", "generation=99"], None, 2, "no genome for generation"),
    ("replay-unknown-key", R, ["{run}", "foo=1"], None, 2, "unknown key 'foo'"),
    ("replay-out-txt", R, ["{run}", "out=x.txt"], None, 2, "must name a .rrd file"),
    ("replay-no-run", R, ["{run}/nothing"], None, 2, "does not exist"),
    ("replay-config-list", R, ["{run}"], _write("config.yaml", "[1]"), 2, "is a list"),
    ("replay-history-bad", R, ["{run}", "generation=0"], _history_bad, 2, "history.csv is corrupt"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input(case, base_run, tmp_path):
    _, module, args, setup, code, message = case
    run = tmp_path / "run"
    shutil.copytree(base_run, run)
    held = setup(run) if setup is not None else None
    before = _tree_hash(run)
    try:
        t0 = time.monotonic()
        r = _cli(module, *[a.replace("{run}", str(run)) for a in args])
        wall = time.monotonic() - t0
    finally:
        if isinstance(held, subprocess.Popen):
            held.kill()
            held.wait()
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, r.stderr
    assert message in lines[0], lines[0]
    assert lines[0].startswith("error: ")
    assert wall < 30, f"took {wall:.0f} s"
    after = {k: v for k, v in _tree_hash(run).items() if not k.startswith("ray/")}
    assert after == before, "the existing run folder changed"


def test_table_is_large_enough():
    assert len(CASES) >= 60


# -- faults that need a running run -------------------------------------------------------------

def _wait_for(path: Path, proc: subprocess.Popen, limit: float = 120) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() - t0 < limit
        time.sleep(0.1)


def test_lock_against_a_real_run_and_kill_9(tmp_path):
    """A second evolve and a resume on a running run are refused; after kill -9 of the owner
    the kernel has dropped the lock and the resume goes on."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve",
                             *last_wins([*SMALL, "steps=200"]), "generations=100000",
                             f"out={out}"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(out / "checkpoint.json", proc)
        for args in ([*SMALL, f"out={out}"], [f"resume={out}"]):
            r = _cli("evolve", *args)
            assert r.returncode == 2, r.stderr
            assert f"in use by another ens3-mj evolve (pid {proc.pid})" in r.stderr
            assert len(r.stderr.strip().splitlines()) == 1
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    gen = json.loads((out / "checkpoint.json").read_text())["generation"]
    r = _cli("evolve", f"resume={out}", f"generations={gen + 1}")
    assert r.returncode == 0, r.stderr


def test_two_new_runs_on_one_folder_one_wins(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "ens3_mj.evolve", *SMALL, "generations=3", f"out={out}"]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    codes = sorted(c for c, _ in results)
    assert codes == [0, 2], results
    err = next(e for c, e in results if c == 2)
    assert "in use by another" in err or "already holds a run" in err
    assert len((out / "history.csv").read_text().splitlines()) == 4


def test_ctrl_c_in_generation_0_does_not_advise_resume(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
                             "population=40", "steps=5000", "workers=1", "log=none",
                             f"out={out}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    _wait_for(out / "config.yaml", proc)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert not (out / "checkpoint.json").exists()
    assert "Traceback" not in err and "resume=" not in err
    assert "nothing to resume" in err


def test_every_worker_dying_is_one_line(tmp_path):
    die = tmp_path / "die"
    die.write_text("always")
    out = tmp_path / "run"
    r = _cli("evolve", *SMALL, "workers=2", f"out={out}", env={DIE_ENV: str(die)}, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "killed 3 evaluation workers" in errors[0], r.stderr
    # the lines before it are the per-death warnings, never a traceback
    assert all("worker" in ln for ln in r.stderr.splitlines() if ln.strip()), r.stderr


def test_orphaned_workers_leave_quietly(tmp_path):
    """kill -9 of the parent: the pool workers see the pipe close and exit without EOFError
    tracebacks (their stderr is this pipe: communicate() returns once they have all gone)."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve",
                             *last_wins([*SMALL, "workers=2", "steps=300"]),
                             "generations=100000", f"out={out}"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for(out / "checkpoint.json", proc)
    proc.send_signal(signal.SIGKILL)
    err = proc.communicate(timeout=60)[1]
    assert "Traceback" not in err and "EOFError" not in err, err


def test_ray_address_that_is_not_ray_is_bounded(tmp_path):
    """A port that accepts connections but is no Ray cluster: Ray alone would retry for
    minutes; the probe gives up within RAY_INIT_TIMEOUT (20 s)."""
    import socket

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    port = srv.getsockname()[1]
    try:
        t0 = time.monotonic()
        r = _cli("evolve", *SMALL, "evaluator=ray", f"ray_address=127.0.0.1:{port}",
                 f"out={tmp_path}/run")
        wall = time.monotonic() - t0
    finally:
        srv.close()
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, r.stderr
    # the project's words, whichever way Ray refuses (older Ray hangs until the probe's
    # deadline, 2.61 answers at once with an AuthenticationError): the address, the fix
    line = lines[0]
    assert line.startswith("error: ") and f"ray_address=127.0.0.1:{port}" in line, line
    assert line.rstrip().endswith("leave ray_address unset"), line
    if "no Ray cluster answered within" not in line:  # Ray's own message, quoted whole-word
        quoted = line.split(" (", 1)[1].rsplit("); check", 1)[0]
        assert len(quoted) <= 160, quoted  # clip(): at most 160, cut between words
    assert wall < 35, wall


def test_clip_cuts_a_library_message_at_a_word_boundary():
    from ens3_mj.errors import clip

    msg = "Token authentication is enabled on this client " * 10
    out = clip(msg, 80)
    assert len(out) <= 80 and out.endswith(" …")
    words = set(msg.split())
    assert all(w in words for w in out[:-2].split()), out  # no word cut in half
    assert clip("short\nmessage") == "short message"


# -- non-finite network outputs -------------------------------------------------------------

def _nan_genome() -> Genome:
    """Finite weights of 1e308 (issue 14, item 4): 16 hidden units at +1 feed each motor with
    alternating +-1e308, so the vectorised sums hit +inf and -inf and the motors get NaN.
    (Genome files refuse such weights; this one is built in memory to reach the evaluator.)"""
    g = Genome.initial([f"ir{i}" for i in range(8)], ["motor_left", "motor_right"])
    for k in range(16):
        h = g.next_id
        g.next_id += 1
        g.hidden.append(h)
        g.bias[h] = 1e308
        for t in (8, 9):
            g.synapses[(h, t)] = 1e308 if k % 2 == 0 else -1e308
    return g


def test_nan_outputs_fail_the_rollout(caplog):
    import numpy as np

    from ens3_mj.config import TaskSpec
    from ens3_mj.ens3.network import Network

    net = Network(_nan_genome())
    with np.errstate(all="ignore"):
        outs = [net.step(np.zeros(8)).copy() for _ in range(3)]
    if np.isfinite(outs).all():
        pytest.skip("this BLAS sums the row in one accumulator: no NaN to test with")
    spec = TaskSpec.from_config(to_dict(compose("obstacle", ["steps=50"])))
    good = Genome.initial([f"ir{i}" for i in range(8)], ["motor_left", "motor_right"])
    with caplog.at_level("WARNING", logger="ens3_mj.evaluation"):
        res = Rollout(spec).run(_nan_genome(), 3, trace=True)
        batch = LocalEvaluator(spec).run([good, _nan_genome(), good], 3)
    assert res.failed and res.fitness == worst_fitness(spec) and res.steps <= 3
    from ens3_mj.evaluation import PoolEvaluator

    pool = PoolEvaluator(spec, 2)  # the genome travels as a file dict: beyond the limits
    try:
        pooled = pool.run([good, _nan_genome(), good], 3)
    finally:
        pool.close()
    assert [r.failed for r in pooled] == [False, True, False]
    assert pooled[1].fitness == worst_fitness(spec) and pooled[0].fitness == batch[0].fitness
    assert [r.failed for r in batch] == [False, True, False]
    assert batch[0].fitness == batch[2].fitness  # the failed neighbour did not disturb them
    assert "scored as failed" in caplog.text


def test_genome_file_refuses_overflowing_weights(tmp_path):
    f = tmp_path / "g.json"
    f.write_text(_genome_file(weight=1e308))
    from ens3_mj.errors import UserError

    with pytest.raises(UserError, match="finite number in"):
        Genome.load(f)


# -- full disk -------------------------------------------------------------------------------

def test_full_disk_is_one_line_and_keeps_the_checkpoint(tmp_path):
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")
    try:
        out = mnt / "run"
        r = _cli("evolve", *SMALL, "generations=1", f"out={out}")
        assert r.returncode == 0, r.stderr
        good = (out / "checkpoint.json").read_bytes()
        fd = os.open(mnt / "filler", os.O_WRONLY | os.O_CREAT)
        try:  # fill every free byte
            while os.write(fd, b"\0" * 4096):
                pass
        except OSError:
            pass
        finally:
            os.close(fd)
        r = _cli("evolve", f"resume={out}", "generations=3")
        assert r.returncode == 2, r.stderr
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert "Traceback" not in r.stderr
        assert len(lines) == 1 and "No space left on device" in lines[0], r.stderr
        assert (out / "checkpoint.json").read_bytes() == good
        (mnt / "filler").unlink()
        r = _cli("evolve", f"resume={out}", "generations=2")  # and it goes on
        assert r.returncode == 0, r.stderr
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_read_only_file_system_is_one_line(tmp_path):
    mnt = tmp_path / "ro"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")
    try:
        r = _cli("evolve", *SMALL, f"out={mnt}/run")
        assert r.returncode == 2, r.stderr
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Read-only file system" in lines[0], r.stderr
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_lock_is_released_in_process(tmp_path):
    """main() in a long-lived process (tests, notebooks) gives the folder back when it ends."""
    from ens3_mj.evolve import main

    out = tmp_path / "run"
    assert main([*SMALL, "generations=1", f"out={out}"]) == 0
    fd = os.open(out / LOCK_NAME, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises if still held
    finally:
        os.close(fd)
