"""The transfer commands' input checks, output and --help.

Bad input must end in one line and exit 2 before the robot moves: each case runs against a
live emulator on a real pty and asserts that it received nothing.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import last_wins
from test_transfer_exits import OUTPUTS, forward_genome, nan_genome

from ens3_mj.ens3.genome import Genome
from ens3_mj.errors import UserError
from ens3_mj.transfer import __main__ as transfer
from ens3_mj.transfer import cli, virtual
from ens3_mj.transfer.emulator import KheperaEmulator, StaticRobot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("genomes")
    light = forward_genome("light")
    out = {"good": forward_genome("light").save(d / "good.json"),
           "nan": nan_genome("light").save(d / "nan.json"),
           "obstacle": forward_genome("obstacle").save(d / "obstacle.json"),
           "dir": d}
    for n in (1, 3):
        g = Genome.initial(light.inputs, [f"m{i}" for i in range(n)])
        out[f"out{n}"] = g.save(d / f"out{n}.json")
    g = Genome.initial(light.inputs[:15], OUTPUTS)  # one input short of the light task
    out["in15"] = g.save(d / "in15.json")
    (d / "broken.json").write_text('{"format": ')
    out["broken"] = d / "broken.json"
    return out


@pytest.fixture(scope="module")
def emulator():
    with KheperaEmulator(StaticRobot(), baud=38400) as emu:
        yield emu


BAD = [  # (command, extra keys, what the one line must name)
    ("run", ["duration=nan"], "duration=nan is out of range"),
    ("run", ["duration=inf"], "duration=inf is out of range"),
    ("run", ["duration=0"], "duration=0 is out of range"),
    ("run", ["duration=-5"], "duration=-5 is out of range"),
    ("run", ["duration=0.01"], "shorter than one control period"),
    ("run", ["duration=1e9"], "<= 3600"),
    ("run", ["duration=abc"], "duration='abc' is not a number"),
    ("check", ["duration=0"], "duration=0 is out of range"),
    ("check", ["duration=nan"], "duration=nan is out of range"),
    ("run", ["timeout=0"], "timeout=0 is out of range"),
    ("run", ["timeout=nan"], "timeout=nan is out of range"),
    ("run", ["timeout=-1"], "timeout=-1 is out of range"),
    ("run", ["timeout=1e6"], "timeout=1e6 is out of range"),
    ("run", ["time_scale=2"], "time_scale only applies to port=virtual"),
    ("run", ["seed=3"], "seed only applies to port=virtual"),
    ("run", ["baud=1234"], "not a Khepera baud rate"),
    ("run", ["baud=9600"], "too short for the serial link"),
    ("run", ["baud=fast"], "baud='fast' is not an integer"),
    ("run", ["max_speed=0"], "max_speed=0 is out of range"),
    ("run", ["max_speed=200"], "max_speed=200 is out of range"),
    ("run", ["max_speed=nan"], "max_speed=nan is out of range"),
    ("check", ["seed=-1"], "seed=-1 is out of range"),
    ("check", ["seed=1099511627776"], "seed=1099511627776 is out of range"),
    ("check", ["seed=x"], "seed='x' is not an integer"),
    ("check", ["min_ratio=nan"], "min_ratio=nan is out of range"),
    ("run", ["min_ratio=0.8"], "min_ratio only applies to transfer check"),
    ("run", ["format=xml"], "format='xml' is not one of text, json"),
    ("run", ["progress=maybe"], "progress='maybe' is not one of"),
    ("run", ["out=/nonexistent-dir/x.rrd"], "must be an existing folder"),
    ("run", ["out=x.txt"], "must end in .rrd"),
    ("run", ["colour=red"], "unknown key 'colour'"),
    ("run", ["fast"], "is not key=value"),
    ("run", ["task=nosuchtask"], "unknown task 'nosuchtask'"),
]

BAD_GENOMES = [  # (genome file key, task, what the one line must name)
    ("out1", "light", "has 1 output(s)"),
    ("out3", "light", "has 3 output(s)"),
    ("in15", "light", "15 inputs"),
    ("obstacle", "light", "do not match task light"),
    ("good", "obstacle", "do not match task obstacle"),
    # weights of 1e308 give NaN outputs; the genome loader now refuses them first (|w| <= 1e6,
    # ens3_mj/ens3/genome.py), so no file reaches the check on test inputs
    ("nan", "light", "must be a finite number in"),
    ("broken", "light", "broken.json"),
    ("missing", "light", "not found"),
]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.run_command(transfer.main, argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _assert_one_line(code: int, out: str, err: str, message: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert out == ""


@pytest.mark.parametrize("command, extra, message", BAD,
                         ids=[f"{c} {' '.join(e)}" for c, e, _ in BAD])
def test_bad_value_one_line_exit_2_before_the_robot_moves(files, emulator, capsys, command,
                                                          extra, message):
    before = len(emulator.commands())
    code, out, err = _run(last_wins([command, f"genome={files['good']}", "task=light",
                                     f"port={emulator.port}", *extra]), capsys)
    _assert_one_line(code, out, err, message)
    assert len(emulator.commands()) == before  # nothing reached the robot


@pytest.mark.parametrize("command", ["run", "check"])
@pytest.mark.parametrize("which, task, message", BAD_GENOMES, ids=[b[0] for b in BAD_GENOMES])
def test_bad_genome_one_line_exit_2_before_the_robot_moves(files, emulator, capsys, command,
                                                           which, task, message):
    before = len(emulator.commands())
    genome = files["dir"] / "missing.json" if which == "missing" else files[which]
    code, out, err = _run([command, f"genome={genome}", f"task={task}",
                           f"port={emulator.port}"], capsys)
    _assert_one_line(code, out, err, message)
    assert len(emulator.commands()) == before


@pytest.mark.parametrize("extra, message", [
    (["time_scale=0"], "time_scale=0 is out of range"),
    (["time_scale=-1"], "time_scale=-1 is out of range"),
    (["time_scale=nan"], "time_scale=nan is out of range"),
    (["duration=0"], "duration=0 is out of range"),
])
def test_bad_virtual_check_is_refused_before_the_simulation(files, capsys, extra, message):
    code, out, err = _run(["check", f"genome={files['good']}", "task=light", "port=virtual",
                           *extra], capsys)
    _assert_one_line(code, out, err, message)


@pytest.mark.parametrize("argv, message", [
    (["drop=2"], "drop=2 is out of range"),
    (["garble=-0.1"], "garble=-0.1 is out of range"),
    (["drop=nan"], "drop=nan is out of range"),
    (["stall_seconds=-1"], "stall_seconds=-1 is out of range"),
    (["duration=inf"], "duration=inf is out of range"),
    (["time_scale=0"], "time_scale=0 is out of range"),
    (["noise=maybe"], "noise='maybe' is not one of"),
    (["stall_after=x"], "stall_after='x' is not an integer"),
])
def test_bad_virtual_khepera_input_is_a_user_error(argv, message):
    with pytest.raises(UserError, match=message.replace("(", r"\(")):
        virtual.main(argv)


def test_run_prints_a_summary_and_json_on_request(files, capsys):
    robot = StaticRobot()
    with KheperaEmulator(robot, baud=38400) as emu:
        code, out, err = _run(["run", f"genome={files['good']}", "task=light",
                               f"port={emu.port}", "duration=0.4"], capsys)
        assert code == 0 and err == "", err
        assert out.startswith("run: task light, 0.4 s on ") and "robot stopped" in out
        assert "robot: fitness " in out and "10 steps" in out
        assert emu.last_command() == "D,0,0"
        code, out, err = _run(["run", f"genome={files['good']}", "task=light",
                               f"port={emu.port}", "duration=0.4", "format=json"], capsys)
    report = json.loads(out)
    assert code == 0 and report["steps"] == 10 and report["task"] == "light"


def test_check_prints_a_verdict_progress_and_strict_json(files, capsys, monkeypatch):
    monkeypatch.setattr(transfer, "PROGRESS_EVERY_S", 0.5)
    argv = ["check", f"genome={files['good']}", "task=light", "port=virtual", "duration=2",
            "seed=2"]
    code, out, err = _run([*argv, "progress=true"], capsys)
    lines = out.strip().splitlines()
    assert lines[0] == "check: task light, seed 2, 2 s (50 steps), port virtual (38400 baud)"
    assert lines[-1].startswith("verdict: ")
    transfers = lines[-1].startswith("verdict: transfers (fitness ratio ")
    assert code == (0 if transfers else 1)
    assert any(x.startswith("path divergence: mean ") for x in lines)
    progress = err.strip().splitlines()
    assert progress[0].startswith("transfer check: simulation, 2 s (50 steps)")
    # the robot's progress every 0.5 s of wall time, its step count rising (the exact step at
    # a given second depends on the machine's load: the loop keeps its 40 ms period or falls
    # behind, it never runs ahead)
    robot = [re.fullmatch(r"transfer check: robot ([\d.]+)/2 s \(step (\d+)/50\)", p)
             for p in progress if p.startswith("transfer check: robot ")]
    assert robot and all(robot), err
    secs = [float(m.group(1)) for m in robot]
    steps = [int(m.group(2)) for m in robot]
    assert secs == sorted(secs) and secs[0] == 0.5, err
    assert steps == sorted(steps) and 0 < steps[-1] <= 50, err
    assert all(k <= 25 * s + 2 for s, k in zip(secs, steps, strict=True)), err  # 40 ms each
    code2, out, err = _run([*argv, "format=json", "min_ratio=0"], capsys)
    report = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON token {c}"))
    assert code2 == 0 and err == ""  # min_ratio=0: any finite ratio transfers
    assert report["verdict"]["transfers"] is True and report["robot"]["steps"] == 50
    assert set(report) >= {"sim", "robot", "fitness_ratio", "path_divergence_m", "virtual"}


def test_verdict_wording():
    report = {"fitness_ratio": 0.97, "sim": {"fitness": 10.0},
              "path_divergence_m": {"mean": 0.003}}
    assert transfer.verdict(report, 0.9) == (
        True, "transfers (fitness ratio 0.97 >= 0.9, path divergence 3 mm)")
    report["fitness_ratio"] = 0.5
    assert transfer.verdict(report, 0.9) == (
        False, "does not transfer (fitness ratio 0.50 < 0.9, path divergence 3 mm)")
    report["sim"]["fitness"], report["fitness_ratio"] = 0.0, float("nan")
    ok, text = transfer.verdict(report, 0.9)
    assert not ok and "the simulated fitness is 0" in text


def test_help_lists_every_key():
    assert set(transfer.HELP) == transfer.KEYS
    assert set(virtual.HELP) == virtual.KEYS
    for command in ("run", "check", None):
        text = transfer.help_text(command)
        keys = transfer.KEYS - (transfer.ONLY_CHECK if command == "run" else set())
        for key in keys:
            default, line = transfer.HELP[key]
            assert f"  {key}=" in text and line in text
        for code, _ in cli.EXIT_CODES:
            assert f"  {code:>3}  " in text


HELP_COMMANDS = [
    ["-m", "ens3_mj.transfer", "--help"],
    ["-m", "ens3_mj.transfer", "run", "--help"],
    ["-m", "ens3_mj.transfer", "check", "--help"],
    ["-m", "ens3_mj.transfer", "check", "genome=x", "-h"],
    ["-m", "ens3_mj.transfer.virtual", "--help"],
]


@pytest.mark.parametrize("args", HELP_COMMANDS, ids=[" ".join(a[1:]) for a in HELP_COMMANDS])
def test_help_exits_0_and_survives_a_closed_pipe(args):
    r = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.startswith("usage: python -m ens3_mj.transfer")
    assert "keys (key=value; default in brackets):" in r.stdout
    # the reader is gone before the first byte (like `| head -0`): no BrokenPipeError
    read, write = os.pipe()
    os.close(read)
    p = subprocess.run([sys.executable, *args], cwd=ROOT, stdout=write,
                       stderr=subprocess.PIPE, text=True, timeout=60)
    os.close(write)
    assert p.returncode == 0 and p.stderr == "", p.stderr


def test_out_writes_a_readable_recording_and_nothing_half_written(files, tmp_path, capsys):
    from rerun.chunk import RrdReader

    out = tmp_path / "run.rrd"
    with KheperaEmulator(StaticRobot(), baud=38400) as emu:
        code, stdout, err = _run(["run", f"genome={files['good']}", "task=light",
                                  f"port={emu.port}", "duration=0.4", f"out={out}"], capsys)
    assert code == 0 and err == "" and f"recording: {out}" in stdout
    entities = {ch.entity_path for ch in RrdReader(str(out)).stream()}
    assert {"/robot/proximity", "/robot/motors", "/robot/light",
            "/arena/odometry_path"} <= entities
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no .part left


def test_progress_is_on_by_default_when_stderr_is_a_terminal(files):
    """What a person at a terminal sees during the check (in a pipe the default is quiet)."""
    import pty

    master, slave = pty.openpty()
    try:
        r = subprocess.run([sys.executable, "-m", "ens3_mj.transfer", "check",
                            f"genome={files['good']}", "task=light", "port=virtual",
                            "duration=1"], cwd=ROOT, stdout=subprocess.PIPE, stderr=slave,
                           text=True, timeout=120)
        os.close(slave)
        slave = -1
        seen = b""
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the writer side is closed and drained
                break
            if not chunk:
                break
            seen += chunk
    finally:
        if slave >= 0:
            os.close(slave)
        os.close(master)
    text = seen.decode()
    assert "transfer check: simulation, 1 s (25 steps) from seed 0" in text, text
    assert "transfer check: simulation done" in text
    assert r.returncode in (0, 1) and "verdict: " in r.stdout


def test_the_library_check_is_typed_and_checks_values_as_the_command_does(files):
    from ens3_mj.transfer.check import CheckResult, check

    for kwargs, message in (({"duration": 0}, "duration=0 is out of range"),
                            ({"seed": -1}, "seed=-1 is out of range"),
                            ({"baud": 1234}, "not a Khepera baud rate"),
                            ({"robot": "real"}, "robot='real' is not one of model, measured")):
        with pytest.raises(UserError, match=message):
            check(files["good"], "light", port="virtual", **kwargs)
    r = check(Genome.load(files["good"]), "light", port="virtual", seed=2, duration=0.4)
    assert isinstance(r, CheckResult) and r.steps == r.robot.steps == 10 and r.seed == 2
    assert r.virtual_collisions is not None and r.to_dict()["verdict"]["text"] == r.verdict


def test_no_arguments_is_a_usage_error_on_stderr():
    r = subprocess.run([sys.executable, "-m", "ens3_mj.transfer"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and r.stdout == "" and len(lines) == 1, r.stderr
    assert lines[0].startswith("error: usage: python -m ens3_mj.transfer {run,check}")

