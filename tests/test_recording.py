"""The Rerun recording of a real (short) evolution, read back from the .rrd file."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from ens3_mj import netdraw
from ens3_mj.ens3.genome import Genome
from ens3_mj.errors import UserError

RUN_ARGS = ["task=obstacle", "generations=3", "population=6", "steps=150", "workers=1",
            "log.replay_every=1"]
RERUN = Path(sys.executable).parent / "rerun"


def _evolve(argv: list[str]) -> int:
    from ens3_mj.evolve import main

    return main(argv)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "run"
    assert _evolve([*RUN_ARGS, f"out={out}"]) == 0
    return out


def _history(run: Path) -> list[dict[str, str]]:
    with (run / "history.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def _chunks(path: Path) -> dict[str, list]:
    """entity path -> record batches of its chunks (temporal and static)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = defaultdict(list)
    for ch in RrdReader(str(path)).stream():
        out[ch.entity_path].append(ch.to_record_batch())
    return out


def _rows(batches: list, column: str, index: str | None = None) -> list[tuple]:
    """(index value, cell) of every row that has `column` (and `index`, when given)."""
    rows = []
    for rb in batches:
        names = rb.schema.names
        if column not in names or (index is not None and index not in names):
            continue
        cells = rb.column(column).to_pylist()
        idx = rb.column(index).to_pylist() if index else [None] * len(cells)
        rows += [(i, c) for i, c in zip(idx, cells, strict=True) if c is not None]
    return sorted(rows, key=lambda r: (r[0] is None, r[0]))


def test_best_fitness_per_generation_equals_history(run_dir: Path) -> None:
    chunks = _chunks(run_dir / "recording.rrd")
    logged = _rows(chunks["/evolution/fitness/best"], "Scalars:scalars", "generation")
    hist = _history(run_dir)
    assert [g for g, _ in logged] == [int(r["generation"]) for r in hist]
    assert [v[0] for _, v in logged] == [float(r["best_fitness"]) for r in hist]
    for name, col in (("mean", "mean_fitness"), ("median", "median_fitness"),
                      ("population", "population")):
        entity = f"/evolution/fitness/{name}" if name != "population" else "/evolution/population"
        values = [v[0] for _, v in _rows(chunks[entity], "Scalars:scalars", "generation")]
        assert values == [float(r[col]) for r in hist]
    speed = [v[0] for _, v in _rows(chunks["/evolution/evals_per_s"], "Scalars:scalars",
                                     "generation")]
    assert len(speed) == len(hist) and all(s > 0 for s in speed)


def test_graph_has_one_node_per_neuron_and_one_edge_per_synapse(run_dir: Path) -> None:
    chunks = _chunks(run_dir / "recording.rrd")
    nodes = _rows(chunks["/network/graph"], "GraphNodes:node_ids", "generation")
    labels = _rows(chunks["/network/graph"], "GraphNodes:labels", "generation")
    edges = _rows(chunks["/network/graph"], "GraphEdges:edges", "generation")
    weights = _rows(chunks["/network_drawing/weights"], "Points2D:labels", "generation")
    neurons = _rows(chunks["/network_drawing/neurons"], "Points2D:labels", "generation")
    hist = _history(run_dir)
    assert [g for g, _ in nodes] == [int(r["generation"]) for r in hist]
    for (g, ids), (_, names), (_, es), (_, ws), (_, ns), row in zip(
            nodes, labels, edges, weights, neurons, hist, strict=True):
        genome = Genome.load(run_dir / "genomes" / f"gen_{g:04d}.json")
        assert len(ids) == genome.n_inputs + genome.n_outputs + int(row["best_hidden"])
        assert len(es) == int(row["best_synapses"]) == genome.n_synapses
        assert sorted(int(i) for i in ids) == sorted(genome.neuron_ids)
        assert {(int(e["first"]), int(e["second"])) for e in es} == set(genome.synapses)
        # the graph view: names only, each once (Rerun's graph labels lose '-' and '_' glyphs)
        assert names == [genome.label(int(i)) for i in ids] and len(set(names)) == len(names)
        # the drawing: one label per synapse, with its sign; biases with theirs
        assert ws == [f"{genome.synapses[k]:+.2f}" for k in sorted(genome.synapses)]
        for nid, text in zip(ids, ns, strict=True):
            bias = genome.bias.get(int(nid))
            assert text == (genome.label(int(nid)) if not bias else
                            f"{genome.label(int(nid))} b={bias:+.2f}")
    assert "/network/weights" not in chunks  # no second, overlapping set of weight labels


def test_replayed_path_has_a_point_per_step_plus_start(run_dir: Path) -> None:
    from ens3_mj.config import TaskSpec
    from ens3_mj.evaluation import Rollout
    from ens3_mj.rundir import RunDir

    chunks = _chunks(run_dir / "recording.rrd")
    spec = TaskSpec.from_config(RunDir(run_dir).load_config())
    rollout = Rollout(spec)
    paths = _rows(chunks["/arena/path"], "LineStrips2D:strips", "generation")
    hist = _history(run_dir)
    assert [g for g, _ in paths] == [int(r["generation"]) for r in hist]  # replay_every=1
    stride = spec.steps + 1
    prox = _rows(chunks["/behaviour/proximity"], "Scalars:scalars", "step")
    for (g, strips), row in zip(paths, hist, strict=True):
        genome = Genome.load(run_dir / "genomes" / f"gen_{g:04d}.json")
        replay = rollout.run(genome, int(row["episode_seed"]), trace=True)
        assert len(strips) == 1 and len(strips[0]) == replay.steps + 1
        assert np.allclose(strips[0], replay.trace["pose"][:, :2])
        assert math.isclose(replay.fitness, float(row["best_task_fitness"]))
        # the step timeline holds the same replay from step g * (steps + 1) on, every 5th
        # step (log.replay_stride) and the last
        mine = [(s - g * stride, v) for s, v in prox if g * stride <= s < (g + 1) * stride]
        kept = list(range(0, replay.steps + 1, 5))
        kept += [replay.steps] if kept[-1] != replay.steps else []
        assert [k for k, _ in mine] == kept
        assert np.allclose([v for _, v in mine], replay.trace["proximity"][kept])


def test_static_scene_blueprint_and_timelines(run_dir: Path) -> None:
    from rerun.chunk import RrdReader

    reader = RrdReader(str(run_dir / "recording.rrd"))
    assert [r.application_id for r in reader.recordings()] == ["ens3-mj"]
    assert reader.blueprints(), "the default blueprint travels in the file"
    chunks = _chunks(run_dir / "recording.rrd")
    walls = _rows(chunks["/arena/walls"], "LineStrips2D:strips")
    assert len(walls) == 1 and len(walls[0][1]) == 2  # inner and outer square
    obstacles = _rows(chunks["/arena/obstacles"], "LineStrips2D:strips")
    assert len(obstacles[0][1]) == 5  # tasks/obstacle.yaml has five obstacles
    assert _rows(chunks["/arena/robot/body"], "LineStrips2D:strips")
    timelines = {n for batches in chunks.values() for rb in batches for n in rb.schema.names}
    assert {"generation", "step"} <= timelines
    assert "log_time" not in timelines  # recordings depend on the run, not the wall clock
    # compacted at the end of the run: one chunk of statistics, not one per generation
    best = [rb for rb in chunks["/evolution/fitness/best"] if "generation" in rb.schema.names]
    assert len(best) == 1 and best[0].num_rows == 3
    # the statistics are plotted against generations only, never against steps
    for entity, batches in chunks.items():
        if entity.startswith("/evolution/"):
            assert all("step" not in rb.schema.names for rb in batches), entity


def test_rerun_cli_verifies_the_file(run_dir: Path) -> None:
    r = subprocess.run([str(RERUN), "rrd", "verify", str(run_dir / "recording.rrd")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]


def test_resume_writes_a_part_with_the_same_recording_id(run_dir: Path, tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    assert _evolve([f"resume={run}", "generations=4"]) == 0
    part = run / "recording_part2.rrd"
    assert part.is_file()
    first = RrdReader(str(run / "recording.rrd")).recordings()[0].recording_id
    assert RrdReader(str(part)).recordings()[0].recording_id == first
    logged = _rows(_chunks(part)["/evolution/fitness/best"], "Scalars:scalars", "generation")
    row = _history(run)[3]
    assert logged == [(3, [float(row["best_fitness"])])]
    assert _rows(_chunks(part)["/arena/walls"], "LineStrips2D:strips"), "each part stands alone"


def test_log_none_writes_no_recording(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _evolve(["task=obstacle", "generations=1", "population=4", "steps=20", "workers=1",
                    "log=none", f"out={out}"]) == 0
    assert (out / "history.csv").is_file() and not list(out.glob("*.rrd"))


def test_unreachable_viewer_is_a_quick_user_error(tmp_path: Path) -> None:
    from ens3_mj.recording import open_stream

    t0 = time.perf_counter()
    with pytest.raises(UserError, match="no Rerun viewer"):
        open_stream("ens3-mj-test", None, tmp_path / "x.rrd",
                    connect="rerun+http://127.0.0.1:9/proxy")
    assert time.perf_counter() - t0 < 5
    with pytest.raises(UserError, match="not a Rerun URL"):
        open_stream("ens3-mj-test", None, None, connect="http://localhost")


def _replay(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ens3_mj.replay", *args], capture_output=True,
                          text=True, timeout=120)


def test_replay_command_records_several_starts_in_another_arena(run_dir: Path,
                                                                 tmp_path: Path) -> None:
    out = tmp_path / "gen.rrd"
    r = _replay(str(run_dir), "generation=1", "task=obstacle_test", "starts=2", "steps=40",
                f"out={out}")
    assert r.returncode == 0, r.stderr
    assert out.is_file()
    chunks = _chunks(out)
    fitness = _rows(chunks["/replay/fitness"], "Scalars:scalars", "start")
    assert [k for k, _ in fitness] == [0, 1]
    paths = _rows(chunks["/arena/path"], "LineStrips2D:strips", "start")
    assert len(paths) == 2 and all(len(p[1][0]) <= 41 for p in paths)
    obstacles = _rows(chunks["/arena/obstacles"], "LineStrips2D:strips")
    assert len(obstacles[0][1]) == 6  # obstacle_test's layout, not the training one
    nodes = _rows(chunks["/network/graph"], "GraphNodes:node_ids")
    genome = Genome.load(run_dir / "genomes" / "gen_0001.json")
    assert len(nodes[0][1]) == len(genome.neuron_ids)
    v = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True, timeout=60)
    assert v.returncode == 0


def test_replay_default_repeats_what_evolution_saw(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "best.rrd"
    r = _replay(str(run_dir), f"out={out}")
    assert r.returncode == 0, r.stderr
    hist = _history(run_dir)
    best = max(hist, key=lambda row: float(row["best_fitness"]))
    logged = _rows(_chunks(out)["/replay/fitness"], "Scalars:scalars", "start")
    assert logged[0][1][0] == pytest.approx(float(best["best_task_fitness"]))


@pytest.mark.parametrize("args, words", [
    (["{missing}"], "does not exist"),
    (["{run}", "generation=99"], "no genome for generation 99"),
    (["{run}", "generation=-1"], "generation="),
    (["{run}", "task=light"], "inputs"),
    (["{run}", "colour=red"], "unknown key"),
    (["{empty}"], "config.yaml missing"),
])
def test_replay_bad_input_is_one_line_and_exit_2(run_dir: Path, tmp_path: Path,
                                                 args: list[str], words: str) -> None:
    (tmp_path / "empty").mkdir()
    subs = {"missing": tmp_path / "nope", "run": run_dir, "empty": tmp_path / "empty"}
    r = _replay(*[a.format(**subs) for a in args])
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], r.stderr


def test_netdraw_places_inputs_by_sensor_and_draws_self_loops() -> None:
    labels = [f"ir{i}" for i in range(8)] + [f"ls{i}" for i in range(8)]
    g = Genome.initial(labels, ["motor_left", "motor_right"])
    g.hidden = [18, 19]
    g.bias.update({18: 0.5, 19: 0.0})
    g.next_id = 20
    g.synapses = {(0, 18): 2.0, (18, 18): 1.5, (18, 16): -1.0, (16, 18): 0.5, (10, 17): 0.1}
    g.validate()
    d = netdraw.draw(g)
    pos = d.positions()
    assert len(d.nodes) == 20 and len(d.edges) == 5
    # drawing frame: front up, robot's left to the left
    assert pos[0][0] < 0 and pos[5][0] > 0  # ir0 on the left, ir5 on the right
    assert pos[2][1] > 0.9 and pos[3][1] > 0.9 and pos[2][0] < 0 < pos[3][0]  # front pair
    assert pos[6][1] < -0.9 and pos[7][1] < -0.9 and pos[7][0] < 0 < pos[6][0]  # rear pair
    assert math.hypot(*pos[8]) > math.hypot(*pos[0])  # light ring outside the proximity ring
    assert pos[16][0] < 0 < pos[17][0]  # motor_left on the left
    kinds = {n.id: n.kind for n in d.nodes}
    assert kinds[0] == "proximity" and kinds[8] == "light" and kinds[16] == "output"
    assert kinds[18] == "hidden" and len({n.color for n in d.nodes}) == 4
    edges = {(e.source, e.target): e for e in d.edges}
    loop = edges[(18, 18)]
    assert loop.is_self_loop and len(loop.points) > 10
    assert edges[(18, 16)].color == netdraw.INHIBITORY
    assert edges[(0, 18)].color == netdraw.EXCITATORY
    assert edges[(0, 18)].width > edges[(10, 17)].width
    # a reciprocal pair is drawn side by side, not on top of each other
    assert not np.allclose(edges[(18, 16)].points[::-1], edges[(16, 18)].points)


def test_replay_every_n_generations_and_the_last(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _evolve(["task=obstacle", "generations=4", "population=4", "steps=30", "workers=1",
                    "log.replay_every=2", f"out={out}"]) == 0
    paths = _rows(_chunks(out / "recording.rrd")["/arena/path"], "LineStrips2D:strips",
                  "generation")
    assert [g for g, _ in paths] == [0, 2, 3]


def test_recorder_records_what_it_is_handed(tmp_path: Path) -> None:
    """The recorder runs nothing: a generation and a replay made here are what the file holds."""
    from ens3_mj.config import TaskSpec, compose, to_dict
    from ens3_mj.ens3.algorithm import ENS3
    from ens3_mj.evaluation import Rollout
    from ens3_mj.evolve import OUTPUTS, ens3_config
    from ens3_mj.recording import make_recorder

    cfg = to_dict(compose("light", ["steps=30", "population=4", "log.replay_stride=4"]))
    spec = TaskSpec.from_config(cfg)
    rec = make_recorder(cfg, spec, tmp_path / "direct")
    algo = ENS3(ens3_config(cfg), spec.input_labels, OUTPUTS, seed=1)
    seed, genomes = algo.ask()
    rollout = Rollout(spec)
    result = algo.tell([rollout.run(g, seed).fitness for g in genomes])
    rec.log_generation(result, 0.5)
    replay = rollout.run(result.best_genome, seed, trace=True)
    rec.log_replay(0, replay)
    rec.close()
    chunks = _chunks(tmp_path / "direct" / "recording.rrd")
    strips = _rows(chunks["/arena/path"], "LineStrips2D:strips", "generation")
    assert len(strips) == 1 and len(strips[0][1][0]) == replay.steps + 1
    light = _rows(chunks["/behaviour/light"], "Scalars:scalars", "step")
    assert [s for s, _ in light] == [0, 4, 8, 12, 16, 20, 24, 28, 30]
    assert np.allclose([v for _, v in light], replay.trace["light"][[s for s, _ in light]])
    motors = _rows(chunks["/behaviour/motors"], "Scalars:scalars", "step")
    assert [s for s, _ in motors] == [4, 8, 12, 16, 20, 24, 28, 30]  # steps 1.. produce them
    assert _rows(chunks["/arena/lamps"], "Points2D:positions")  # the light task's lamp
    summary = _rows(chunks["/summary"], "TextDocument:text", "generation")
    texts = [t[0] for _, t in summary]
    assert len(texts) == 2 and "**replay**: pending" in texts[0]  # then its outcome
    assert f"**replay**: fitness {replay.fitness:.2f}" in texts[1]
    speed = _rows(chunks["/evolution/evals_per_s"], "Scalars:scalars", "generation")
    assert speed == [(0, [4 / 0.5])]


@pytest.mark.parametrize("key, value", [("replay_every", "abc"), ("replay_every", "-1"),
                                        ("replay_stride", "0"), ("replay_stride", "1.5")])
def test_bad_log_setting_is_one_line_and_exit_2(tmp_path: Path, key: str, value: str) -> None:
    r = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
                        "generations=1", "population=4", "steps=20", "workers=1",
                        f"log.{key}={value}", f"out={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"log.{key}" in lines[0], r.stderr


def _verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=120)


def test_killed_run_and_its_resume_leave_verifiable_parts(tmp_path: Path) -> None:
    """kill -9 of a real evolve mid-run, then resume: every part passes `rerun rrd verify`,
    and the killed part keeps the generations it had flushed."""
    import signal

    from rerun.chunk import RrdReader

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
                             "generations=200", "population=4", "steps=60", "workers=1",
                             "log.replay_every=1", f"out={out}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not (out / "history.csv").exists() or len(_history(out)) < 3:
            assert proc.poll() is None and time.monotonic() < deadline, "evolve did not run"
            time.sleep(0.05)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    first = out / "recording.rrd"
    assert _verify(first).returncode != 0  # cut off: no footer (what the resume repairs)
    done = json.loads((out / "checkpoint.json").read_text())["generation"]  # next to run
    assert _evolve([f"resume={out}", f"generations={done + 2}"]) == 0
    for part in (first, out / "recording_part2.rrd"):
        r = _verify(part)
        assert r.returncode == 0, (part.name, r.stderr[-2000:])
    # the repaired part holds the statistics of at least the generations before the last one
    logged = [g for g, _ in _rows(_chunks(first)["/evolution/fitness/best"],
                                  "Scalars:scalars", "generation")]
    assert logged == list(range(len(logged))) and len(logged) >= done - 1
    ids = {RrdReader(str(p)).recordings()[0].recording_id for p in (first, out /
                                                                  "recording_part2.rrd")}
    assert len(ids) == 1  # `rerun RUN_DIR/recording*.rrd` opens them as one run
    later = _rows(_chunks(out / "recording_part2.rrd")["/evolution/fitness/best"],
                  "Scalars:scalars", "generation")
    assert [g for g, _ in later] == [done, done + 1]


def test_spawned_viewer_listens_on_loopback_only() -> None:
    """log.spawn's viewer command binds 127.0.0.1 (rerun's own default is 0.0.0.0); run here
    as a bare gRPC server, since this machine has no display for the viewer."""
    import socket

    from ens3_mj.recording import viewer_command

    with socket.socket() as s:  # a port that is free now
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = viewer_command(port)
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
    proc = subprocess.Popen([*cmd, "--serve-grpc"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env={**os.environ,
                                                            "RERUN_APP_ONLY": "true"})
    try:
        listening: set[str] = set()
        deadline = time.monotonic() + 30
        while not listening and time.monotonic() < deadline:
            time.sleep(0.2)
            for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                if state == "0A" and int(local.split(":")[1], 16) == port:  # LISTEN
                    listening.add(local.split(":")[0])
        assert listening == {"0100007F"}  # 127.0.0.1, little-endian hex
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_every_snippet_of_docs_rerun_md_runs(run_dir: Path, tmp_path: Path) -> None:
    """The ```python blocks of docs/rerun.md, with RUN_DIR set to a real (resumed) run."""
    import contextlib
    import io
    import re

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    assert _evolve([f"resume={run}", "generations=4"]) == 0
    doc = (Path(__file__).parent.parent / "docs" / "rerun.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, re.S)
    assert len(blocks) >= 2
    for code in blocks:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code.replace("RUN_DIR", str(run)), "docs/rerun.md", "exec"), {})
        assert buf.getvalue().strip(), code


def _defined_entities() -> set[str]:
    """Every entity path ens3_mj.recording.entities defines (statistics under EVOLUTION)."""
    from ens3_mj.recording import entities as E

    return {v for k, v in vars(E).items() if k.isupper() and isinstance(v, str)
            and v.startswith("/")}


def test_every_recorded_entity_is_defined_once_in_entities(run_dir: Path, tmp_path: Path
                                                           ) -> None:
    """Evolve's and replay's recordings hold only entities of `recording.entities` (the
    statistics as `entities.evolution(name)`), so a path cannot be spelled two ways."""
    from ens3_mj.recording import entities as E

    defined = _defined_entities()
    out = tmp_path / "replay.rrd"
    r = _replay(str(run_dir), "starts=2", "steps=30", f"out={out}")
    assert r.returncode == 0, r.stderr
    for path in (run_dir / "recording.rrd", out):
        for entity in _chunks(path):
            if entity.startswith("/__") or entity == "/":  # Rerun's own (properties)
                continue
            assert entity in defined or entity.startswith(E.EVOLUTION + "/"), (path, entity)
    stats = [e for e in _chunks(run_dir / "recording.rrd") if e.startswith(E.EVOLUTION + "/")]
    assert sorted(stats) == sorted(E.evolution(n) for n in E.STATISTICS)
    assert E.EVOLUTION_POPULATION == E.evolution("population")
    assert E.EVOLUTION_EVALS_PER_S == E.evolution("evals_per_s")
    with pytest.raises(ValueError, match="not a statistic"):
        E.evolution("fitness/bets")


def test_recorded_outlines_and_robot_are_the_layout_and_the_model(run_dir: Path) -> None:
    """The arena drawn is the layout simulated; the robot drawn has the compiled model's size."""
    from ens3_mj.config import load_spec
    from ens3_mj.recording import entities as E
    from ens3_mj.robot import dimensions

    chunks = _chunks(run_dir / "recording.rrd")
    walls, obstacles = load_spec("obstacle").layout.outlines()
    logged = _rows(chunks[E.OBSTACLES], "LineStrips2D:strips")[0][1]
    assert len(logged) == len(obstacles)
    for strip, outline in zip(logged, obstacles, strict=True):
        np.testing.assert_allclose(np.array(strip), outline, atol=1e-6)
    logged_walls = _rows(chunks[E.WALLS], "LineStrips2D:strips")[0][1]
    for strip, outline in zip(logged_walls, walls, strict=True):
        np.testing.assert_allclose(np.array(strip), outline, atol=1e-6)
    dims = dimensions()
    half = _rows(chunks[E.ROBOT_WHEELS], "Boxes2D:half_sizes")[0][1]
    np.testing.assert_allclose(half, [[dims.wheel_radius, dims.wheel_half_width]] * 2, rtol=1e-6)
    centres = _rows(chunks[E.ROBOT_WHEELS], "Boxes2D:centers")[0][1]
    np.testing.assert_allclose(centres, [[0, dims.wheel_y], [0, -dims.wheel_y]], atol=1e-7)
    body = np.array(_rows(chunks[E.ROBOT_BODY], "LineStrips2D:strips")[0][1][0])
    np.testing.assert_allclose(np.hypot(body[:, 0], body[:, 1]), dims.body_radius, rtol=1e-6)
